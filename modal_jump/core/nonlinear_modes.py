"""Eigenvectors and eigenmodes of nonlinear dynamics; modal transformation (000 §III, eq. 7, 14-17).

Works with any model offering ``mass_matrix(q)``, ``coriolis_force(q, dq)`` (= C(q, dq) dq),
``gravity_force(q)`` (= dU_g/dq) and ``elastic_force(q, theta)`` (= dU_e/dq), e.g. the legs of
:mod:`modal_jump.core.legs`.  Dynamics 000 eq. (1)-(2)::

    M(q) q_ddot + C(q, q_dot) q_dot + dU_g/dq + dU_e/dq = 0.

Eq. (7) residual (000 Def. 1)
-----------------------------
At ``q = q0 + w z``, ``q_dot = w z_dot`` the free acceleration is
``a = -M^-1 (b + dU_e/dq)``.  Eq. (7) asks for a scalar ``z_ddot`` with ``a = w z_ddot``.  We
take the least-squares ``z_ddot = w.a / w.w`` and report the *acceleration residual*
``r = a - w z_ddot`` [rad/s^2], the part of ``a`` orthogonal to ``w`` (Euclidean metric of the
configuration coordinates).  ``r = 0`` at every grid point is exactly eq. (7) there; a force
residual ``M r`` would be an equivalent choice but mixes in the inertia.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.integrate import solve_ivp

__all__ = ['EigenvectorResidual', 'eigenvector_residual', 'mode_complement',
           'eigenmode_deviation', 'InvarianceCheck', 'check_eigenmode_invariance',
           'modal_mass_matrix', 'modal_elastic_force', 'modal_bias']


def _vector(name, v, n=None):
    v = np.asarray(v, dtype=float)
    if v.ndim != 1 or (n is not None and v.shape[0] != n):
        raise ValueError(f'{name}: must be a vector of length {n if n else "n"} '
                         f'(got shape {v.shape})')
    if not np.all(np.isfinite(v)):
        raise ValueError(f'{name}: contains non-finite entries')
    return v


def _unit(name, w, n=None):
    w = _vector(name, w, n)
    nrm = float(np.linalg.norm(w))
    if nrm == 0.0:
        raise ValueError(f'{name}: must be non-zero')
    return w / nrm


def _free_acceleration(model, q, dq, theta):
    f = (np.asarray(model.coriolis_force(q, dq), dtype=float)
         + np.asarray(model.gravity_force(q), dtype=float)
         + np.asarray(model.elastic_force(q, theta), dtype=float))
    return -np.linalg.solve(np.asarray(model.mass_matrix(q), dtype=float), f)


@dataclasses.dataclass(frozen=True)
class EigenvectorResidual:
    """Eq. (7) over a grid: ``[i, j]`` belongs to ``(z[i], z_dot[j])``.

    Attributes
    ----------
    z, z_dot : ndarray
        Grid [rad (of the unit w), rad/s].
    z_ddot : ndarray, shape (len(z), len(z_dot))
        Least-squares modal acceleration [rad/s^2].
    residual : ndarray, shape (len(z), len(z_dot), n)
        Off-mode acceleration ``a - w z_ddot`` [rad/s^2].
    acceleration_norm : ndarray, shape (len(z), len(z_dot))
        ``|a|`` for scale [rad/s^2].
    """

    z: np.ndarray
    z_dot: np.ndarray
    z_ddot: np.ndarray
    residual: np.ndarray
    acceleration_norm: np.ndarray

    @property
    def max_residual(self) -> float:
        """Largest ``|a - w z_ddot|`` over the grid [rad/s^2]."""
        return float(np.max(np.linalg.norm(self.residual, axis=-1)))

    @property
    def max_relative_residual(self) -> float:
        """Largest ``|a - w z_ddot| / |a|`` over points with ``a != 0`` [-]."""
        r = np.linalg.norm(self.residual, axis=-1)
        a = self.acceleration_norm
        mask = a > 0.0
        return float(np.max(r[mask] / a[mask])) if np.any(mask) else 0.0


def eigenvector_residual(model, q0, w, z, z_dot, theta=None) -> EigenvectorResidual:
    """Residual of 000 eq. (7) (Def. 1) for a candidate eigenvector ``w`` about ``q0``.

    Parameters
    ----------
    model
        Dynamics with ``mass_matrix``, ``coriolis_force``, ``gravity_force``, ``elastic_force``.
    q0 : array_like, shape (n,)
        Equilibrium configuration [rad] (with the rest positions ``theta``).
    w : array_like, shape (n,)
        Candidate eigenvector (normalized here, eq. 6).
    z, z_dot : array_like, 1-D
        Grid of modal displacements [rad] and velocities [rad/s].
    theta : array_like, optional
        Motor rest positions for ``elastic_force`` (model default if ``None``).

    Raises
    ------
    ValueError
        Non-finite or mis-sized input, or ``q0`` not an equilibrium (``|a(q0, 0)|`` larger than
        1e-8 of the largest acceleration on the grid).
    """
    q0 = _vector('q0', q0)
    n = q0.shape[0]
    w = _unit('w', w, n)
    z = _vector('z', np.atleast_1d(z))
    z_dot = _vector('z_dot', np.atleast_1d(z_dot))
    zdd = np.empty((z.size, z_dot.size))
    res = np.empty((z.size, z_dot.size, n))
    anorm = np.empty((z.size, z_dot.size))
    for i, zi in enumerate(z):
        for j, zdj in enumerate(z_dot):
            a = _free_acceleration(model, q0 + w * zi, w * zdj, theta)
            s = float(w @ a)
            zdd[i, j] = s
            res[i, j] = a - w * s
            anorm[i, j] = float(np.linalg.norm(a))
    a0 = float(np.linalg.norm(_free_acceleration(model, q0, np.zeros(n), theta)))
    if a0 > 1e-8 * max(float(np.max(anorm)), 1e-300) and a0 > 1e-12:
        raise ValueError(f'q0: not an equilibrium (|q_ddot(q0, 0)| = {a0:.3g} rad/s^2); '
                         'eq. (7) is defined about an equilibrium (pass theta)')
    return EigenvectorResidual(z=z, z_dot=z_dot, z_ddot=zdd, residual=res,
                               acceleration_norm=anorm)


def mode_complement(w) -> np.ndarray:
    """Orthonormal ``W_bar`` (n, n-1) with ``W_bar^T w = 0`` (000 Def. 2)."""
    w = _unit('w', w)
    # Householder-free: the last n-1 left singular vectors of w span ker(w^T)
    U, _, _ = np.linalg.svd(w[:, None])
    return U[:, 1:]


def eigenmode_deviation(w, q0, q, dq):
    """Distance of states from the eigenmode set ``W`` of 000 Def. 2.

    ``W = {(q, q_dot) : W_bar^T (q - q0) = 0, W_bar^T q_dot = 0}``; returned are
    ``|W_bar^T (q - q0)|`` [rad] and ``|W_bar^T q_dot|`` [rad/s] per state.

    Parameters
    ----------
    w : (n,), q0 : (n,)
    q, dq : array_like, shape (n,) or (k, n)
    """
    w = _unit('w', w)
    n = w.shape[0]
    q0 = _vector('q0', q0, n)
    q = np.atleast_2d(np.asarray(q, dtype=float))
    dq = np.atleast_2d(np.asarray(dq, dtype=float))
    if q.shape[-1] != n or dq.shape != q.shape:
        raise ValueError(f'q {q.shape} and dq {dq.shape} must both be (k, {n})')
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
        raise ValueError('q, dq: contain non-finite entries')
    Wb = mode_complement(w)
    dev_q = np.linalg.norm((q - q0) @ Wb, axis=-1)
    dev_dq = np.linalg.norm(dq @ Wb, axis=-1)
    return dev_q, dev_dq


@dataclasses.dataclass(frozen=True)
class InvarianceCheck:
    """Trajectory from a state on the mode and its distance from ``W`` (000 Def. 2)."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    deviation_q: np.ndarray
    deviation_dq: np.ndarray
    modal_amplitude: np.ndarray

    @property
    def max_deviation_q(self) -> float:
        """Largest off-mode configuration deviation [rad]."""
        return float(np.max(self.deviation_q))

    @property
    def max_deviation_dq(self) -> float:
        """Largest off-mode velocity deviation [rad/s]."""
        return float(np.max(self.deviation_dq))


def check_eigenmode_invariance(model, q0, w, z0, z_dot0, duration, theta=None, *,
                               rtol=1e-10, atol=1e-12, n_samples=200) -> InvarianceCheck:
    """Integrate 000 eq. (1) from ``(q0 + w z0, w z_dot0)`` and measure the distance from ``W``.

    If ``w`` spans an eigenmode (Def. 2) the deviation stays at integration-error level.
    Uses ``model.forward_dynamics(q, dq, theta)`` and ``scipy.integrate.solve_ivp`` (DOP853).

    Parameters
    ----------
    duration : float
        Simulated time [s], > 0.
    rtol, atol : float
        Integrator tolerances (absolute in rad, rad/s).
    n_samples : int
        Output samples (the deviation is evaluated there).
    """
    q0 = _vector('q0', q0)
    n = q0.shape[0]
    w = _unit('w', w, n)
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f'duration: must be > 0 (got {duration})')
    if not (math.isfinite(z0) and math.isfinite(z_dot0)):
        raise ValueError('z0, z_dot0: must be finite')
    x0 = np.concatenate([q0 + w * z0, w * z_dot0])

    def rhs(_t, x):
        return np.concatenate([x[n:], model.forward_dynamics(x[:n], x[n:], theta)])

    t_eval = np.linspace(0.0, duration, int(n_samples))
    sol = solve_ivp(rhs, (0.0, duration), x0, method='DOP853', t_eval=t_eval,
                    rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f'check_eigenmode_invariance: integration failed ({sol.message})')
    q, dq = sol.y[:n].T, sol.y[n:].T
    dev_q, dev_dq = eigenmode_deviation(w, q0, q, dq)
    return InvarianceCheck(t=sol.t, q=q, dq=dq, deviation_q=dev_q, deviation_dq=dev_dq,
                           modal_amplitude=(q - q0) @ w)


def _modal_args(W, z, q0):
    W = np.asarray(W, dtype=float)
    if W.ndim != 2 or W.shape[0] != W.shape[1]:
        raise ValueError(f'W: must be a square modal matrix (got shape {W.shape})')
    if not np.all(np.isfinite(W)):
        raise ValueError('W: contains non-finite entries')
    n = W.shape[0]
    if abs(np.linalg.det(W)) < 1e-12 * max(1.0, float(np.max(np.abs(W)))) ** n:
        raise ValueError('W: must be non-singular (a change of coordinates)')
    z = _vector('z', z, n)
    q0 = np.zeros(n) if q0 is None else _vector('q0', q0, n)
    return W, z, q0 + W @ z


def modal_mass_matrix(model, W, z, q0=None) -> np.ndarray:
    """``M_hat(z) = W^T M(q) W`` at ``q = q0 + W z`` (000 eq. (15)) [kg m^2 per unit z^2].

    000 writes ``q = W z`` (``q0 = 0``); ``q0`` shifts the origin of the modal coordinates.
    """
    W, _, q = _modal_args(W, z, q0)
    return W.T @ np.asarray(model.mass_matrix(q), dtype=float) @ W


def modal_elastic_force(model, W, z, theta=None, q0=None) -> np.ndarray:
    """``dU_e/dz = W^T dU_e/dq`` at ``q = q0 + W z`` (000 eq. (16)) [N m per unit z]."""
    W, _, q = _modal_args(W, z, q0)
    return W.T @ np.asarray(model.elastic_force(q, theta), dtype=float)


def modal_bias(model, W, z, z_dot, q0=None) -> np.ndarray:
    """``b_hat = W^T (C(q, q_dot) W z_dot + dU_g/dq)`` at ``q = q0 + W z`` (000 eq. (17)).

    With ``q_dot = W z_dot`` the Coriolis vector is ``model.coriolis_force(q, W z_dot)``.
    The modal dynamics is then ``M_hat z_ddot + dU_e/dz = -b_hat`` (000 eq. (14)).
    """
    W, _, q = _modal_args(W, z, q0)
    n = W.shape[0]
    z_dot = _vector('z_dot', z_dot, n)
    dq = W @ z_dot
    return W.T @ (np.asarray(model.coriolis_force(q, dq), dtype=float)
                  + np.asarray(model.gravity_force(q), dtype=float))
