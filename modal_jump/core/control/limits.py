"""Motor command limits, enforced in the core.

Every motor position the controller emits passes :meth:`MotorLimits.apply`: a position box
per joint and a rate limit per joint.  A non-finite request is replaced by the documented
safe command (hold the previous command, or :attr:`MotorLimits.safe_posture` if there is
none), so the output is always finite and inside the box.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ['MotorLimits']


def _vec(name, v, n=None):
    a = np.array(v, dtype=float).reshape(-1)
    if n is not None and a.shape != (n,):
        raise ValueError(f'{name}: must have {n} entries (got {a.shape[0]})')
    if not np.all(np.isfinite(a)):
        raise ValueError(f'{name}: must be finite')
    return a



def _floats(v) -> list:
    """``np.asarray(v, dtype=float).reshape(-1).tolist()``, without the conversions for a 1-D
    float64 array (the per-step case).
    """
    if type(v) is np.ndarray and v.ndim == 1 and v.dtype.char == 'd':
        return v.tolist()
    return np.asarray(v, dtype=float).reshape(-1).tolist()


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
        # the same values as float tuples for apply(), which runs once per control step:
        # numpy's per-call overhead on (2,) arrays (clip, isfinite) dominated it
        object.__setattr__(self, '_f', tuple(tuple(v.tolist()) for v in (lo, hi, rate, safe)))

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
        lo, hi, rate, safe_posture = self._f
        n = len(lo)
        prev = None if theta_prev is None else _floats(theta_prev)
        if prev is not None and (len(prev) != n or not all(map(math.isfinite, prev))):
            prev = None
        req = _floats(theta_des)
        safe = len(req) != n or not all(map(math.isfinite, req))
        if safe:
            req = safe_posture if prev is None else prev
        # interval over which the rate limit allows motion [s] (None: no rate limit)
        if prev is None:
            span_t = None
        elif dt is not None and math.isfinite(dt) and dt > 0.0:
            span_t = float(dt)
        else:
            span_t = 0.0
        # np.clip(x, a, b) = min(max(x, a), b) elementwise, in floats (runs once per step)
        if n == 2:
            (x0, x1), (l0, l1), (h0, h1) = req, lo, hi
            x0, x1 = min(max(x0, l0), h0), min(max(x1, l1), h1)
            if span_t is not None:
                (p0, p1), (r0, r1) = prev, rate
                x0 = min(max(min(max(x0, p0 - r0 * span_t), p0 + r0 * span_t), l0), h0)
                x1 = min(max(min(max(x1, p1 - r1 * span_t), p1 + r1 * span_t), l1), h1)
            return np.array([x0, x1]), bool(safe)
        out = [min(max(x, a), b) for x, a, b in zip(req, lo, hi)]
        if span_t is not None:
            out = [min(max(x, p - r * span_t), p + r * span_t) for x, p, r in zip(out, prev, rate)]
            # prev may lie outside a box that was changed at runtime; keep the box binding
            out = [min(max(x, a), b) for x, a, b in zip(out, lo, hi)]
        return np.array(out), bool(safe)
