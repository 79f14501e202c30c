"""Series-elastic actuator of 001 §III-B: motor inertia, spring to the link, stiff motor PD.

One copy of the law, used by the analysis hopper and by the pybullet bridge::

    B theta_dd + tau(theta, q) = tau_m,       tau = K (theta - q)           (001 eq. 2)
    tau_m = -K_P (theta - theta_des) - K_D theta_d

All vectors are in the paper's joint coordinates (``q = (q1, q2)`` per leg, the motor/rest
positions ``theta`` live in the same coordinates).  With ``K_P`` large compared to ``K`` the
motor follows ``theta_des`` quickly and ``theta`` can be treated as the control input (the
singular-perturbation argument of 001 §III-B, ``epsilon = 1 / ||K_P||``).
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ['SeriesElasticActuator']


def _as_matrix(name: str, value, n: int | None, *, spd: bool) -> np.ndarray:
    """Scalar / vector (diagonal) / matrix -> square matrix, checked finite (and SPD if asked)."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        if n is None:
            raise ValueError(f'{name}: scalar given but the size is unknown')
        a = np.full(n, float(a))
    if a.ndim == 1:
        a = np.diag(a)
    if a.ndim != 2 or a.shape[0] != a.shape[1] or (n is not None and a.shape[0] != n):
        raise ValueError(f'{name}: expected a scalar, ({n},) or ({n}, {n}) (got shape '
                         f'{np.shape(value)})')
    if not np.all(np.isfinite(a)):
        raise ValueError(f'{name}: must be finite')
    if spd:
        if not np.allclose(a, a.T, rtol=1e-12, atol=0.0):
            raise ValueError(f'{name}: must be symmetric')
        if np.linalg.eigvalsh(a).min() <= 0.0:
            raise ValueError(f'{name}: must be positive definite')
    return a


class SeriesElasticActuator:
    """Motor side of ``n`` series-elastic joints (001 §III-B).

    Parameters
    ----------
    B : array_like
        Motor inertia [kg m^2], scalar, ``(n,)`` diagonal or ``(n, n)``; positive definite.
    kp, kd : array_like
        PD gains [N m/rad], [N m s/rad]; scalar, diagonal or matrix; ``kp`` positive definite,
        ``kd`` positive semi-definite.
    K : array_like
        Spring stiffness [N m/rad], ``(n,)`` diagonal or ``(n, n)``, positive definite.  Its size
        fixes ``n``.
    theta_min, theta_max : array_like or None
        Motor position limits [rad] (hard stops; ``None`` = unlimited).
    tau_max : array_like or None
        Motor torque limit [N m] (``None`` = unlimited).

    Raises
    ------
    ValueError
        Mis-sized, non-finite or non-physical parameters (the message names the field).
    """

    def __init__(self, B, kp, kd, K, theta_min=None, theta_max=None, tau_max=None):
        K = np.asarray(K, dtype=float)
        if K.ndim not in (1, 2):
            raise ValueError(f'K: expected shape (n,) or (n, n) (got {K.shape})')
        n = K.shape[0]
        self.n = n
        self.K = _as_matrix('K', K, n, spd=True)
        self.B = _as_matrix('B', B, n, spd=True)
        self.kp = _as_matrix('kp', kp, n, spd=True)
        self.kd = _as_matrix('kd', kd, n, spd=False)
        if np.linalg.eigvalsh(0.5 * (self.kd + self.kd.T)).min() < 0.0:
            raise ValueError('kd: must be positive semi-definite')
        self.theta_min = self._limit('theta_min', theta_min, -np.inf)
        self.theta_max = self._limit('theta_max', theta_max, np.inf)
        bad = np.flatnonzero(~(self.theta_min < self.theta_max))
        if bad.size:
            raise ValueError(f'theta_min: must be < theta_max (joint {bad[0]})')
        tm = self._limit('tau_max', tau_max, np.inf)
        if np.any(tm <= 0.0):
            raise ValueError('tau_max: must be > 0')
        self.tau_max = tm
        self._K_inv = np.linalg.inv(self.K)
        # Diagonal B, K_P, K_D, K (the robots' case): the step runs joint by joint on Python
        # floats (IEEE doubles, the same roundings as numpy's element-wise ops) instead of
        # ~20 numpy calls on 4-vectors, 4x4 products and an LU solve (8 -> 4 us for n = 4;
        # 30 us with the validation of step()).  The matrices above stay the public
        # parameters; the per-joint copies are private, so the attributes must not be changed
        # after construction (nothing does: the actuator is treated as immutable).
        mats = (self.B, self.kp, self.kd, self.K)
        self.is_diagonal = all(np.array_equal(a, np.diag(np.diag(a))) for a in mats)
        if self.is_diagonal:
            self._Kd = np.diag(self.K).copy()
            # per joint: B, -K_P, K_D, K, theta_min, theta_max, tau_max  ((-kp) x == -(kp x))
            self._joints = tuple(zip(
                np.diag(self.B).tolist(), (-np.diag(self.kp)).tolist(),
                np.diag(self.kd).tolist(), self._Kd.tolist(), self.theta_min.tolist(),
                self.theta_max.tolist(), self.tau_max.tolist()))
        # ``B + dt K_D`` of the implicit damping, cached per path for the last ``dt``
        # (fixed-step callers compute it once)
        self._damp_matrix = self._damp_diagonal = (None, None)

    def _limit(self, name, value, default):
        if value is None:
            return np.full(self.n, default)
        a = np.asarray(value, dtype=float)
        if a.ndim == 0:
            a = np.full(self.n, float(a))
        if a.shape != (self.n,):
            raise ValueError(f'{name}: expected shape ({self.n},) (got {a.shape})')
        if np.any(np.isnan(a)):
            raise ValueError(f'{name}: must not be NaN')
        return a

    def _vec(self, name, value):
        a = np.asarray(value, dtype=float)
        if a.shape != (self.n,):
            raise ValueError(f'{name}: expected shape ({self.n},) (got {a.shape})')
        if not np.all(np.isfinite(a)):
            raise ValueError(f'{name}: must be finite (got {a})')
        return a

    # ------------------------------------------------------------------ spring
    def spring_torque(self, theta, q) -> np.ndarray:
        """Spring torque on the links ``tau = -dU/dq = K (theta - q)`` [N m] (001 eq. 2)."""
        return self.spring_torque_unchecked(self._vec('theta', theta), self._vec('q', q))

    def spring_torque_unchecked(self, theta: np.ndarray, q: np.ndarray) -> np.ndarray:
        """:meth:`spring_torque` without input validation, for hot loops (001 eq. 2).

        The caller guarantees float arrays of shape ``(n,)`` with finite entries (e.g. the
        outputs of :meth:`step_unchecked`); anything else gives undefined results.
        """
        if self.is_diagonal:
            return self._Kd * (theta - q)
        return self.K @ (theta - q)

    def spring_potential(self, theta, q) -> float:
        """``U = (theta - q)^T K (theta - q) / 2`` [J]."""
        d = self._vec('theta', theta) - self._vec('q', q)
        return 0.5 * float(d @ self.K @ d)

    def theta_for_torque(self, tau_des, q, *, clip: bool = True) -> np.ndarray:
        """Motor position that produces the spring torque ``tau_des`` at ``q`` (001 Remark 3):
        ``theta = tau^{-1}(tau_des) + q = K^{-1} tau_des + q`` [rad].

        With ``clip`` the result is clamped to the motor limits (then the torque is not exactly
        ``tau_des``; compare with :meth:`spring_torque`).
        """
        theta = self._K_inv @ self._vec('tau_des', tau_des) + self._vec('q', q)
        return self.clip_theta(theta) if clip else theta

    def clip_theta(self, theta) -> np.ndarray:
        """Clamp a motor position to ``[theta_min, theta_max]``."""
        return np.clip(self._vec('theta', theta), self.theta_min, self.theta_max)

    # ------------------------------------------------------------------ motor dynamics
    def motor_torque(self, theta, dtheta, theta_des) -> np.ndarray:
        """PD motor torque ``tau_m = -K_P (theta - theta_des) - K_D theta_d`` [N m] (001 §III-B),
        saturated at ``tau_max``; ``theta_des`` is clamped to the motor limits first.
        """
        th_des = np.clip(self._vec('theta_des', theta_des), self.theta_min, self.theta_max)
        tau_m = (-self.kp @ (self._vec('theta', theta) - th_des)
                 - self.kd @ self._vec('dtheta', dtheta))
        return np.clip(tau_m, -self.tau_max, self.tau_max)

    def motor_acceleration(self, theta, dtheta, q, theta_des) -> np.ndarray:
        """``theta_dd = B^{-1} (tau_m - tau)`` [rad/s^2] from ``B theta_dd + tau = tau_m``
        (001 §III-B).
        """
        rhs = self.motor_torque(theta, dtheta, theta_des) - self.spring_torque(theta, q)
        return np.linalg.solve(self.B, rhs)

    def step(self, theta, dtheta, q, theta_des, dt: float):
        """One semi-implicit Euler step of the motor dynamics with the link position ``q`` held.

        The velocity is updated first (the damping ``K_D`` taken implicitly, so stiff ``K_D / B``
        stays stable), then the position with the new velocity.  A motor that runs into a limit
        stops there (velocity set to zero).  While the torque saturates the step is explicit.
        ``theta_des`` is clamped to the motor limits first.

        Returns
        -------
        theta, dtheta : ndarray
            Motor position [rad] and velocity [rad/s] at ``t + dt``.

        Raises
        ------
        ValueError
            Mis-sized or non-finite vectors, ``dt`` not a finite number > 0.
        """
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not (
                math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt: must be a finite number > 0 (got {dt!r})')
        return self.step_unchecked(self._vec('theta', theta), self._vec('dtheta', dtheta),
                                   self._vec('q', q), self._vec('theta_des', theta_des),
                                   float(dt))

    def step_unchecked(self, theta: np.ndarray, dtheta: np.ndarray, q: np.ndarray,
                       theta_des: np.ndarray, dt: float):
        """:meth:`step` without input validation, for loops that call it every physics step.

        The caller guarantees float arrays of shape ``(n,)`` with finite entries and a float
        ``dt > 0`` (validated once at its own boundary); anything else gives undefined
        results.  Same update as :meth:`step` (it is the implementation of :meth:`step`); for
        diagonal ``B, K_P, K_D, K`` it runs element-wise (equal to the matrix form to
        round-off, ``test_actuator`` checks it).  The input arrays are not modified.
        """
        if self.is_diagonal:
            return self._step_diagonal(theta, dtheta, q, theta_des, dt)
        return self._step_matrix(theta, dtheta, q, theta_des, dt)

    def _step_matrix(self, theta, dtheta, q, theta_des, dt):
        """:meth:`step_unchecked` for general (non-diagonal) parameter matrices."""
        dt_cached, damp = self._damp_matrix
        if dt != dt_cached:
            damp = self.B + dt * self.kd
            self._damp_matrix = (dt, damp)
        th_des = np.clip(theta_des, self.theta_min, self.theta_max)
        tau = self.K @ (theta - q)
        # (B + dt K_D) dtheta' = B dtheta + dt (-K_P (theta - theta_des) - tau)
        f = -self.kp @ (theta - th_des)
        dtheta_new = np.linalg.solve(damp, self.B @ dtheta + dt * (f - tau))
        tau_m = f - self.kd @ dtheta_new
        if np.any(np.abs(tau_m) > self.tau_max):
            tau_m = np.clip(f - self.kd @ dtheta, -self.tau_max, self.tau_max)
            dtheta_new = dtheta + dt * np.linalg.solve(self.B, tau_m - tau)
        theta_new = theta + dt * dtheta_new
        hit = (theta_new < self.theta_min) | (theta_new > self.theta_max)
        if np.any(hit):
            theta_new = np.clip(theta_new, self.theta_min, self.theta_max)
            dtheta_new = np.where(hit, 0.0, dtheta_new)
        return theta_new, dtheta_new

    def _step_diagonal(self, theta, dtheta, q, theta_des, dt):
        """:meth:`step_unchecked` for diagonal ``B, K_P, K_D, K``: the same update as
        :meth:`_step_matrix`, joint by joint (the matrix products are then exact products,
        the solves divisions).
        """
        joints = self._joints
        dt_cached, damp = self._damp_diagonal
        if dt != dt_cached:
            damp = [b + dt * kd for b, _, kd, *_ in joints]
            self._damp_diagonal = (dt, damp)
        th, dth, ql, thd = theta.tolist(), dtheta.tolist(), q.tolist(), theta_des.tolist()
        tau, f, dth_new = [], [], []
        saturated = False
        for i, (b, neg_kp, kd, k, lo, hi, tm) in enumerate(joints):
            tau_i = k * (th[i] - ql[i])
            f_i = neg_kp * (th[i] - min(max(thd[i], lo), hi))
            d = (b * dth[i] + dt * (f_i - tau_i)) / damp[i]
            saturated |= abs(f_i - kd * d) > tm
            tau.append(tau_i)
            f.append(f_i)
            dth_new.append(d)
        if saturated:               # explicit step with the clipped torque, every joint
            for i, (b, _, kd, _, _, _, tm) in enumerate(joints):
                tau_m = min(max(f[i] - kd * dth[i], -tm), tm)
                dth_new[i] = dth[i] + dt * ((tau_m - tau[i]) / b)
        th_new = []
        for i, (*_, lo, hi, _) in enumerate(joints):
            x = th[i] + dt * dth_new[i]
            if x < lo or x > hi:    # hard stop: the motor stops at the limit
                x = min(max(x, lo), hi)
                dth_new[i] = 0.0
            th_new.append(x)
        return np.array(th_new), np.array(dth_new)

    def equilibrium(self, q, theta_des) -> np.ndarray:
        """Motor rest position [rad] for fixed ``q``:
        ``K_P (theta - theta_des) + K (theta - q) = 0``.
        """
        rhs = self.kp @ self._vec('theta_des', theta_des) + self.K @ self._vec('q', q)
        return np.linalg.solve(self.kp + self.K, rhs)

    def natural_frequency(self) -> float:
        """Highest motor-side natural frequency ``sqrt(eig(B^-1 (K_P + K)))`` [rad/s] (time-scale
        separation check and the step-size bound ``omega dt < 2``).
        """
        lam = np.linalg.eigvals(np.linalg.solve(self.B, self.kp + self.K))
        return float(np.sqrt(np.max(lam.real)))
