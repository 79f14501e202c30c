"""Motor command limits, enforced in the core (issue 3 / issue 5).

Every motor position the controller emits passes :meth:`MotorLimits.apply`: a position box
per joint and a rate limit per joint.  A non-finite request is replaced by the documented
safe command (hold the previous command, or :attr:`MotorLimits.safe_posture` if there is
none), so the output is always finite and inside the box.
"""
from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ['MotorLimits']


def _vec(name, v, n=None):
    a = np.array(v, dtype=float).reshape(-1)
    if n is not None and a.shape != (n,):
        raise ValueError(f'{name}: must have {n} entries (got {a.shape[0]})')
    if not np.all(np.isfinite(a)):
        raise ValueError(f'{name}: must be finite')
    return a


@dataclasses.dataclass(frozen=True)
class MotorLimits:
    """Position box ``[lower, upper]`` [rad] and rate limit ``max_rate`` [rad/s] per joint.

    ``safe_posture`` [rad] is the command used when no valid previous command exists.
    """
    lower: np.ndarray
    upper: np.ndarray
    max_rate: np.ndarray
    safe_posture: np.ndarray

    def __post_init__(self):
        lo = _vec('limits.lower', self.lower)
        n = lo.shape[0]
        hi = _vec('limits.upper', self.upper, n)
        rate = _vec('limits.max_rate', self.max_rate, n)
        safe = _vec('limits.safe_posture', self.safe_posture, n)
        if np.any(hi <= lo):
            raise ValueError('limits.upper: must be > limits.lower for every joint')
        if np.any(rate <= 0.0):
            raise ValueError('limits.max_rate: must be > 0 for every joint')
        if np.any(safe < lo) or np.any(safe > hi):
            raise ValueError('limits.safe_posture: must lie inside [lower, upper]')
        for name, val in (('lower', lo), ('upper', hi), ('max_rate', rate),
                          ('safe_posture', safe)):
            val.setflags(write=False)
            object.__setattr__(self, name, val)

    @property
    def n(self) -> int:
        return self.lower.shape[0]

    def apply(self, theta_des, theta_prev=None, dt=None):
        """Limited motor command [rad].

        Parameters
        ----------
        theta_des : array_like, shape (n,)
            Requested motor positions [rad]; may be non-finite (then the safe command).
        theta_prev : array_like, shape (n,) or None
            Previous *emitted* command [rad]; None: no rate limit (first command).
        dt : float or None
            [s] time since the previous command; the step is limited to ``max_rate * dt``.
            ``None`` or non-positive: no movement allowed beyond the box (hold ``theta_prev``
            for a zero interval).

        Returns
        -------
        theta : ndarray, shape (n,)
            Finite, inside the box, within the rate limit of ``theta_prev``.
        safe : bool
            True if ``theta_des`` was not usable (non-finite or mis-sized) and the safe
            command was returned.
        """
        prev = None
        if theta_prev is not None:
            prev = np.asarray(theta_prev, dtype=float).reshape(-1)
            if prev.shape != (self.n,) or not np.all(np.isfinite(prev)):
                prev = None
        req = np.asarray(theta_des, dtype=float).reshape(-1)
        safe = req.shape != (self.n,) or not np.all(np.isfinite(req))
        if safe:
            req = self.safe_posture if prev is None else prev
        out = np.clip(req, self.lower, self.upper)
        if prev is not None:
            span = self.max_rate * (float(dt) if dt is not None and np.isfinite(dt) and dt > 0
                                    else 0.0)
            out = np.clip(out, prev - span, prev + span)
            # prev may lie outside a box that was changed at runtime; keep the box binding
            out = np.clip(out, self.lower, self.upper)
        return out, bool(safe)
