"""Constrained stance dynamics and the stance modes in hip coordinates (001 §III-C, §IV-A, App. I).

Two layers:

* :func:`constrained_inertia`, :func:`constrained_stiffness` — 001 App. I for a floating-base
  model with contact constraints ``phi(q_b, d, q_j) = 0``.  They equal ``T^T M T`` and
  ``T^T K_x T`` with ``T = d q / d(q_b, d) = [[I, 0], [-Phi_jb, -Phi_jd]]`` (checked in the
  tests against a direct derivation).
* :class:`StanceModalModel` — one leg with the point foot pinned at the origin and the trunk a
  translating point mass at the hip: task coordinates ``x`` = hip ``(x, z)`` [m],
  ``Mbar = J^-T M J^-1``, ``Kbar = J^-T K J^-1`` (``J`` = hip Jacobian), their closed-form
  derivatives, and the selected mode with ``dy/dq`` — the ``mode_fn`` of
  :func:`modal_jump.core.matching.match_mode`.

Linearization (001 eq. 10): the motors are held (``theta`` const) and the mode describes small
oscillations about the equilibrium ``q = theta``.  There the spring torque vanishes, so the
term ``(d J^-1/dq)^T tau`` of the task-space Hessian is exactly zero and ``Kbar = J^-T K J^-1``
is exact; gravity is not part of the stiffness (000 footnote 2, 001 eq. 10), and no
Jacobian-derivative (centrifugal) term enters a linearization about rest.
"""
from __future__ import annotations

import math

import numpy as np

from .legs import SingularLegError
from .matching import ModeJacobian
from .modal import _congruence, _eig2, _eigen_derivatives2_f

__all__ = ['constrained_inertia', 'constrained_stiffness', 'contact_stance_matrices',
           'StanceModalModel']


def _mat(name, A, shape=None):
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or (shape is not None and A.shape != shape):
        raise ValueError(f'{name}: expected shape {shape} (got {A.shape})')
    if not np.all(np.isfinite(A)):
        raise ValueError(f'{name}: contains non-finite entries')
    return A


def constrained_inertia(M_bb, M_bj, M_jj, Phi_jb, Phi_jd=None) -> np.ndarray:
    """Inertia of the constrained stance dynamics in ``x = (q_b, d)`` (001 App. I, eq. (9)).

    ``Mbar_bb = M_bb - M_bj Phi_jb - Phi_jb^T M_bj^T + Phi_jb^T M_jj Phi_jb``,
    ``Mbar_bd = -M_bj Phi_jd + Phi_jb^T M_jj Phi_jd``, ``Mbar_dd = Phi_jd^T M_jj Phi_jd``,
    with ``Phi_jb = (dphi/dq_j)^-1 dphi/dq_b``, ``Phi_jd = (dphi/dq_j)^-1 dphi/dd``.

    Parameters
    ----------
    M_bb : (n_b, n_b), M_bj : (n_b, n_j), M_jj : (n_j, n_j)
        Blocks of the free-floating inertia matrix (001 eq. 1).
    Phi_jb : (n_j, n_b)
    Phi_jd : (n_j, n_j - n_b) or None
        ``None`` when the stance is fully actuated (``n_b = n_j``, no coordinates ``d``).

    Returns
    -------
    ndarray, shape (n_j, n_j) (or (n_b, n_b) without ``d``)
    """
    M_bb = _mat('M_bb', M_bb)
    n_b = M_bb.shape[0]
    M_jj = _mat('M_jj', M_jj)
    n_j = M_jj.shape[0]
    M_bj = _mat('M_bj', M_bj, (n_b, n_j))
    P_b = _mat('Phi_jb', Phi_jb, (n_j, n_b))
    A = M_bj @ P_b
    bb = M_bb - A - A.T + P_b.T @ M_jj @ P_b
    if Phi_jd is None:
        return 0.5 * (bb + bb.T)
    P_d = _mat('Phi_jd', Phi_jd)
    if P_d.shape[0] != n_j:
        raise ValueError(f'Phi_jd: expected {n_j} rows (got shape {P_d.shape})')
    bd = -M_bj @ P_d + P_b.T @ M_jj @ P_d
    dd = P_d.T @ M_jj @ P_d
    out = np.block([[bb, bd], [bd.T, dd]])
    return 0.5 * (out + out.T)


def constrained_stiffness(K, Phi_jb, Phi_jd=None) -> np.ndarray:
    """Stiffness of the constrained stance dynamics in ``x = (q_b, d)`` (001 App. I).

    ``Kbar_bb = Phi_jb^T K Phi_jb``, ``Kbar_bd = Phi_jb^T K Phi_jd``,
    ``Kbar_dd = Phi_jd^T K Phi_jd``
    (= ``T^T K T`` restricted to the joint block; exact at the spring equilibrium).

    Parameters
    ----------
    K : (n_j, n_j)
        Joint stiffness (Hessian of the elastic potential) [N m/rad].
    Phi_jb, Phi_jd
        As in :func:`constrained_inertia`.
    """
    K = _mat('K', K)
    n_j = K.shape[0]
    if K.shape != (n_j, n_j):
        raise ValueError(f'K: must be square (got {K.shape})')
    P = _mat('Phi_jb', Phi_jb)
    if P.shape[0] != n_j:
        raise ValueError(f'Phi_jb: expected {n_j} rows (got shape {P.shape})')
    if Phi_jd is not None:
        P_d = _mat('Phi_jd', Phi_jd)
        if P_d.shape[0] != n_j:
            raise ValueError(f'Phi_jd: expected {n_j} rows (got shape {P_d.shape})')
        P = np.hstack([P, P_d])
    out = P.T @ K @ P
    return 0.5 * (out + out.T)


def contact_stance_matrices(M, K, foot_jacobians, n_b, relaxed=()):
    """Stance inertia and stiffness of a floating-base robot with point feet (001 §III-C, App. I).

    The contact constraints (001 eq. 3) hold every foot at its touchdown point,
    ``phi = p_feet(q_b, q_j) - c - D d = 0``; the rows listed in ``relaxed`` are "relaxed" by
    the artificial coordinates ``d`` (one per relaxed row, ``dphi/dd = -D``), so that
    ``dim(q_b) + dim(d) = dim(q_j)`` (001 §III-C).  With ``dphi/dq = J_feet`` this gives
    ``Phi_jb = (dphi/dq_j)^-1 dphi/dq_b``, ``Phi_jd = (dphi/dq_j)^-1 dphi/dd`` and the matrices
    of :func:`constrained_inertia` / :func:`constrained_stiffness`.

    Parameters
    ----------
    M : (nv, nv)
        Free-floating inertia matrix (001 eq. 1), base coordinates first.
    K : (n_j, n_j)
        Joint stiffness [N m/rad] in the same joint coordinates as ``M``.
    foot_jacobians : (n_feet, 2, nv)
        ``d p_foot / dq`` (x, z rows) of the feet in contact.
    n_b : int
        Number of base coordinates.
    relaxed : sequence of int
        Indices into the stacked constraint rows ``(foot0_x, foot0_z, foot1_x, ...)`` that the
        coordinates ``d`` relax, e.g. ``(2,)`` for the hind foot's horizontal position of a
        two-legged planar stance: ``tau_d`` is then the internal tension between the legs.

    Returns
    -------
    Mbar, Kbar : ndarray, shape (n_b + len(relaxed),) * 2
        In task coordinates ``x = (q_b, d)``.

    Raises
    ------
    ValueError
        Mis-sized input, ``2 n_feet != n_j`` or ``n_b + len(relaxed) != n_j`` (the stance is
        not fully / over-actuated as 001 assumes), or a singular ``dphi/dq_j`` (a leg at a
        singular configuration).
    """
    M = _mat('M', M)
    nv = M.shape[0]
    if M.shape != (nv, nv):
        raise ValueError(f'M: must be square (got {M.shape})')
    Jf = np.asarray(foot_jacobians, dtype=float)
    if Jf.ndim != 3 or Jf.shape[1:] != (2, nv):
        raise ValueError(f'foot_jacobians: expected shape (n_feet, 2, {nv}) (got {Jf.shape})')
    if not np.all(np.isfinite(Jf)):
        raise ValueError('foot_jacobians: must be finite')
    n_b = int(n_b)
    n_j = nv - n_b
    phi_q = Jf.reshape(-1, nv)
    if phi_q.shape[0] != n_j:
        raise ValueError(f'{Jf.shape[0]} feet give {phi_q.shape[0]} constraints for {n_j} joints: '
                         'App. I needs square dphi/dq_j')
    relaxed = tuple(int(r) for r in relaxed)
    if n_b + len(relaxed) != n_j or len(set(relaxed)) != len(relaxed) \
            or any(not 0 <= r < n_j for r in relaxed):
        raise ValueError(f'relaxed: need n_j - n_b = {n_j - n_b} distinct rows in [0, {n_j}) '
                         f'(got {relaxed})')
    phi_qb, phi_qj = phi_q[:, :n_b], phi_q[:, n_b:]
    cond = np.linalg.cond(phi_qj)
    if not (math.isfinite(cond) and cond < 1e10):
        raise ValueError(f'singular contact Jacobian dphi/dq_j (condition {cond:.3g})')
    Phi_jb = np.linalg.solve(phi_qj, phi_qb)
    Phi_jd = None
    if relaxed:
        phi_d = np.zeros((n_j, len(relaxed)))
        for k, r in enumerate(relaxed):
            phi_d[r, k] = -1.0
        Phi_jd = np.linalg.solve(phi_qj, phi_d)
    Mbar = constrained_inertia(M[:n_b, :n_b], M[:n_b, n_b:], M[n_b:, n_b:], Phi_jb, Phi_jd)
    Kbar = constrained_stiffness(K, Phi_jb, Phi_jd)
    return Mbar, Kbar


#: |det J| / (|J|_F^2 / 2) below this is treated as a singular leg (straight or folded knee).
SINGULAR_TOL = 1e-6


class StanceModalModel:
    """Stance modes of a leg on a translating trunk, foot pinned, in hip coordinates (x, z).

    Parameters
    ----------
    leg
        Any model with ``mass_matrix(q)``, ``mass_matrix_derivative(q)`` (n, n, n),
        ``hip_position(q)``, ``hip_jacobian(q)`` (2, n), ``hip_jacobian_derivative(q)`` (n, 2, n)
        and ``stiffness(q, theta)`` with n = 2 (e.g. ``legs.TwoSegmentLeg``,
        ``legs.PantographLeg``).

    Notes
    -----
    The inertia and stiffness are 001 eq. (10) / App. I for the pinned foot: with
    ``q_b`` = hip position and ``phi = q_b - hip_position(q_j)`` one has ``Phi_jb = -J^-1`` and
    ``Mbar = J^-T M J^-1`` when ``M`` is the stance mass matrix of 000 eq. (9) (trunk included).
    The stiffness is the joint Hessian at ``theta = q`` (motors holding the current
    configuration, 001 §IV-A); since ``U_e`` depends on ``q - theta`` only, it is constant along
    ``theta = q`` and ``dK/dq = 0`` there.
    """

    def __init__(self, leg):
        for name in ('mass_matrix', 'mass_matrix_derivative', 'hip_position', 'hip_jacobian',
                     'hip_jacobian_derivative', 'stiffness'):
            if not callable(getattr(leg, name, None)):
                raise TypeError(f'StanceModalModel: leg has no method {name}()')
        self.leg = leg
        # K(q, theta = q) is the spring Hessian at zero deflection: constant because U_e
        # depends on q - theta only (ARCHITECTURE.md).  Evaluated once; also the reason why
        # dK/dq = 0 in the derivatives below.
        z = np.zeros(2)
        K0 = np.asarray(leg.stiffness(z, z), dtype=float)
        if K0.shape != (2, 2) or not np.all(np.isfinite(K0)):
            raise ValueError(f'leg.stiffness: expected a finite 2x2 matrix (got {K0!r})')
        self._K0 = 0.5 * (K0 + K0.T)
        self._K0_list = self._K0.tolist()
        # (M, dM, J, dJ) as nested floats for mode(): the legs of ``legs`` offer an unvalidated
        # float kernel (mode() validates q once itself); other legs (pinocchio, test doubles)
        # go through their public methods.
        fast = getattr(leg, '_stance_terms_f', None)
        self._terms = fast if callable(fast) else self._terms_generic

    def _terms_generic(self, q0, q1):
        leg, q = self.leg, np.array([q0, q1])
        return tuple(np.asarray(f(q), dtype=float).tolist() for f in (
            leg.mass_matrix, leg.mass_matrix_derivative, leg.hip_jacobian,
            leg.hip_jacobian_derivative))

    # -- kinematics ---------------------------------------------------------------------------
    def _q(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        self._q2(q)
        return q

    @staticmethod
    def _q2(q) -> tuple[float, float]:
        """Validated ``q`` as two floats."""
        q = np.asarray(q, dtype=float)
        if q.shape != (2,):
            raise ValueError(f'q: must have shape (2,) (got {q.shape})')
        q0, q1 = q.tolist()
        if not (math.isfinite(q0) and math.isfinite(q1)):
            raise ValueError('q: contains non-finite entries')
        return q0, q1

    def hip_position(self, q) -> np.ndarray:
        """Hip relative to the foot [m] (leg kinematics)."""
        return np.asarray(self.leg.hip_position(self._q(q)), dtype=float)

    def hip_jacobian(self, q) -> np.ndarray:
        """``d hip / dq`` [m/rad], shape (2, 2)."""
        return np.asarray(self.leg.hip_jacobian(self._q(q)), dtype=float)

    def _jinv(self, q):
        J = np.asarray(self.leg.hip_jacobian(q), dtype=float)
        det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
        if not abs(det) > SINGULAR_TOL * 0.5 * float(np.sum(J * J)):
            raise SingularLegError(f'singular leg configuration at q = {q.tolist()} '
                             f'(hip Jacobian det = {det:.3g}; straight or folded knee)')
        return np.array([[J[1, 1], -J[0, 1]], [-J[1, 0], J[0, 0]]]) / det

    def _dA(self, q, A):
        """``d(J^-1)/dq_i = -J^-1 (dJ/dq_i) J^-1``, shape (2, 2, 2)."""
        dJ = np.asarray(self.leg.hip_jacobian_derivative(q), dtype=float)
        return -A @ dJ @ A

    def _joint_stiffness(self, q, theta):
        if theta is None:
            return self._K0
        return np.asarray(self.leg.stiffness(q, theta), dtype=float)

    # -- task-space matrices -------------------------------------------------------------------
    def inertia(self, q) -> np.ndarray:
        """``Mbar(q) = J^-T M J^-1`` [kg] (001 eq. 10, App. I with ``Phi_jb = -J^-1``)."""
        q = self._q(q)
        A = self._jinv(q)
        Mb = A.T @ np.asarray(self.leg.mass_matrix(q), dtype=float) @ A
        return 0.5 * (Mb + Mb.T)

    def stiffness(self, q, theta=None) -> np.ndarray:
        """``Kbar(q) = J^-T K J^-1`` [N/m] (001 eq. 10); ``theta=None`` means ``theta = q``.

        For ``theta != q`` this is still ``J^-T K(q, theta) J^-1``, which omits the
        ``(dJ^-1/dq)^T tau`` term of the true task-space Hessian (it is zero only at rest).
        """
        q = self._q(q)
        A = self._jinv(q)
        Kb = A.T @ self._joint_stiffness(q, theta) @ A
        return 0.5 * (Kb + Kb.T)

    def inertia_derivative(self, q) -> np.ndarray:
        """``dMbar/dq_i``, shape (2, 2, 2) [kg/rad], ``[i]`` = w.r.t. ``q_i``."""
        q = self._q(q)
        A = self._jinv(q)
        dA = self._dA(q, A)
        M = np.asarray(self.leg.mass_matrix(q), dtype=float)
        dM = np.asarray(self.leg.mass_matrix_derivative(q), dtype=float)
        X = np.swapaxes(dA, 1, 2) @ M @ A
        return X + np.swapaxes(X, 1, 2) + A.T @ dM @ A

    def stiffness_derivative(self, q) -> np.ndarray:
        """``dKbar/dq_i`` along ``theta = q``, shape (2, 2, 2) [N/(m rad)] (joint ``dK/dq = 0``)."""
        q = self._q(q)
        A = self._jinv(q)
        dA = self._dA(q, A)
        X = np.swapaxes(dA, 1, 2) @ self._joint_stiffness(q, None) @ A
        return X + np.swapaxes(X, 1, 2)

    # -- the mode -----------------------------------------------------------------------------
    def mode(self, q, w_des=None) -> ModeJacobian:
        """Selected stance mode at ``q`` and ``dy/dq`` (001 eq. 11-12, 15, App. II).

        Parameters
        ----------
        q : array_like, shape (2,)
            Leg configuration [rad]; motors assumed to hold ``theta = q``.
        w_des : array_like, shape (2,), optional
            Desired mode in hip coordinates; the nearest eigenvector is selected (001 §IV-B).
            Default ``(0, 1)``: the most vertical mode (largest ``|w[1]|``), the bouncing mode
            of a hopping leg whose axis is within 45 deg of the vertical.

        Returns
        -------
        ModeJacobian
            ``lam`` [1/s^2], ``w`` (unit, ``w[1] >= 0``), ``y = atan2(w0, w1)`` [rad],
            ``dy_dq`` (1, 2) [rad/rad].

        Raises
        ------
        ValueError
            Non-finite / mis-sized input or a singular leg configuration.
        """
        q0, q1 = self._q2(q)
        if w_des is None:
            d0, d1 = 0.0, 1.0
        else:
            wd = np.asarray(w_des, dtype=float)
            if wd.shape != (2,):
                raise ValueError('w_des: must be a finite non-zero 2-vector')
            d0, d1 = wd.tolist()
            if not (math.isfinite(d0) and math.isfinite(d1) and (d0 != 0.0 or d1 != 0.0)):
                raise ValueError('w_des: must be a finite non-zero 2-vector')
        # Plain floats from here on: this runs inside the matching loop at controller rate,
        # where numpy's per-call overhead on 2x2 arrays dominates.  Every product below is
        # a written-out 2x2 one.
        M, dM, ((j00, j01), (j10, j11)), dJ = self._terms(q0, q1)
        det = j00 * j11 - j01 * j10
        if not abs(det) > SINGULAR_TOL * 0.5 * (j00 * j00 + j01 * j01 + j10 * j10 + j11 * j11):
            raise SingularLegError(f'singular leg configuration at q = {[q0, q1]} '
                             f'(hip Jacobian det = {det:.3g}; straight or folded knee)')
        a00, a01, a10, a11 = j11 / det, -j01 / det, -j10 / det, j00 / det     # A = J^-1
        (m11, m12), (_, m22) = _congruence(a00, a01, a10, a11, M[0][0],
                                           0.5 * (M[0][1] + M[1][0]), M[1][1])
        K = self._K0_list
        (k11, k12), (_, k22) = _congruence(a00, a01, a10, a11, K[0][0], K[0][1], K[1][1])
        if not all(map(math.isfinite, (m11, m12, m22, k11, k12, k22))):
            raise ValueError(f'non-finite stance inertia or stiffness at q = {[q0, q1]}')
        if not (m11 > 0.0 and m11 * m22 - m12 * m12 > 0.0):
            raise ValueError(f'stance inertia not positive definite at q = {[q0, q1]}')
        # d Mbar/dq_i = S + S^T + A^T dM_i A,  d Kbar/dq_i = T + T^T  with P = dJ_i A,
        # S = -P^T Mbar, T = -P^T Kbar  (from d(J^-1) = -J^-1 dJ J^-1; dK/dq = 0, class doc)
        dMb, dKb = [], []
        for ((g00, g01), (g10, g11)), (b0, b1) in zip(dJ, dM):
            p00, p01 = g00 * a00 + g01 * a10, g00 * a01 + g01 * a11
            p10, p11 = g10 * a00 + g11 * a10, g10 * a01 + g11 * a11
            s00, s01 = p00 * m11 + p10 * m12, p00 * m12 + p10 * m22
            s10, s11 = p01 * m11 + p11 * m12, p01 * m12 + p11 * m22
            t00, t01 = p00 * k11 + p10 * k12, p00 * k12 + p10 * k22
            t10, t11 = p01 * k11 + p11 * k12, p01 * k12 + p11 * k22
            (e00, e01), (_, e11) = _congruence(a00, a01, a10, a11, b0[0],
                                               0.5 * (b0[1] + b1[0]), b1[1])
            o = e01 - s01 - s10
            dMb.append(((e00 - 2.0 * s00, o), (o, e11 - 2.0 * s11)))
            o = -t01 - t10
            dKb.append(((-2.0 * t00, o), (o, -2.0 * t11)))
        res = _eig2(m11, m12, m22, k11, k12, k22)
        if res is None:
            raise ValueError(f'repeated stance eigenvalue at q = {[q0, q1]}: '
                             'the mode direction is not defined')
        lam1, lam2, (wa, wb) = res
        if abs(wa[0] * d0 + wa[1] * d1) >= abs(wb[0] * d0 + wb[1] * d1):   # 001 §IV-B
            lam, (w0, w1) = lam1, wa
        else:
            lam, (w0, w1) = lam2, wb
        Mb, Kb = ((m11, m12), (m12, m22)), ((k11, k12), (k12, k22))
        _, ((a0, b0), (a1, b1)) = _eigen_derivatives2_f(Mb, Kb, dMb, dKb, lam, w0, w1)
        # dy/dw of y = atan2(w0, w1) for a unit w is (w1, -w0)      (001 eq. 15)
        dy0, dy1 = w1 * a0 - w0 * b0, w1 * a1 - w0 * b1
        if not (math.isfinite(dy0) and math.isfinite(dy1)):
            raise ValueError(f'non-finite mode Jacobian at q = {[q0, q1]}')
        return ModeJacobian(lam=lam, w=np.array([w0, w1]), y=np.array([math.atan2(w0, w1)]),
                            dy_dq=np.array([[dy0, dy1]]))

