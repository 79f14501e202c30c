"""Modal design matching: Problem 1 of 000 (eq. (8), appendix) and the modal gravity condition.

Problem 1 chooses a subset ``zeta_1`` of a leg's design parameters so that the eigenvectors of
the linearized dynamics, expressed in the task coordinates ``x = f(q)`` (polar angle, leg
length), point along the task axes at every configuration of a task set ``Q``::

    min_zeta1  sum_j sum_i 1/2 || y_i(wbar_i(q_j, zeta_1)) - y_i(e_i) ||^2         000 eq. (8)

with ``M_x = J^-T M J^-1``, ``K_x = J^-T K J^-1`` (``J = df/dq``) and the desired task-space
eigenvectors ``wbar_i^des = e_i``.  The appendix's Newton step is used in its Gauss-Newton
form (stacked residuals, see :func:`match_design`).

The second step of 000 §III-D, removing remaining coupling with the remaining parameters
``zeta_2``, is :func:`solve_modal_gravity` for the gravity term of 000 Remark 3 / eq. (24).

Notes
-----
*Direction chart.*  000's appendix maps every eigenvector to direction coordinates
``y(w)`` (001 eq. (15)) to remove the rank deficiency caused by ``||w|| = 1``.  The chart of
:func:`modal_jump.core.modal.direction_coordinates` is centred on the last axis; for the
desired direction ``e_i`` we apply it to ``w`` with component ``i`` moved last and the sign
chosen so that ``w_i > 0``.  Then ``y(e_i) = 0``, ``|y|`` is the angle between ``wbar_i`` and
``e_i`` (n = 2), and the residual is invariant to the eigenvector's sign — the global sign
convention ("last component > 0") is ambiguous exactly at ``e_1 = (1, 0)``, the polar target.

*Matrix derivatives.*  ``M`` is linear in the masses and inertias and ``K`` linear in the
stiffness parameters, so ``dM/dzeta_k = M(zeta + h e_k) - M(zeta)) / h`` is exact (not a
finite-difference approximation) for every variable of this module; :func:`match_design`
verifies that affinity once per run and refuses variables that change the kinematics.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import scipy.optimize

from modal_jump.core.config import Schema, integer, number, section, vector
from modal_jump.core.modal import (direction_coordinates, direction_jacobian,
                                   eigen_derivatives, generalized_eigenmodes)
from modal_jump.core.nonlinear_modes import modal_bias

__all__ = [
    'DesignError', 'DesignVariable', 'DesignResult', 'GravityResult', 'VARIABLES',
    'task_workspace', 'task_space_modes', 'direction_residuals', 'match_design',
    'direction_spread', 'solve_modal_gravity', 'modal_gravity_force', 'joint_space_modes',
    'DesignSettings', 'TwoSegmentConfig', 'PantographConfig', 'PantographDesign',
    'load_two_segment_config', 'load_pantograph_config', 'design_two_segment',
    'design_pantograph', 'TwoSegmentFile', 'PantographFile',
]


class DesignError(RuntimeError):
    """Problem 1 could not be solved (stalled, non-finite, singular configuration)."""


@dataclass(frozen=True)
class DesignVariable:
    """One design parameter of ``zeta_1`` and how it maps onto a leg model.

    Attributes
    ----------
    name : str
        Printed name, e.g. ``'k2/k1'``.
    get : callable ``leg -> float``
    put : callable ``(leg, value) -> leg``
        Return a copy of the leg with the variable set (``leg.with_params``).
    lower : float
        Physical lower bound; iterates are projected onto ``value >= lower``.
    scale : float
        Typical magnitude, for the step-size stopping rule and the matrix-derivative step.
    """

    name: str
    get: Callable
    put: Callable
    lower: float
    scale: float


#: Variables of the two papers' examples.  Stiffness-like variables keep a tiny positive
#: lower bound so that ``K`` stays positive definite on the boundary.
VARIABLES = {
    # two-segment leg, 000 §IV-A: zeta_1 = (m_l, k2/k1)
    'm_l': DesignVariable('m_l', lambda leg: leg.m_l,
                          lambda leg, v: leg.with_params(m_l=v), 0.0, 0.1),
    'k2/k1': DesignVariable('k2/k1', lambda leg: leg.k2 / leg.k1,
                            lambda leg, v: leg.with_params(k2=v * leg.k1), 1e-9, 1.0),
    # pantograph, 000 §IV-B: zeta_1 = (I1c + I3c, alpha), split I1c = I3c (000 §V-A)
    'I1c+I3c': DesignVariable('I1c+I3c', lambda leg: leg.I1c + leg.I3c,
                              lambda leg, v: leg.with_params(I1c=0.5 * v, I3c=0.5 * v),
                              0.0, 1e-4),
    'alpha': DesignVariable('alpha', lambda leg: leg.alpha,
                            lambda leg, v: leg.with_params(alpha=v), 1e-9, 1.0),
    # the remaining inertial parameter of the pantograph (eq. 24)
    'm3': DesignVariable('m3', lambda leg: leg.m3,
                         lambda leg, v: leg.with_params(m3=v), 0.0, 0.1),
}


@dataclass(frozen=True)
class DesignResult:
    """Outcome of :func:`match_design`.

    Attributes
    ----------
    names : tuple of str
        The variables ``zeta_1``.
    zeta : ndarray (N1,)
        Matched values ``zeta_1_hat`` (SI units of each parameter).
    zeta0 : ndarray (N1,)
        Starting values.
    leg : object
        The leg with ``zeta_1_hat`` substituted.
    cost : float
        Value of 000 eq. (8) at ``zeta_1_hat`` [rad^2].
    iterations : int
    converged : bool
    max_direction_error_rad : float
        Largest angle between a task-space eigenvector and its target ``e_i`` over ``Q`` [rad].
    max_direction_variation_rad : float
        Largest angle between the joint-space eigenvectors ``w_i(q)`` of one mode at two
        configurations of ``Q`` [rad] (0 for globally constant eigenvectors, 000 eq. (12), (22)).
    cost_history : tuple of float
        Cost before each iteration and at the end.
    zeta_history : tuple of ndarray
        The iterates, start first (all within the bounds).
    """

    names: tuple
    zeta: np.ndarray
    zeta0: np.ndarray
    leg: object
    cost: float
    iterations: int
    converged: bool
    max_direction_error_rad: float
    max_direction_variation_rad: float
    cost_history: tuple
    zeta_history: tuple = ()

    def as_dict(self) -> dict:
        return {'variables': dict(zip(self.names, map(float, self.zeta))),
                'start': dict(zip(self.names, map(float, self.zeta0))),
                'cost': self.cost, 'iterations': self.iterations,
                'converged': self.converged,
                'max_direction_error_rad': self.max_direction_error_rad,
                'max_direction_variation_rad': self.max_direction_variation_rad}


# ----------------------------------------------------------------------------------------
# task workspace and task-space eigenproblem
# ----------------------------------------------------------------------------------------

def _knee_gain(leg) -> float:
    """d(knee angle)/d(q2 - q1): 1 for the two-segment leg, beta for the pantograph."""
    return float(getattr(leg, 'beta', 1.0))


def task_workspace(leg, polar_range=(-0.5, 0.5), knee_range=(0.35, 2.1),
                   n_polar: int = 5, n_knee: int = 5) -> np.ndarray:
    """Grid ``Q`` of configurations covering a stance workspace, shape (n_polar*n_knee, 2).

    Parameters
    ----------
    leg : TwoSegmentLeg or PantographLeg
    polar_range : (float, float)
        Polar angle ``x1`` of the leg axis [rad] (000 eq. (11) / §IV-B formula).
    knee_range : (float, float)
        Relative knee angle ``q3`` [rad]: ``q2 - q1`` (two-segment) or ``beta (q2 - q1)``
        (pantograph).  Must exclude 0 (stretched leg: ``J`` singular).
    n_polar, n_knee : int
        Grid sizes (>= 1).

    Notes
    -----
    ``x1`` is linear in ``q`` for both legs, ``x1 = a . q``; ``a`` is read from
    ``leg.task_jacobian`` so the leg's own kinematics is used, not a copy.
    """
    lo_p, hi_p = map(float, polar_range)
    lo_k, hi_k = map(float, knee_range)
    if not all(map(math.isfinite, (lo_p, hi_p, lo_k, hi_k))):
        raise ValueError('task_workspace: ranges must be finite')
    if lo_p > hi_p or lo_k > hi_k:
        raise ValueError('task_workspace: ranges must be (low, high) with low <= high')
    if lo_k <= 0.0 <= hi_k or lo_k < 0.0 or hi_k >= math.pi:
        raise ValueError('task_workspace: knee_range must lie in (0, pi) — the stretched '
                         'leg is a singular configuration of the task coordinates')
    if int(n_polar) < 1 or int(n_knee) < 1:
        raise ValueError('task_workspace: grid sizes must be >= 1')
    kg = _knee_gain(leg)
    a = np.asarray(leg.task_jacobian(np.array([0.0, hi_k / kg])), dtype=float)[0]
    # x1 = a0 q1 + a1 q2, knee = kg (q2 - q1)  ->  2x2 linear system per grid point
    A = np.array([[a[0], a[1]], [-kg, kg]])
    out = []
    for x1 in np.linspace(lo_p, hi_p, int(n_polar)):
        for knee in np.linspace(lo_k, hi_k, int(n_knee)):
            out.append(np.linalg.solve(A, [x1, knee]))
    return np.array(out)


def _task_matrices(leg, q, theta=None):
    """``M_x = J^-T M J^-1``, ``K_x = J^-T K J^-1`` and ``J^-1`` at ``q`` (000 §III-D step 1)."""
    J = np.asarray(leg.task_jacobian(q), dtype=float)
    if not np.all(np.isfinite(J)) or abs(np.linalg.det(J)) < 1e-12 * max(1.0, np.abs(J).max()) ** 2:
        raise DesignError(f'task Jacobian singular at q = {np.round(q, 6).tolist()} '
                          '(stretched leg?)')
    Ji = np.linalg.inv(J)
    M = np.asarray(leg.mass_matrix(q), dtype=float)
    K = np.asarray(leg.stiffness(q, theta), dtype=float)
    Mx, Kx = Ji.T @ M @ Ji, Ji.T @ K @ Ji
    return 0.5 * (Mx + Mx.T), 0.5 * (Kx + Kx.T), Ji


def _assign(W: np.ndarray) -> np.ndarray:
    """Column index of ``W`` assigned to each target axis ``e_i`` (one-to-one, max sum |cos|)."""
    rows, cols = scipy.optimize.linear_sum_assignment(-np.abs(W))
    order = np.empty(W.shape[0], dtype=int)
    order[rows] = cols
    return order


def task_space_modes(leg, q, theta=None):
    """Eigenmodes of the linearized dynamics in task coordinates, ordered like the task axes.

    Returns
    -------
    lam : ndarray (n,)
        ``lam[i]`` belongs to the eigenvector nearest ``e_i`` [1/s^2].
    Wbar : ndarray (n, n)
        Unit task-space eigenvectors (column ``i`` nearest ``e_i``) of ``M_x``, ``K_x``.
    """
    Mx, Kx, _ = _task_matrices(leg, np.asarray(q, dtype=float), theta)
    lam, Wb = generalized_eigenmodes(Mx, Kx)
    order = _assign(Wb)
    return lam[order], Wb[:, order]


def _centred_chart(w: np.ndarray, i: int):
    """Direction coordinates of ``w`` in the chart centred on ``e_i`` and ``dy/dw``.

    Moves component ``i`` last and flips the sign so that it is positive, then uses
    001 eq. (15) (:func:`direction_coordinates`).  ``y(e_i) = 0``.
    """
    n = w.shape[0]
    perm = [k for k in range(n) if k != i] + [i]
    s = 1.0 if w[i] >= 0.0 else -1.0
    P = np.eye(n)[perm] * s
    v = P @ w
    return direction_coordinates(v), direction_jacobian(v) @ P


def _matrix_derivatives(leg, variables, zeta, q_list, theta):
    """``dM/dzeta_k``, ``dK/dzeta_k`` at each ``q`` — exact for parameters entering affinely."""
    n_var = len(variables)
    legs_plus = []
    for k, var in enumerate(variables):
        h = max(abs(zeta[k]), var.scale)
        legs_plus.append((h, var.put(leg, zeta[k] + h)))
    out = []
    for q in q_list:
        M0, K0 = leg.mass_matrix(q), leg.stiffness(q, theta)
        n = M0.shape[0]
        dM, dK = np.zeros((n_var, n, n)), np.zeros((n_var, n, n))
        for k, (h, lp) in enumerate(legs_plus):
            dM[k] = (lp.mass_matrix(q) - M0) / h
            dK[k] = (lp.stiffness(q, theta) - K0) / h
        out.append((dM, dK))
    return out


def _check_affine(leg, variables, zeta, q, theta):
    """Refuse variables that enter ``M``/``K`` non-affinely or change the task kinematics."""
    for k, var in enumerate(variables):
        h = max(abs(zeta[k]), var.scale)
        l1, l2 = var.put(leg, zeta[k] + h), var.put(leg, zeta[k] + 2.0 * h)
        if not np.allclose(l1.task_jacobian(q), leg.task_jacobian(q), rtol=0, atol=0):
            raise DesignError(f'{var.name}: changes the task kinematics; only inertial and '
                              'elastic design variables are supported')
        for name, f in (('M', lambda L: L.mass_matrix(q)), ('K', lambda L: L.stiffness(q, theta))):
            a, b, c = f(leg), f(l1), f(l2)
            scale = max(np.abs(a).max(), np.abs(c).max(), 1e-300)
            if np.abs(c - 2.0 * b + a).max() > 1e-9 * scale:
                raise DesignError(f'{var.name}: {name} is not affine in this variable; '
                                  'the exact-difference derivative does not apply')


def direction_residuals(leg, configurations, theta=None, variables=None, zeta=None):
    """Stacked residuals ``y_i(wbar_i(q_j))`` of 000 eq. (8) and (optionally) their Jacobian.

    Parameters
    ----------
    leg : leg model
    configurations : array_like (N_q, n)
        The set ``Q`` [rad].
    theta : array_like (n,), optional
        Motor rest positions for ``leg.stiffness`` [rad].
    variables : sequence of DesignVariable, optional
        If given (with ``zeta``, the current values), the Jacobian is returned too.

    Returns
    -------
    r : ndarray (N_q * n * (n-1),)
        Direction coordinates of every task-space eigenvector in the chart centred on its
        target ``e_i`` [rad]; ``r = 0`` is ideal matching.
    Jr : ndarray (len(r), N1), only with ``variables``
        ``dr/dzeta_1``: ``H_i G_i`` of the appendix, ``G_i = dwbar_i/dzeta_1`` from the
        closed-form eigenvector derivative (001 App. II) of ``M_x``, ``K_x``.
    """
    Q = np.atleast_2d(np.asarray(configurations, dtype=float))
    if not np.all(np.isfinite(Q)):
        raise ValueError('configurations: contain non-finite entries')
    derivs = None
    if variables is not None:
        derivs = _matrix_derivatives(leg, variables, zeta, Q, theta)
    rows, jac = [], []
    for j, q in enumerate(Q):
        Mx, Kx, Ji = _task_matrices(leg, q, theta)
        lam, Wb = generalized_eigenmodes(Mx, Kx)
        order = _assign(Wb)
        if derivs is not None:
            dM, dK = derivs[j]
            dMx = np.einsum('ab,kbc,cd->kad', Ji.T, dM, Ji)
            dKx = np.einsum('ab,kbc,cd->kad', Ji.T, dK, Ji)
        for i in range(Q.shape[1]):
            w = Wb[:, order[i]]
            y, H = _centred_chart(w, i)
            rows.append(y)
            if derivs is not None:
                _, G = eigen_derivatives(Mx, Kx, dMx, dKx, lam[order[i]], w)
                jac.append(H @ G)
    r = np.concatenate(rows)
    if derivs is None:
        return r
    return r, np.vstack(jac)


def direction_spread(leg, configurations, theta=None) -> tuple[float, float]:
    """Largest task-space misalignment and joint-space eigenvector variation over ``Q`` [rad].

    Returns
    -------
    max_error : float
        ``max_{j,i} angle(wbar_i(q_j), e_i)``.
    max_variation : float
        ``max_{i, j, k} angle(w_i(q_j), w_i(q_k))`` of the joint-space eigenvectors (sign
        ignored), the modes matched to the task axes through ``J w``.
    """
    Q = np.atleast_2d(np.asarray(configurations, dtype=float))
    err = 0.0
    cols = []
    for q in Q:
        _, Wb = task_space_modes(leg, q, theta)
        for i in range(Q.shape[1]):
            w = Wb[:, i]
            err = max(err, math.atan2(float(np.linalg.norm(np.delete(w, i))), abs(float(w[i]))))
        lam, W = generalized_eigenmodes(leg.mass_matrix(q), leg.stiffness(q, theta))
        JW = np.asarray(leg.task_jacobian(q), dtype=float) @ W
        JW /= np.linalg.norm(JW, axis=0)
        cols.append(W[:, _assign(JW)])
    C = np.array(cols)                                   # (N_q, n, n_modes)
    var = 0.0
    for i in range(C.shape[2]):
        U = C[:, :, i]                                   # unit rows
        for a in U:
            # angle via atan2(|a - (a.b) b|, |a.b|): accurate near 0, unlike arccos
            dots = U @ a
            perp = np.linalg.norm(a[None, :] - dots[:, None] * U, axis=1)
            var = max(var, float(np.max(np.arctan2(perp, np.abs(dots)))))
    return err, var


# ----------------------------------------------------------------------------------------
# Problem 1
# ----------------------------------------------------------------------------------------

def _resolve(variables) -> list:
    out = []
    for v in variables:
        if isinstance(v, DesignVariable):
            out.append(v)
        elif v in VARIABLES:
            out.append(VARIABLES[v])
        else:
            raise ValueError(f'unknown design variable {v!r} (known: {", ".join(VARIABLES)})')
    if not out:
        raise ValueError('variables: need at least one design variable')
    return out


def match_design(leg, variables: Sequence, configurations, *, zeta0=None, theta=None,
                 gamma: float = 1.0, tol: float = 1e-10, cost_tol: float = 1e-26,
                 max_iter: int = 50) -> DesignResult:
    """Solve Problem 1, 000 eq. (8), by the Newton step of 000's appendix.

    Iteration (Gauss-Newton on the stacked residuals ``r`` of :func:`direction_residuals`,
    with ``Jr = [H_i G_i]``)::

        dzeta = -gamma * argmin_d || r + Jr d ||,
        zeta <- P(zeta + t dzeta),   t = 1, 1/2, ... until the cost decreases,

    where ``P`` projects onto the physical bounds (``m_l >= 0``, inertias >= 0, stiffness
    ratios > 0).  The appendix writes the step with the sums ``sum_j sum_i H_i (w_i - w_des)``
    and ``sum H_i G_i``; summed literally that is one scalar equation for N1 = 2 unknowns
    when n = 2, so the residuals are stacked (the normal equations of eq. (8)).  ``H_i (w_i -
    w_des)`` is the linearization of ``y(w_i) - y(w_des)``; the exact difference is used.

    Parameters
    ----------
    leg : leg model with ``with_params``
        Fixed parameters ``zeta_2`` and the start of ``zeta_1`` (unless ``zeta0``).
    variables : sequence of str or DesignVariable
        ``zeta_1``, e.g. ``('m_l', 'k2/k1')`` or ``('I1c+I3c', 'alpha')``.
    configurations : array_like (N_q, n)
        ``Q`` [rad], e.g. from :func:`task_workspace`.
    zeta0 : array_like (N1,), optional
        Start values (projected onto the bounds).
    theta : array_like (n,), optional
        Motor rest positions for the stiffness [rad].
    gamma : float in (0, 1]
        Step length of the appendix.
    tol : float
        Stop when every ``|dzeta_k| <= tol * max(|zeta_k|, scale_k)``.
    cost_tol : float
        Stop when the cost (eq. 8) is below this [rad^2] (exact matching).
    max_iter : int

    Returns
    -------
    DesignResult
        ``converged`` is False when ``max_iter`` was reached; the caller decides.

    Raises
    ------
    ValueError
        Bad arguments (unknown variable, non-finite start, gamma out of range).
    DesignError
        Non-affine variable, singular configuration, or a step that cannot reduce the cost
        while the first-order optimality test fails.
    """
    vars_ = _resolve(variables)
    if not (0.0 < float(gamma) <= 1.0):
        raise ValueError(f'gamma: must be in (0, 1] (got {gamma})')
    if int(max_iter) < 1:
        raise ValueError('max_iter: must be >= 1')
    Q = np.atleast_2d(np.asarray(configurations, dtype=float))
    if Q.ndim != 2 or Q.shape[0] < 1 or not np.all(np.isfinite(Q)):
        raise ValueError('configurations: need a finite (N_q, n) array')
    lower = np.array([v.lower for v in vars_])
    scale = np.array([v.scale for v in vars_])
    if zeta0 is None:
        zeta = np.array([float(v.get(leg)) for v in vars_])
    else:
        zeta = np.asarray(zeta0, dtype=float).reshape(-1)
        if zeta.shape != (len(vars_),) or not np.all(np.isfinite(zeta)):
            raise ValueError(f'zeta0: need {len(vars_)} finite values (got {zeta0!r})')
    zeta = np.maximum(zeta, lower)
    start = zeta.copy()

    def put(z):
        out = leg
        for v, val in zip(vars_, z):
            out = v.put(out, float(val))
        return out

    def cost_of(z):
        r = direction_residuals(put(z), Q, theta)
        return 0.5 * float(r @ r)

    _check_affine(put(zeta), vars_, zeta, Q[0], theta)
    history = []
    iterates = [zeta.copy()]
    converged = False
    it = 0
    for it in range(1, int(max_iter) + 1):
        cur = put(zeta)
        r, Jr = direction_residuals(cur, Q, theta, vars_, zeta)
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(Jr))):
            raise DesignError('non-finite residual or Jacobian')
        cost = 0.5 * float(r @ r)
        history.append(cost)
        if cost <= cost_tol:
            converged, it = True, it - 1
            break
        d = -float(gamma) * np.linalg.lstsq(Jr, r, rcond=None)[0]
        t = 1.0
        while True:
            z_new = np.maximum(zeta + t * d, lower)
            if cost_of(z_new) < cost:
                break
            t *= 0.5
            if t < 1e-6:
                z_new = None
                break
        if z_new is None:
            # no descent along the projected Gauss-Newton direction: accept if first-order
            # optimal (gradient zero on free variables, pointing outward on active bounds)
            g = Jr.T @ r
            free = ~((zeta <= lower) & (g > 0.0))
            ref = np.linalg.norm(Jr, axis=0) * np.linalg.norm(r)
            if cost <= 1e-20 or np.all(np.abs(g[free]) <= 1e-8 * ref[free]):
                converged, it = True, it - 1
                break
            raise DesignError(f'stalled at {dict(zip((v.name for v in vars_), zeta.tolist()))}'
                              f' with cost {cost:.3e}')
        step = z_new - zeta
        zeta = z_new
        iterates.append(zeta.copy())
        if np.all(np.abs(step) <= tol * np.maximum(np.abs(zeta), scale)):
            converged = True
            break
    final = put(zeta)
    r = direction_residuals(final, Q, theta)
    history.append(0.5 * float(r @ r))
    err, var = direction_spread(final, Q, theta)
    return DesignResult(names=tuple(v.name for v in vars_), zeta=zeta, zeta0=start, leg=final,
                        cost=history[-1], iterations=it, converged=converged,
                        max_direction_error_rad=err, max_direction_variation_rad=var,
                        cost_history=tuple(history), zeta_history=tuple(iterates))


# ----------------------------------------------------------------------------------------
# modal gravity condition, 000 Remark 3 / eq. (24)
# ----------------------------------------------------------------------------------------

def modal_gravity_force(leg, W, z) -> np.ndarray:
    """Modal gravity bias ``bhat_g(z) = W^T dU_g/dq|_{q = W z}`` (gravity part of 000 eq. (17)).

    The modal bias of :func:`modal_jump.core.nonlinear_modes.modal_bias` at ``z_dot = 0``.
    """
    W = np.asarray(W, dtype=float)
    return modal_bias(leg, W, z, np.zeros(W.shape[0]))


@dataclass(frozen=True)
class GravityResult:
    """Outcome of :func:`solve_modal_gravity`.

    Attributes
    ----------
    name : str
        Parameter solved for (e.g. ``'m3'``).
    value : float
        Least-squares value [SI].
    leg : object
        The leg with ``value`` substituted.
    max_residual : float
        ``max_z |bhat_g,mode(z)|`` at ``value`` over the samples [N m].
    scale : float
        ``max_z |bhat_g,mode(z)|`` with the parameter at 0, for a relative judgement [N m].
    """

    name: str
    value: float
    leg: object
    max_residual: float
    scale: float


def solve_modal_gravity(leg, W, *, mode: int = 0, variable='m3',
                        z_samples=None) -> GravityResult:
    """Choose one parameter so that ``bhat_g,mode(z) = 0`` on the other modes' axis.

    000 Remark 3: with ``q = W z`` (``W`` of 000 eq. (22)), the unidirectional invariance of
    modal gravity ``bhat_g,1(z1 = 0, z2) = 0`` for all ``z2`` gives 000 eq. (24) for ``m3``.
    Here it is solved numerically as least squares over samples of ``z2``; ``U_g`` is linear
    in the masses, so ``bhat_g`` is affine in ``m3`` and the least-squares solution is
    explicit (``a + m b``; ``m = -a.b / b.b``).

    Parameters
    ----------
    leg : leg model
    W : array_like (2, 2)
        Modal matrix, column ``mode`` is the mode that must not be driven by gravity.
    mode : int
        Index of that mode (0: the polar mode of eq. (22)).
    variable : str or DesignVariable
    z_samples : array_like, optional
        Values of the other modal coordinate [rad]; default 41 samples in [-0.6, 0.6].

    Raises
    ------
    ValueError
        Bad ``W`` or ``mode``; gravity does not depend on the variable.
    """
    W = np.asarray(W, dtype=float)
    if W.shape != (2, 2) or not np.all(np.isfinite(W)) or abs(np.linalg.det(W)) < 1e-12:
        raise ValueError('W: need a finite, regular 2x2 modal matrix')
    if mode not in (0, 1):
        raise ValueError(f'mode: must be 0 or 1 (got {mode})')
    var = _resolve([variable])[0]
    zs = np.linspace(-0.6, 0.6, 41) if z_samples is None else np.asarray(z_samples, float)
    if zs.ndim != 1 or zs.size < 1 or not np.all(np.isfinite(zs)):
        raise ValueError('z_samples: need a finite 1-D array')
    other = 1 - mode

    def b(L):
        out = []
        for s in zs:
            z = np.zeros(2)
            z[other] = s
            out.append(modal_gravity_force(L, W, z)[mode])
        return np.array(out)

    L0, L1, L2 = var.put(leg, 0.0), var.put(leg, 1.0), var.put(leg, 2.0)
    a, b1, b2 = b(L0), b(L1), b(L2)
    slope = b1 - a
    if np.abs(b2 - 2.0 * b1 + a).max() > 1e-9 * max(np.abs(b2).max(), 1e-300):
        raise DesignError(f'{var.name}: modal gravity is not affine in this variable')
    if not np.any(slope):
        raise ValueError(f'{var.name}: modal gravity does not depend on it')
    value = -float(a @ slope) / float(slope @ slope)
    if value < var.lower:
        raise DesignError(f'{var.name}: the gravity condition needs {value:.6g} < '
                          f'{var.lower} (non-physical)')
    solved = var.put(leg, value)
    return GravityResult(name=var.name, value=value, leg=solved,
                         max_residual=float(np.abs(b(solved)).max()),
                         scale=float(np.abs(a).max()))


# ----------------------------------------------------------------------------------------
# the two examples of 000 §IV and their configuration files
# ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class DesignSettings:
    """Numerical settings of Problem 1 from the ``design`` section of a config file.

    ``start`` maps the design-variable names of :data:`VARIABLES` to their starting values;
    the ranges are in rad (the file gives degrees).
    """

    start: dict
    polar_range: tuple          # [rad]
    knee_range: tuple           # [rad]
    n_polar: int
    n_knee: int
    gamma: float
    tol: float
    max_iter: int


@dataclass(frozen=True)
class TwoSegmentConfig:
    leg: object                 # TwoSegmentLeg
    design: DesignSettings


@dataclass(frozen=True)
class PantographConfig:
    """``leg`` holds the fixed parameters of 000 §V-A (the keys of
    :data:`modal_jump.core.invariance.SECTION_VA_PARAMS`); ``invariance`` the §V-A settings.
    """

    leg: dict
    design: DesignSettings
    invariance: dict


# -- schemas of config/two_segment.yaml and config/pantograph.yaml (modal_jump.core.config) --

@dataclass(frozen=True)
class TwoSegmentLegSchema(Schema):
    """``leg:`` of ``two_segment.yaml``: the two-segment leg of 000 §IV-A."""

    m_t: float = number('kg', gt=0, doc='trunk mass at the hip')
    m_l: float = number('kg', ge=0, doc='mass of each segment')
    l: float = number('m', gt=0, doc='segment length')  # noqa: E741  (000's symbol)
    k1: float = number('N m/rad', gt=0, doc='hip spring')
    k2: float = number('N m/rad', gt=0, doc='pulley spring')
    g: float = number('m/s^2', ge=0, default=9.81)


@dataclass(frozen=True)
class PantographLegSchema(Schema):
    """``leg:`` of ``pantograph.yaml``: the fixed parameters of the pantograph (000 §IV-B, §V-A)."""

    m_t: float = number('kg', gt=0, doc='trunk mass')
    m1: float = number('kg', ge=0, doc='thigh mass')
    m2: float = number('kg', ge=0, doc='shank mass')
    l1: float = number('m', gt=0, doc='thigh length')
    l3: float = number('m', gt=0, doc='foot length')
    k_lin: float = number('N m/rad', gt=0, doc='linear spring')
    k_cub: float = number('N m/rad^3', ge=0, doc='cubic spring term')
    beta: float = number('-', gt=0, lt=2, doc='hip/knee coupling q3 = beta (q2 - q1)')
    g: float = number('m/s^2', ge=0, default=9.81)


@dataclass(frozen=True)
class WorkspaceSchema(Schema):
    """``design.workspace:``: the task set Q, polar angle x knee angle (:func:`task_workspace`)."""

    polar_range_deg: tuple = vector(2, 'deg', ge=-89, le=89, order='<=')
    knee_range_deg: tuple = vector(2, 'deg', gt=0, le=179, order='<=')
    n_polar: int = integer('samples', ge=1, le=50, default=5)
    n_knee: int = integer('samples', ge=1, le=50, default=5)


@dataclass(frozen=True)
class TwoSegmentStartSchema(Schema):
    """``design.start:`` for ``zeta_1 = (m_l, k2/k1)`` (bounds of :data:`VARIABLES`)."""

    m_l: float = number('kg', ge=0)
    k2_over_k1: float = number('-', gt=0, key='k2/k1')


@dataclass(frozen=True)
class PantographStartSchema(Schema):
    """``design.start:`` for ``zeta_1 = (I1c + I3c, alpha)`` and the gravity variable ``m3``."""

    inertia_sum: float = number('kg m^2', ge=0, key='I1c+I3c')
    alpha: float = number('-', gt=0)
    m3: float = number('kg', ge=0)


def _gauss_newton_settings():
    """The Gauss-Newton fields shared by both ``design:`` sections (000 appendix)."""
    return dict(gamma=number('-', gt=0, le=1, default=1.0, doc='step length'),
                tol=number('-', gt=0, default=1e-10, doc='relative step tolerance'),
                max_iter=integer('iterations', ge=1, le=1000, default=50))


@dataclass(frozen=True)
class TwoSegmentDesignSchema(Schema):
    """``design:`` of ``two_segment.yaml``."""

    start: TwoSegmentStartSchema = section(TwoSegmentStartSchema)
    workspace: WorkspaceSchema = section(WorkspaceSchema)
    gamma: float = _gauss_newton_settings()['gamma']
    tol: float = _gauss_newton_settings()['tol']
    max_iter: int = _gauss_newton_settings()['max_iter']


@dataclass(frozen=True)
class PantographDesignSchema(Schema):
    """``design:`` of ``pantograph.yaml``."""

    start: PantographStartSchema = section(PantographStartSchema)
    workspace: WorkspaceSchema = section(WorkspaceSchema)
    gamma: float = _gauss_newton_settings()['gamma']
    tol: float = _gauss_newton_settings()['tol']
    max_iter: int = _gauss_newton_settings()['max_iter']


@dataclass(frozen=True)
class InvarianceSchema(Schema):
    """``invariance:`` of ``pantograph.yaml``: the simulation of 000 §V-A (Fig. 4)."""

    equilibrium_deg: float = number('deg', gt=0, le=80, default=30.0,
                                    doc='radial modal coordinate of the static equilibrium')
    deflection_deg: float = number('deg', ge=-80, le=80, default=-15.0,
                                   doc='initial deflection along the radial mode')
    duration: float = number('s', gt=0, le=600, default=2.0)
    mismatch_factor: float = number('-', gt=0, default=1.5,
                                    doc='case #2: alpha = factor * beta / (2 - beta)')
    rtol: float = number('-', ge=1e-14, le=1e-3, default=1e-10)
    atol: float = number('rad', ge=1e-16, le=1e-3, default=1e-12)


@dataclass(frozen=True)
class TwoSegmentFile(Schema):
    """``config/two_segment.yaml``."""

    leg: TwoSegmentLegSchema = section(TwoSegmentLegSchema)
    design: TwoSegmentDesignSchema = section(TwoSegmentDesignSchema)


@dataclass(frozen=True)
class PantographFile(Schema):
    """``config/pantograph.yaml``; a missing ``invariance:`` section takes the defaults."""

    leg: PantographLegSchema = section(PantographLegSchema)
    design: PantographDesignSchema = section(PantographDesignSchema)
    invariance: InvarianceSchema = section(InvarianceSchema, fill=True)


def _design_settings(d) -> DesignSettings:
    """:class:`DesignSettings` from a validated ``design:`` section (degrees -> rad)."""
    ws = d.workspace
    return DesignSettings(start=d.start.to_dict(),
                          polar_range=tuple(math.radians(v) for v in ws.polar_range_deg),
                          knee_range=tuple(math.radians(v) for v in ws.knee_range_deg),
                          n_polar=ws.n_polar, n_knee=ws.n_knee, gamma=d.gamma, tol=d.tol,
                          max_iter=d.max_iter)


def load_two_segment_config(path) -> TwoSegmentConfig:
    """Read and validate ``config/two_segment.yaml`` (:class:`TwoSegmentFile`).

    Raises
    ------
    ConfigError
        Naming the file, the field and its allowed range.
    """
    from modal_jump.core.legs import TwoSegmentLeg
    f = TwoSegmentFile.load(path)
    return TwoSegmentConfig(leg=TwoSegmentLeg(**f.leg.to_dict()),
                            design=_design_settings(f.design))


def load_pantograph_config(path) -> PantographConfig:
    """Read and validate ``config/pantograph.yaml`` (:class:`PantographFile`).

    Raises
    ------
    ConfigError
        Naming the file, the field and its allowed range.
    """
    f = PantographFile.load(path)
    return PantographConfig(leg=f.leg.to_dict(), design=_design_settings(f.design),
                            invariance=f.invariance.to_dict())


def _workspace(leg, s: DesignSettings) -> np.ndarray:
    return task_workspace(leg, s.polar_range, s.knee_range, s.n_polar, s.n_knee)


def design_two_segment(cfg: TwoSegmentConfig) -> DesignResult:
    """Problem 1 for the two-segment leg, ``zeta_1 = (m_l, k2/k1)`` (000 §IV-A; answer (0, 1))."""
    s = cfg.design
    z0 = [s.start['m_l'], s.start['k2/k1']]
    return match_design(cfg.leg, ('m_l', 'k2/k1'), _workspace(cfg.leg, s), zeta0=z0,
                        gamma=s.gamma, tol=s.tol, max_iter=s.max_iter)


@dataclass(frozen=True)
class PantographDesign:
    """Problem 1 and the modal gravity condition for the pantograph (000 §IV-B).

    Attributes
    ----------
    first : DesignResult
        Problem 1 with the starting ``m3``.
    gravity : GravityResult
        ``m3`` from ``bhat_g,1(z1 = 0, z2) = 0`` with the eigenvectors of ``first`` (eq. 24).
    final : DesignResult
        Problem 1 again with that ``m3`` (eq. 20 contains ``m3``; the gravity condition does
        not depend on ``I1c + I3c`` or ``alpha``, so one round suffices).
    W : ndarray (2, 2)
        Unit joint-space eigenvectors of the final design (columns polar, radial).
    """

    first: DesignResult
    gravity: GravityResult
    final: DesignResult
    W: np.ndarray


def joint_space_modes(leg, q, theta=None) -> tuple[np.ndarray, np.ndarray]:
    """Joint-space eigenmodes ordered like the task axes (column ``i`` has ``J w`` nearest ``e_i``)."""
    lam, W = generalized_eigenmodes(leg.mass_matrix(q), leg.stiffness(q, theta))
    JW = np.asarray(leg.task_jacobian(q), dtype=float) @ W
    order = _assign(JW / np.linalg.norm(JW, axis=0))
    return lam[order], W[:, order]


def design_pantograph(cfg: PantographConfig) -> PantographDesign:
    """Problem 1 for ``zeta_1 = (I1c + I3c, alpha)`` (linear springs, 000 §IV-B-1), then eq. (24).

    The leg is built from the fixed parameters with ``l2 = l1 + l3``, ``I2c = m2 l2^2/12`` and
    ``k_cub = 0`` (000 §IV-B-1: the eigenvectors of the linearization are matched with linear
    elasticity; the cubic term only enters the simulation of §V-A).
    """
    from modal_jump.core.legs import PantographLeg
    p, s = cfg.leg, cfg.design
    l2 = p['l1'] + p['l3']
    leg = PantographLeg(m_t=p['m_t'], m1=p['m1'], m2=p['m2'], m3=s.start['m3'], l1=p['l1'],
                        l2=l2, l3=p['l3'], I1c=0.5 * s.start['I1c+I3c'], I2c=p['m2'] * l2 ** 2 / 12,
                        I3c=0.5 * s.start['I1c+I3c'], k_lin=p['k_lin'],
                        alpha=s.start['alpha'], beta=p['beta'], k_cub=0.0, g=p['g'])
    Q = _workspace(leg, s)
    kw = dict(gamma=s.gamma, tol=s.tol, max_iter=s.max_iter)
    first = match_design(leg, ('I1c+I3c', 'alpha'), Q, **kw)
    _, W = joint_space_modes(first.leg, Q[len(Q) // 2])
    grav = solve_modal_gravity(first.leg, W, mode=0, variable='m3')
    final = match_design(grav.leg, ('I1c+I3c', 'alpha'), Q, **kw)
    _, W = joint_space_modes(final.leg, Q[len(Q) // 2])
    return PantographDesign(first=first, gravity=grav, final=final, W=W)
