"""Stance and push-off control laws (001 §V-C, eq. (19)-(22), Remark 3; §V-D, eq. (23)).

Notation (two-segment leg, explicit contact constraint ``q_b = hip_position(q_j)``):

* ``a = dy/dq`` (1x2) from the selected mode, ``Z = nullspace_row(a)`` (unit, ``a Z^T = 0``),
  ``J_aug = [a; Z]`` (001 eq. 18).
* Because ``Z`` is a unit row orthogonal to ``a``, ``J_aug^{-T} tau = [a tau / |a|^2; Z tau]``,
  so the modal elastic force is ``tau_n = Z tau_j(theta0, q)`` (eq. 20) and eq. (22) reads
  ``tau_des = a^T (-k_y (y - y_des)) + Z^T Z tau_j(theta0, q)``: the springs' component along
  ``Z`` is kept, the component along ``a`` is replaced by the artificial potential
  ``k_y/2 (y(q) - y_des)^2`` (eq. 21) — "only the mode-angle coordinate is altered".
* ``Z`` is oriented so that ``Z (J_hip^{-1} w) > 0``: a positive ``tau_n`` pushes the hip up
  along the mode (compressed leg).  Eq. (22) does not depend on this sign (``Z^T Z``); the
  push-off threshold does.
* Remark 3: ``theta_des = tau^{-1}(tau_des) + q`` — the spring law solved for the motor
  position (closed form for linear springs, Newton for nonlinear ones).
* Eq. (23): ``theta_des = theta(PO) + theta_hat d / |d|`` with ``d = (dq_b/dq_j)^{-1} w``; for
  the explicit constraint ``q_b = hip_position(q)`` this is ``d = J_hip^{-1} w``, the joint
  direction that moves the hip along ``w``.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..matching import nullspace_row
from ..modal import mode_from_angle

__all__ = ['StanceLawConfig', 'LegSpring', 'StanceLaw', 'StanceTerms',
           'flight_damping_velocity']


#: [rad/s] bound of ``stance.touchdown_sweep_rate`` (the motors' rate limit is 40 rad/s)
MAX_SWEEP_RATE = 10.0


@dataclasses.dataclass(frozen=True)
class StanceLawConfig:
    """Gains of the stance and push-off laws."""

    k_y: float = 0.5         # [N m/rad] stiffness of the mode-angle potential (eq. 21)
    y_des: float = 0.0       # [rad] equilibrium of the mode angle (eq. 21)
    theta_hat: float = 0.3   # [rad] push-off switching amplitude (eq. 23)
    flight_damping: float = 0.0  # [N m s/rad] flight-phase damping injection (not in 001)
    #: [s] lead of the sampled flight law's velocity (flight_damping_velocity)
    flight_damping_lead: float = 0.002
    swing_time: float = 0.0  # [s] flight easing from the takeoff command to q_TD (0: step; not in 001)
    #: [rad/s] hip command's rate along the swing at the predicted touchdown (0: at rest in
    #: q_TD; not in 001; LegController._swing, with swing_time > 0, quadruped only)
    touchdown_sweep_rate: float = 0.0

    def __post_init__(self):
        for name in ('k_y', 'y_des', 'theta_hat', 'flight_damping', 'flight_damping_lead',
                     'swing_time', 'touchdown_sweep_rate'):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f'stance.{name}: must be finite')
        if self.k_y < 0:
            raise ValueError(f'stance.k_y: must be >= 0 (got {self.k_y})')
        if self.flight_damping < 0:
            raise ValueError(f'stance.flight_damping: must be >= 0 (got {self.flight_damping})')
        if not 0.0 <= self.flight_damping_lead <= 0.005:
            raise ValueError('stance.flight_damping_lead: must be in [0, 0.005] s '
                             f'(got {self.flight_damping_lead})')
        if not 0.0 <= self.swing_time <= 1.0:
            raise ValueError(f'stance.swing_time: must be in [0, 1] s (got {self.swing_time})')
        if not abs(self.touchdown_sweep_rate) <= MAX_SWEEP_RATE:
            raise ValueError(f'stance.touchdown_sweep_rate: must be in [-{MAX_SWEEP_RATE:g}, '
                             f'{MAX_SWEEP_RATE:g}] rad/s (got {self.touchdown_sweep_rate})')
        if not self.theta_hat >= 0:
            raise ValueError(f'stance.theta_hat: must be >= 0 (got {self.theta_hat})')
        if abs(self.y_des) >= 0.5 * math.pi:
            raise ValueError(f'stance.y_des: must satisfy |y_des| < pi/2 (got {self.y_des})')


#: [s] longest sample interval the flight law's lead extrapolates over (older: no lead)
MAX_LEAD_DT = 0.02


def flight_damping_velocity(dq, dq_prev, lead: float, dt: float | None = None) -> np.ndarray:
    """Link velocity [rad/s] the sampled flight damping injection feeds back:
    ``v = dq_k + lead (dq_k - dq_{k-1}) / dt``, extrapolated ``lead`` seconds ahead.

    Parameters
    ----------
    dq, dq_prev : (2,) array_like
        Measured link rates of this and the previous control step [rad/s] (``dq_prev`` None:
        no previous sample, ``v = dq``).
    lead : float
        [s] ``StanceLawConfig.flight_damping_lead`` (0.002: two periods of a 1 kHz loop).
    dt : float
        [s] time between the two samples; the slope is per time, so a dropped sample does not
        change the lead.  Outside ``(0, MAX_LEAD_DT]`` (or None) there is no lead: ``v = dq``.

    Notes
    -----
    Not in 001.  The injection ``tau = -d v`` reaches the links only through the motors
    (``theta_des``, motor PD, spring: 322 rad/s, damping ratio 0.78), so at the leg's fast
    flight mode (~28 Hz on the hopper) it lags by ~50 deg and acts mostly as a stiffness,
    which moves that mode up to ~43 Hz where the lag is larger still (damping ratio 0.077 in
    continuous time).  Sampling adds one more period: the measured rate is the mean over the
    last step (h/2) and the command is held over the next (h/2), which leaves the 42 Hz mode
    with a damping ratio of 0.005 at 1 kHz: the leg rings through every flight
    (docs/notes/bridge.md, "Flight ringing").  One period of lead about restores the continuous
    law (0.067); the second takes back part of the motor's lag (0.12-0.18 at 1 kHz).  The
    lead compensates the sampling delay, so the continuous-time law
    (``LegController.phase_law``) is ``v = dq``; at the slow flight mode (8.6 Hz) 2 ms are a
    phase lead of 6 deg.
    """
    dq = np.asarray(dq, dtype=float)
    if dq_prev is None or lead == 0.0 or dt is None or not 0.0 < dt <= MAX_LEAD_DT:
        return dq
    return dq + (lead / dt) * (dq - np.asarray(dq_prev, dtype=float))



class LegSpring:
    """Spring law of a leg model as the controller sees it (001 eq. 2, Remark 3).

    ``spring_torque(theta, q) = -dU_e/dq`` from ``leg.elastic_force(q, theta)``; the inverse
    ``theta_for_torque(tau, q)`` solves ``spring_torque(theta, q) = tau`` by Newton with the
    Hessian ``leg.stiffness(q, theta)`` (``d tau / d theta = K`` because ``U_e`` depends on
    ``q - theta``), which is exact in one step for linear springs.
    """

    def __init__(self, leg, tol: float = 1e-12, max_iter: int = 20):
        self.leg = leg
        # Linear springs only: a pantograph with cubic springs (k_cub != 0) also exposes
        # stiffness_matrix (its linear part), but needs the Newton inversion below.
        self._linear = (hasattr(leg, 'stiffness_matrix')
                        and float(getattr(leg, 'k_cub', 0.0)) == 0.0)
        # constant K as floats for the closed-form 2x2 solve in theta_for_torque (per step)
        self._K2 = None
        if self._linear:
            K = np.asarray(leg.stiffness_matrix, dtype=float)
            if (K.shape == (2, 2) and np.all(np.isfinite(K))
                    and K[0, 0] * K[1, 1] - K[0, 1] * K[1, 0] != 0.0):
                self._K2 = K.tolist()
        self._tol = tol
        self._max_iter = max_iter

    def spring_torque(self, theta, q) -> np.ndarray:
        """Spring torque on the links [N m], ``tau = -dU_e/dq`` (001 eq. 2)."""
        return -np.asarray(self.leg.elastic_force(q, theta), dtype=float)

    def torque_rate(self, theta, q, dq) -> np.ndarray:
        """[N m/s] rate of the spring torque at fixed motor positions ``theta`` when the
        links move at ``dq``: ``-K(q, theta) dq`` (``U_e`` depends on ``q - theta``).
        """
        dq = np.asarray(dq, dtype=float)
        if self._linear:
            return -np.asarray(self.leg.stiffness_matrix, dtype=float) @ dq
        return -np.asarray(self.leg.stiffness(np.asarray(q, dtype=float), theta), dtype=float) @ dq

    def theta_for_torque(self, tau, q) -> np.ndarray:
        """Motor positions [rad] that produce the spring torque ``tau`` at ``q`` (Remark 3)."""
        q = np.asarray(q, dtype=float)
        tau = np.asarray(tau, dtype=float)
        if self._linear:
            if self._K2 is not None and q.shape == (2,) and tau.shape == (2,):
                # closed-form 2x2 solve in floats (np.linalg.solve: ~5 us per step)
                (k00, k01), (k10, k11) = self._K2
                t0, t1 = tau.tolist()
                if k01 == 0.0 and k10 == 0.0:
                    x0, x1 = t0 / k00, t1 / k11
                else:
                    det = k00 * k11 - k01 * k10
                    x0, x1 = (k11 * t0 - k01 * t1) / det, (k00 * t1 - k10 * t0) / det
                q0, q1 = q.tolist()
                return np.array([q0 + x0, q1 + x1])
            K = self.leg.stiffness_matrix
            return q + np.linalg.solve(K, tau)
        theta = q.copy()
        for _ in range(self._max_iter):
            r = self.spring_torque(theta, q) - tau
            if float(np.max(np.abs(r))) < self._tol * max(1.0, float(np.max(np.abs(tau)))):
                return theta
            theta = theta - np.linalg.solve(np.asarray(self.leg.stiffness(q, theta)), r)
        raise ValueError('theta_for_torque: spring law inversion did not converge')


@dataclasses.dataclass(frozen=True)
class StanceTerms:
    """Quantities of one evaluation of the stance law at ``q`` (for diagnostics and tests)."""

    y: float            # [rad] mode angle y(q)
    a: np.ndarray       # (2,) dy/dq [rad/rad]
    Z: np.ndarray       # (2,) oriented unit nullspace row
    w: np.ndarray       # (2,) mode (hip coordinates)
    lam: float          # [1/s^2]
    tau_n: float        # [N m] eq. (20)
    tau_des: np.ndarray  # (2,) [N m] eq. (22)


class StanceLaw:
    """001 eq. (20)-(23) for one leg.

    Parameters
    ----------
    model
        ``StanceModalModel`` of the controller's model leg (``mode``, ``hip_jacobian``).
    spring
        Object with ``spring_torque(theta, q)`` and ``theta_for_torque(tau, q)``
        (:class:`LegSpring` by default, from ``model.leg``).
    config : StanceLawConfig
    """

    def __init__(self, model, config: StanceLawConfig | None = None, spring=None):
        self.model = model
        self.config = config or StanceLawConfig()
        self.spring = spring if spring is not None else LegSpring(model.leg)
        self._w_sel = mode_from_angle(self.config.y_des)

    def oriented_nullspace(self, q, mj=None, Z_ref=None):
        """``(mode, Z)``: ``Z = nullspace_row(dy/dq)``, oriented so that ``Z Z_ref > 0`` if a
        reference (the previous sample's ``Z``) is given, else so that ``Z J_hip^{-1} w > 0``.

        Continuity matters: deep in compression ``Z`` can become orthogonal to ``J^{-1} w``
        and the geometric rule would flip the sign of ``tau_n`` in mid-stance.
        """
        if mj is None:
            mj = self.model.mode(q, self._w_sel)
        a = np.asarray(mj.dy_dq, dtype=float).reshape(-1)
        Z = nullspace_row(a)
        if Z_ref is not None:
            if float(Z @ Z_ref) < 0.0:
                Z = -Z
        else:
            d = np.linalg.solve(self.model.hip_jacobian(q), mj.w)
            if float(Z @ d) < 0.0:
                Z = -Z
        return mj, Z

    def evaluate(self, q, theta0, y_des: float | None = None, Z_ref=None) -> StanceTerms:
        """Eq. (20) and (22) at ``q`` with the touchdown motor positions ``theta0``.

        ``tau_des = a^T (-k_y (y - y_des)) + Z^T Z tau_j(theta0, q)`` [N m].  ``Z_ref``: see
        :meth:`oriented_nullspace`.
        """
        q = np.asarray(q, dtype=float)
        y_des = self.config.y_des if y_des is None else float(y_des)
        mj, Z = self.oriented_nullspace(q, Z_ref=Z_ref)
        a = np.asarray(mj.dy_dq, dtype=float).reshape(-1)
        y = float(np.asarray(mj.y).reshape(-1)[0])
        # plain floats below: this runs every stance / push-off control step
        t0, t1 = np.asarray(self.spring.spring_torque(theta0, q), dtype=float).tolist()
        (z0, z1), (a0, a1) = Z.tolist(), a.tolist()
        tau_n = z0 * t0 + z1 * t1                               # eq. (20)
        g = -self.config.k_y * (y - y_des)
        tau_des = np.array([a0 * g + z0 * tau_n, a1 * g + z1 * tau_n])   # eq. (22)
        return StanceTerms(y=y, a=a, Z=Z, w=np.asarray(mj.w, dtype=float), lam=float(mj.lam),
                           tau_n=tau_n, tau_des=tau_des)

    def torque(self, q, theta0, y_des: float | None = None) -> np.ndarray:
        """Desired joint torque [N m] of 001 eq. (22)."""
        return self.evaluate(q, theta0, y_des).tau_des

    def modal_force(self, q, theta0) -> float:
        """``tau_n = Z tau_j(theta0, q)`` [N m] of 001 eq. (20) (oriented ``Z``)."""
        return self.evaluate(q, theta0).tau_n

    def modal_force_rate(self, terms: StanceTerms, q, dq, theta0) -> float:
        """[N m/s] ``Z d tau_j(theta0, q)/dt`` at the links' velocity ``dq``, with the
        ``Z`` of ``terms`` held: zero where ``tau_n`` of eq. (20) peaks (the mode's
        direction changes slowly along the compression, docs/notes/control.md).
        """
        r0, r1 = np.asarray(self.spring.torque_rate(theta0, q, dq), dtype=float).tolist()
        z0, z1 = terms.Z.tolist()
        return z0 * r0 + z1 * r1

    def motor_positions(self, q, tau_des) -> np.ndarray:
        """``theta_des = tau^{-1}(tau_des) + q`` [rad] (001 Remark 3)."""
        return np.asarray(self.spring.theta_for_torque(tau_des, q), dtype=float)

    def push_off_direction(self, q) -> np.ndarray:
        """Unit joint direction ``J_hip^{-1} w / |J_hip^{-1} w|`` of 001 eq. (23)."""
        mj = self.model.mode(q, self._w_sel)
        d = np.linalg.solve(self.model.hip_jacobian(q), np.asarray(mj.w, dtype=float))
        n = float(np.linalg.norm(d))
        if not (math.isfinite(n) and n > 0.0):
            raise ValueError('push_off_direction: degenerate mode direction')
        return d / n

    def push_off_command(self, theta_po, q, theta_hat: float | None = None) -> np.ndarray:
        """``theta_des = theta(PO) + theta_hat J^{-1} w / |J^{-1} w|`` [rad] (001 eq. 23).

        ``theta_hat`` [rad]: the switching amplitude (default ``config.theta_hat``; the apex
        regulation of ``foot_placement.py`` passes its own per hop).
        """
        amp = self.config.theta_hat if theta_hat is None else float(theta_hat)
        return np.asarray(theta_po, dtype=float) + amp * self.push_off_direction(q)
