"""Energy efficiency of a series-elastic robot as the positive-work ratio of 000 eq. (25).

::

    eta = int_t^{t+T} max(P_j(s), 0) ds  /  int_t^{t+T} max(P_m(s), 0) ds,
    P_j = qdot^T tau,   P_m = thetadot^T tau,

with ``tau = -dU_e/dq`` the spring torque on the links (001 eq. 2, ``tau = K (theta - q)``
for linear springs), ``qdot`` the link and ``thetadot`` the motor velocities.  ``P_j`` is
the power the springs deliver to the links, ``P_m`` the power the motors deliver to the
springs.  Positive and negative power are integrated *separately*: energy that a joint
gives back to the spring (``P_j < 0``) does not cancel the work it received before.
``eta > 1`` means the links perform more positive work than the motors put in, i.e. the
spring stores and returns energy (the paper measured up to 1.69, 000 Fig. 6).

Integration rule
----------------
Power is sampled; between samples it is taken as the linear interpolant ``P_hat``.  The
positive work is the *exact* integral of ``max(P_hat, 0)``: on an interval whose end values
have the same sign this is the trapezoid rule; on an interval with a sign change only the
triangle above zero counts (``h P+^2 / (2 (|P+| + |P-|))``).  Plain ``trapz(max(P, 0))``
would count a spurious positive area on every zero crossing; both rules converge as
``O(h^2)`` for smooth power, but this one is exact for piecewise-linear power.

Undefined ratio
---------------
If the motors did no positive work (``W_m <= min_motor_work``, e.g. a passive spring with
the motors held) the ratio is undefined and :func:`efficiency` returns ``eta = nan`` with
the works reported alongside (the ``Efficiency`` message documents NaN the same way).  It
never returns ``inf``.  Non-finite *inputs* raise :class:`ValueError`.
"""
from __future__ import annotations

import collections
import math
import operator
from dataclasses import dataclass

import numpy as np

__all__ = [
    'joint_power', 'motor_power', 'positive_work', 'positive_work_interval', 'efficiency',
    'efficiency_ratio', 'EfficiencyResult', 'CycleEfficiency', 'WindowEfficiency',
    'EfficiencyMeter',
]


def _finite_array(name: str, x) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(a)):
        raise ValueError(f'{name}: contains non-finite values')
    return a


def _power(name_v: str, v, tau) -> np.ndarray:
    v = _finite_array(name_v, v)
    tau = _finite_array('tau', tau)
    if v.shape != tau.shape or v.ndim == 0:
        raise ValueError(f'{name_v} and tau must have the same non-scalar shape '
                         f'(got {v.shape} and {tau.shape})')
    # Last axis = joints; leading axes = samples.
    return np.einsum('...i,...i->...', v, tau)


def joint_power(dq, tau) -> np.ndarray:
    """Power delivered by the springs to the links, ``P_j = qdot^T tau`` [W]. 000 eq. (25).

    Parameters
    ----------
    dq : array_like, shape (..., n)
        Link velocities [rad/s]; leading axes are samples.
    tau : array_like, shape (..., n)
        Spring torques on the links ``tau = -dU_e/dq`` [Nm].

    Returns
    -------
    ndarray, shape (...)
        ``P_j`` [W].
    """
    return _power('dq', dq, tau)


def motor_power(dtheta, tau) -> np.ndarray:
    """Power delivered by the motors to the springs, ``P_m = thetadot^T tau`` [W]. 000 eq. (25).

    Parameters
    ----------
    dtheta : array_like, shape (..., n)
        Motor velocities [rad/s].
    tau : array_like, shape (..., n)
        Spring torques on the links [Nm] (the motor feels ``-tau`` as load, so ``thetadot^T
        tau`` is the power it puts into the spring).

    Returns
    -------
    ndarray, shape (...)
        ``P_m`` [W].
    """
    return _power('dtheta', dtheta, tau)


def positive_work_interval(p0, p1, h):
    """Exact integral of ``max(P_hat, 0)`` over intervals of the linear interpolant [J].

    Parameters
    ----------
    p0, p1 : float or ndarray
        Power at the start and end of each interval [W].
    h : float or ndarray
        Interval length(s) [s], >= 0.

    Returns
    -------
    float or ndarray
        Positive work per interval [J] (>= 0).  Vectorised; works on Python floats too.
    """
    pp0 = np.maximum(p0, 0.0)
    pp1 = np.maximum(p1, 0.0)
    a0 = np.abs(p0)
    a1 = np.abs(p1)
    denom = a0 + a1
    # Same sign (or zero): trapezoid on the positive parts.  Sign change: the triangle
    # above zero has base h * P+ / (|P+| + |P-|) and height P+.
    crossing = (pp0 > 0.0) != (pp1 > 0.0)
    safe = np.where(denom > 0.0, denom, 1.0)
    tri = (pp0 + pp1) ** 2 / (2.0 * safe)
    trap = 0.5 * (pp0 + pp1)
    return h * np.where(crossing, tri, trap)


def _scalar_interval(p0: float, p1: float, h: float) -> float:
    """Scalar fast path of :func:`positive_work_interval` (streaming, 1 kHz)."""
    if p0 >= 0.0 and p1 >= 0.0:
        return 0.5 * h * (p0 + p1)
    if p0 <= 0.0 and p1 <= 0.0:
        return 0.0
    pp = p0 if p0 > 0.0 else p1
    return h * pp * pp / (2.0 * (abs(p0) + abs(p1)))


def _sample_spacing(n: int, t) -> np.ndarray:
    """Interval lengths from a scalar step ``dt`` or from sample times ``t`` (shape (n,))."""
    t_arr = np.asarray(t, dtype=float)
    if t_arr.ndim == 0:
        dt = float(t_arr)
        if not math.isfinite(dt) or dt <= 0.0:
            raise ValueError(f'dt: must be a finite positive step [s] (got {dt})')
        return np.full(max(n - 1, 0), dt)
    if t_arr.shape != (n,):
        raise ValueError(f't: must have one time per power sample (got shape {t_arr.shape}, '
                         f'expected ({n},))')
    if not np.all(np.isfinite(t_arr)):
        raise ValueError('t: contains non-finite values')
    h = np.diff(t_arr)
    if np.any(h < 0.0):
        raise ValueError('t: sample times must be non-decreasing')
    return h


def positive_work(power, t) -> float:
    """Positive work ``int max(P(s), 0) ds`` of a sampled power signal [J]. 000 eq. (25).

    Parameters
    ----------
    power : array_like, shape (N,)
        Power samples [W].
    t : float or array_like, shape (N,)
        Either the uniform sample step ``dt`` [s] or the sample times [s] (non-decreasing).

    Returns
    -------
    float
        Positive work [J], the exact integral of the positive part of the linear
        interpolant (see module notes).  Zero for fewer than two samples.

    Raises
    ------
    ValueError
        Non-finite power or times, mismatched length, decreasing times, ``dt <= 0``.
    """
    p = _finite_array('power', power)
    if p.ndim != 1:
        raise ValueError(f'power: must be one-dimensional (got shape {p.shape})')
    h = _sample_spacing(p.shape[0], t)
    if p.shape[0] < 2:
        return 0.0
    return float(np.sum(positive_work_interval(p[:-1], p[1:], h)))


def efficiency_ratio(w_joint: float, w_motor: float, min_motor_work: float = 0.0) -> float:
    """``eta = W_j / W_m`` of 000 eq. (25); ``nan`` when ``W_m <= min_motor_work`` (undefined)."""
    if w_motor <= min_motor_work:
        return math.nan
    return w_joint / w_motor


@dataclass(frozen=True)
class EfficiencyResult:
    """Positive works and their ratio over one interval (000 eq. 25).

    Attributes
    ----------
    eta : float
        ``W_j / W_m`` [-]; ``nan`` if the motors did no positive work.
    positive_joint_work, positive_motor_work : float
        ``W_j``, ``W_m`` [J].
    duration : float
        Integrated time span [s].
    """

    eta: float
    positive_joint_work: float
    positive_motor_work: float
    duration: float


def efficiency(P_joint, P_motor, t, *, min_motor_work: float = 0.0) -> EfficiencyResult:
    """Efficiency of 000 eq. (25) from sampled joint and motor power.

    Parameters
    ----------
    P_joint, P_motor : array_like, shape (N,)
        ``P_j = qdot^T tau`` and ``P_m = thetadot^T tau`` [W] (see :func:`joint_power`,
        :func:`motor_power`), sampled at the same times.
    t : float or array_like, shape (N,)
        Uniform step ``dt`` [s] or sample times [s].
    min_motor_work : float
        ``W_m`` at or below which ``eta`` is undefined (``nan``) [J], >= 0.

    Returns
    -------
    EfficiencyResult
    """
    pj = _finite_array('P_joint', P_joint)
    pm = _finite_array('P_motor', P_motor)
    if pj.shape != pm.shape or pj.ndim != 1:
        raise ValueError(f'P_joint and P_motor must be 1-D of equal length '
                         f'(got {pj.shape} and {pm.shape})')
    if not (min_motor_work >= 0.0 and math.isfinite(min_motor_work)):
        raise ValueError(f'min_motor_work: must be finite and >= 0 (got {min_motor_work})')
    h = _sample_spacing(pj.shape[0], t)
    if pj.shape[0] < 2:
        wj = wm = 0.0
    else:
        wj = float(np.sum(positive_work_interval(pj[:-1], pj[1:], h)))
        wm = float(np.sum(positive_work_interval(pm[:-1], pm[1:], h)))
    return EfficiencyResult(efficiency_ratio(wj, wm, min_motor_work), wj, wm, float(np.sum(h)))


@dataclass(frozen=True)
class CycleEfficiency:
    """Figures of one completed hop cycle (touchdown to next touchdown)."""

    index: int                  # cycle number, 0 for the first completed cycle
    start: float                # [s]
    duration: float             # [s]
    eta: float                  # [-] nan if undefined
    positive_joint_work: float  # [J]
    positive_motor_work: float  # [J]


@dataclass(frozen=True)
class WindowEfficiency:
    """Figures over the sliding window ending at the latest sample."""

    duration: float             # [s] time actually covered (<= window length)
    eta: float                  # [-]
    positive_joint_work: float  # [J]
    positive_motor_work: float  # [J]


class EfficiencyMeter:
    """Streaming 000 eq. (25): per hop cycle and over a sliding window, O(1) per sample.

    Feed samples in time order with :meth:`add_sample` (or :meth:`add_power`); call
    :meth:`mark_cycle` at each touchdown.  A cycle runs from one touchdown to the next; the
    samples before the first touchdown belong to no cycle (only to the window).  Intervals
    are attributed to the cycle open when their end sample arrived, so a boundary is exact
    to one sample period.

    Parameters
    ----------
    window : float
        Sliding-window length [s], > 0.
    min_motor_work : float
        ``W_m`` at or below which ``eta`` is reported as ``nan`` [J].
    max_gap : float
        Intervals longer than this [s] (data loss) are not integrated: the power in the gap
        is unknown, so it is skipped rather than interpolated.
    """

    def __init__(self, window: float = 2.0, min_motor_work: float = 1e-9,
                 max_gap: float = 0.1):
        for name, val in (('window', window), ('max_gap', max_gap)):
            if not (math.isfinite(val) and val > 0.0):
                raise ValueError(f'{name}: must be finite and > 0 [s] (got {val})')
        if not (math.isfinite(min_motor_work) and min_motor_work >= 0.0):
            raise ValueError(f'min_motor_work: must be finite and >= 0 [J] (got {min_motor_work})')
        self.window = float(window)
        self.min_motor_work = float(min_motor_work)
        self.max_gap = float(max_gap)
        self._t = None          # last sample time [s]
        self._pj = 0.0
        self._pm = 0.0
        # window: deque of (t_end, h, w_j, w_m) and running sums; sums are recomputed after
        # as many pops as the deque holds so round-off of add/subtract cannot accumulate.
        self._win = collections.deque()
        self._wj = 0.0
        self._wm = 0.0
        self._wh = 0.0
        self._pops = 0
        self._cycle_start = None
        self._cj = 0.0
        self._cm = 0.0
        self._cycles = 0
        self.last_cycle: CycleEfficiency | None = None
        self.samples = 0
        self.gaps = 0

    @property
    def time(self):
        """Time of the latest sample [s] or ``None``."""
        return self._t

    def add_sample(self, t: float, dq, dtheta, tau) -> None:
        """Add one state sample (``qdot`` [rad/s], ``thetadot`` [rad/s], ``tau`` [Nm]).

        Tuples of floats (the nodes' 1 kHz path) take a scalar path: the same sums, in
        joint order, without array conversion.
        """
        if type(dq) is tuple and type(dtheta) is tuple and type(tau) is tuple:
            if not len(dq) == len(dtheta) == len(tau) > 0:
                raise ValueError(f'dq, dtheta, tau must be 1-D of equal length '
                                 f'(got {len(dq)}, {len(dtheta)}, {len(tau)})')
            self.add_power(t, sum(map(operator.mul, dq, tau)),
                           sum(map(operator.mul, dtheta, tau)))
            return
        dq = np.asarray(dq, dtype=float)
        dtheta = np.asarray(dtheta, dtype=float)
        tau = np.asarray(tau, dtype=float)
        if not (dq.shape == dtheta.shape == tau.shape and dq.ndim == 1):
            raise ValueError(f'dq, dtheta, tau must be 1-D of equal length '
                             f'(got {dq.shape}, {dtheta.shape}, {tau.shape})')
        self.add_power(t, float(dq @ tau), float(dtheta @ tau))

    def add_power(self, t: float, p_joint: float, p_motor: float) -> None:
        """Add one power sample ``P_j``, ``P_m`` [W] at time ``t`` [s] (non-decreasing)."""
        t = float(t)
        p_joint = float(p_joint)
        p_motor = float(p_motor)
        if not (math.isfinite(t) and math.isfinite(p_joint) and math.isfinite(p_motor)):
            raise ValueError(f'non-finite sample (t={t}, P_j={p_joint}, P_m={p_motor})')
        if self._t is not None:
            h = t - self._t
            if h < 0.0:
                raise ValueError(f't: went backwards ({t} < {self._t})')
            if 0.0 < h <= self.max_gap:
                wj = _scalar_interval(self._pj, p_joint, h)
                wm = _scalar_interval(self._pm, p_motor, h)
                self._win.append((t, h, wj, wm))
                self._wj += wj
                self._wm += wm
                self._wh += h
                if self._cycle_start is not None:
                    self._cj += wj
                    self._cm += wm
            elif h > self.max_gap:
                self.gaps += 1
        self._t, self._pj, self._pm = t, p_joint, p_motor
        self.samples += 1
        self._trim()

    def _trim(self) -> None:
        lo = self._t - self.window
        win = self._win
        while win and win[0][0] - win[0][1] < lo - 1e-12:
            _, h, wj, wm = win.popleft()
            self._wj -= wj
            self._wm -= wm
            self._wh -= h
            self._pops += 1
        if self._pops > len(win):
            self._pops = 0
            self._wj = math.fsum(e[2] for e in win)
            self._wm = math.fsum(e[3] for e in win)
            self._wh = math.fsum(e[1] for e in win)

    def mark_cycle(self, t: float) -> CycleEfficiency | None:
        """Touchdown at ``t`` [s]: close the open cycle (returned) and open the next one."""
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f't: must be finite (got {t})')
        done = None
        if self._cycle_start is not None:
            done = CycleEfficiency(
                index=self._cycles, start=self._cycle_start,
                duration=max(t, self._t if self._t is not None else t) - self._cycle_start,
                eta=efficiency_ratio(self._cj, self._cm, self.min_motor_work),
                positive_joint_work=self._cj, positive_motor_work=self._cm)
            self._cycles += 1
            self.last_cycle = done
        self._cycle_start = t
        self._cj = self._cm = 0.0
        return done

    def window_figures(self) -> WindowEfficiency:
        """Positive works and ``eta`` over the sliding window ending at the latest sample."""
        wj = max(self._wj, 0.0)
        wm = max(self._wm, 0.0)
        return WindowEfficiency(max(self._wh, 0.0),
                                efficiency_ratio(wj, wm, self.min_motor_work), wj, wm)

    @property
    def cycles_completed(self) -> int:
        return self._cycles
