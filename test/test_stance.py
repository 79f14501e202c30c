"""Constrained stance dynamics (001 App. I) and stance modes in hip coordinates."""
import math

import numpy as np
import pytest

from modal_jump.core import legs
from modal_jump.core.modal import generalized_eigenmodes, select_mode
from modal_jump.core.stance import (StanceModalModel, constrained_inertia,
                                    constrained_stiffness)
from test_matching import TwoSegmentDouble


DOUBLE = TwoSegmentDouble(m_t=1.0, m_l=0.2, l=0.3, k1=10.0, k2=15.0)
QS = [np.array([0.5, -0.5]), np.array([0.2, -0.9]), np.array([0.9, -0.1]),
      np.array([-0.6, 0.4])]


def real_legs():
    return [legs.TwoSegmentLeg(m_t=1.0, m_l=0.2, l=0.3, k1=10.0, k2=15.0),
            legs.PantographLeg(m_t=0.5, m1=0.1, m2=0.2, m3=0.05, l1=0.05, l2=0.1, l3=0.05,
                               I1c=2e-4, I2c=0.2 * 0.1 ** 2 / 12, I3c=2e-4, k_lin=1.75,
                               alpha=1.0, beta=1.0, k_cub=0.5)]


ALL_LEGS = [DOUBLE] + real_legs()
IDS = ['double', 'two_segment', 'pantograph']


def fd(f, q, h=1e-6):
    """Central difference of f (array-valued) w.r.t. q, stacked as [i] = df/dq_i."""
    return np.array([(f(q + h * e) - f(q - h * e)) / (2 * h) for e in np.eye(len(q))])


def floating_base_mass_matrix(leg, q):
    """Free-floating inertia of trunk + two segments, q_full = (hip x, hip z, q1, q2).

    Independent of 000 eq. (9): point masses at the hip (m_t), thigh centre hip + l/2 e(q1),
    shank centre hip + l e(q1) + l/2 e(q2).
    """
    l, m_t, m_l = leg.l, leg.m_t, leg.m_l

    def ep(a):
        return np.array([math.cos(a), math.sin(a)])
    Jt = np.hstack([np.eye(2), np.zeros((2, 2))])
    J1 = np.hstack([np.eye(2), np.column_stack([0.5 * l * ep(q[0]), np.zeros(2)])])
    J2 = np.hstack([np.eye(2), np.column_stack([l * ep(q[0]), 0.5 * l * ep(q[1])])])
    return m_t * Jt.T @ Jt + m_l * (J1.T @ J1 + J2.T @ J2)


@pytest.mark.parametrize('q', QS)
def test_app1_pinned_foot_equals_eq9_in_hip_coordinates(q):
    """App. I, q_b = hip, phi = q_b + foot-from-hip(q_j): Phi_jb = -J^-1, Mbar = J^-T M9 J^-1."""
    Mf = floating_base_mass_matrix(DOUBLE, q)
    J = DOUBLE.hip_jacobian(q)
    Phi_jb = -np.linalg.inv(J)
    Mbar = constrained_inertia(Mf[:2, :2], Mf[:2, 2:], Mf[2:, 2:], Phi_jb)
    sm = StanceModalModel(DOUBLE)
    np.testing.assert_allclose(Mbar, sm.inertia(q), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(constrained_stiffness(np.diag([10.0, 15.0]), Phi_jb),
                               sm.stiffness(q), rtol=1e-12)
    # the generalized force of eq. (9) must be -Phi_jb^T tau = J^-T tau (virtual work:
    # f . dx = tau . dq); the printed Phi_jb^-T tau is -J^T tau, which is not.
    tau = np.array([0.7, -1.3])
    f = np.linalg.solve(J.T, tau)
    np.testing.assert_allclose(-Phi_jb.T @ tau, f, rtol=1e-12)
    assert np.linalg.norm(np.linalg.inv(Phi_jb).T @ tau - f) > 0.1


def test_app1_blocks_equal_direct_transformation():
    """App. I blocks (with d coordinates) equal T^T M T, T = [[I, 0], [-Phi_jb, -Phi_jd]]."""
    rng = np.random.default_rng(4)
    n_b, n_j = 2, 3
    B = rng.normal(size=(n_b + n_j, n_b + n_j))
    M = B @ B.T + np.eye(n_b + n_j)
    Kc = rng.normal(size=(n_j, n_j))
    K = Kc @ Kc.T + np.eye(n_j)
    P_b = rng.normal(size=(n_j, n_b))
    P_d = rng.normal(size=(n_j, n_j - n_b))
    T = np.block([[np.eye(n_b), np.zeros((n_b, n_j - n_b))], [-P_b, -P_d]])
    np.testing.assert_allclose(constrained_inertia(M[:n_b, :n_b], M[:n_b, n_b:], M[n_b:, n_b:],
                                                   P_b, P_d), T.T @ M @ T, rtol=1e-12, atol=1e-12)
    Kfull = np.zeros_like(M)
    Kfull[n_b:, n_b:] = K
    np.testing.assert_allclose(constrained_stiffness(K, P_b, P_d), T.T @ Kfull @ T,
                               rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match='Phi_jb'):
        constrained_inertia(M[:n_b, :n_b], M[:n_b, n_b:], M[n_b:, n_b:], P_b.T)
    with pytest.raises(ValueError, match='non-finite'):
        constrained_stiffness(K * np.nan, P_b)


@pytest.mark.parametrize('leg', ALL_LEGS, ids=IDS)
def test_task_matrix_derivatives_vs_fd(leg):
    """H = 1e-6 on O(1)-curvature trig terms: truncation ~1e-12, round-off ~1e-10 relative."""
    sm = StanceModalModel(leg)
    for q in QS[:3]:
        scale_m = np.max(np.abs(sm.inertia(q)))
        scale_k = np.max(np.abs(sm.stiffness(q)))
        np.testing.assert_allclose(sm.inertia_derivative(q), fd(sm.inertia, q),
                                   rtol=0, atol=1e-7 * scale_m)
        np.testing.assert_allclose(sm.stiffness_derivative(q), fd(sm.stiffness, q),
                                   rtol=0, atol=1e-7 * scale_k)


@pytest.mark.parametrize('leg', ALL_LEGS, ids=IDS)
def test_mode_agrees_with_general_path_and_fd(leg):
    sm = StanceModalModel(leg)
    for q in QS[:3]:
        for w_des in (None, [1.0, 0.0]):
            mj = sm.mode(q, w_des)
            lam, W = generalized_eigenmodes(sm.inertia(q), sm.stiffness(q))
            k = select_mode(W, [0.0, 1.0] if w_des is None else w_des)
            np.testing.assert_allclose(mj.lam, lam[k], rtol=1e-12)
            np.testing.assert_allclose(mj.w, W[:, k], rtol=0, atol=1e-12)
            np.testing.assert_allclose(mj.y, [math.atan2(W[0, k], W[1, k])], rtol=0, atol=1e-12)
            dy = fd(lambda x: sm.mode(x, w_des).y, q)[:, 0]
            np.testing.assert_allclose(mj.dy_dq[0], dy, rtol=0, atol=1e-7)


def test_massless_equal_springs_modes_along_leg_axis():
    """m_l = 0, k1 = k2: Mbar = m_t I and the bouncing mode is the leg axis, y = -x1."""
    leg = legs.TwoSegmentLeg(m_t=1.5, m_l=0.0, l=0.35, k1=8.0, k2=8.0)
    sm = StanceModalModel(leg)
    for q in QS:
        np.testing.assert_allclose(sm.inertia(q), 1.5 * np.eye(2), rtol=0, atol=1e-12)
        x1 = leg.task_coordinates(q)[0]        # polar angle of hip -> foot from the vertical
        np.testing.assert_allclose(sm.mode(q).y, [-x1], rtol=0, atol=1e-12)
        axis = -leg.hip_position(q) / np.linalg.norm(leg.hip_position(q))
        np.testing.assert_allclose(abs(sm.mode(q).w @ axis), 1.0, rtol=0, atol=1e-12)
        np.testing.assert_allclose(sm.mode(q, [1.0, 0.0]).w @ axis, 0.0, rtol=0, atol=1e-12)


def test_stance_bad_input():
    sm = StanceModalModel(DOUBLE)
    with pytest.raises(ValueError, match='singular leg configuration'):
        sm.mode([0.3, 0.3])
    with pytest.raises(ValueError, match='singular leg configuration'):
        sm.inertia([0.3, 0.3 + math.pi])        # folded knee
    with pytest.raises(ValueError, match='non-finite'):
        sm.mode([np.inf, 0.0])
    with pytest.raises(ValueError, match='shape'):
        sm.stiffness([0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match='w_des'):
        sm.mode(QS[0], [0.0, 0.0])
    with pytest.raises(TypeError, match='leg has no method'):
        StanceModalModel(object())


# --- 001 App. I from the pinocchio floating-base model (the URDF the bridge loads) ---------------

def _hopper_model():
    from modal_jump.core.pin_model import FloatingBaseModel
    from modal_jump.core.robots import load_robot
    params = load_robot('hopper')
    return params, FloatingBaseModel.from_params(params, min_inertia=0.0)


@pytest.mark.parametrize('qj', [(0.5, -0.5), (0.3, -0.8), (0.7, -0.2)])
def test_contact_stance_matrices_hopper_equal_pinned_leg_model(qj):
    """App. I with pinocchio's floating-base M and the foot Jacobian equals J^-T M9 J^-1.

    Two independent computations of the same stance inertia: the analytic leg (000 eq. 9) in
    hip coordinates, and 001 App. I from the URDF model with the contact constraint at the
    foot.  The base coordinates of the URDF are the trunk position, which differs from the
    hip by a constant offset, so both matrices are in the same coordinates.
    """
    from modal_jump.core.stance import contact_stance_matrices
    params, fb = _hopper_model()
    q = np.array([0.0, 0.4, *qj])
    M = fb.mass_matrix(q, paper=True)
    Jf = fb.foot_jacobians(q, paper=True)
    Mbar, Kbar = contact_stance_matrices(M, params.stiffness, Jf, fb.n_b)
    sm = StanceModalModel(params.two_segment_leg())
    np.testing.assert_allclose(Mbar, sm.inertia(np.array(qj)), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Kbar, sm.stiffness(np.array(qj)), rtol=1e-10, atol=1e-9)


def test_contact_stance_matrices_quadruped_kinetic_energy_and_tension():
    """Quadruped (n_b = 3, n_j = 4, one relaxed row d): x^T Mbar x / 2 is the kinetic energy of
    every joint motion that keeps both feet on the ground, Kbar likewise the joint spring
    energy, and the tension coordinate d has positive stiffness.
    """
    from modal_jump.core.pin_model import FloatingBaseModel
    from modal_jump.core.robots import load_robot
    from modal_jump.core.stance import contact_stance_matrices
    params = load_robot('quadruped')
    fb = FloatingBaseModel.from_params(params, min_inertia=0.0)
    q = np.array([0.0, 0.2, 0.05, 0.5, -0.4, 0.45, -0.55])
    M = fb.mass_matrix(q, paper=True)
    Jf = fb.foot_jacobians(q, paper=True)
    K = np.kron(np.eye(2), params.stiffness)      # fore (q1, q2), hind (q1, q2)
    Mbar, Kbar = contact_stance_matrices(M, K, Jf, fb.n_b, relaxed=(2,))
    assert Mbar.shape == (4, 4)
    np.testing.assert_allclose(Mbar, Mbar.T, rtol=0, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(Mbar) > 0)
    rng = np.random.default_rng(3)
    phi_q = Jf.reshape(-1, fb.nv)
    n_b = fb.n_b
    for _ in range(5):
        xdot = rng.normal(size=4)                  # (q_b dot, d dot)
        # constraint rows: phi_qb qb_dot + phi_qj qj_dot - D d_dot = 0
        rhs = -phi_q[:, :n_b] @ xdot[:n_b]
        rhs[2] += xdot[3]
        qj_dot = np.linalg.solve(phi_q[:, n_b:], rhs)
        v = np.concatenate([xdot[:n_b], qj_dot])
        np.testing.assert_allclose(xdot @ Mbar @ xdot, v @ M @ v, rtol=1e-10)
        np.testing.assert_allclose(xdot @ Kbar @ xdot, qj_dot @ K @ qj_dot, rtol=1e-10)
    assert Kbar[3, 3] > 0


def test_contact_stance_matrices_bad_input():
    from modal_jump.core.stance import contact_stance_matrices
    params, fb = _hopper_model()
    q = np.array([0.0, 0.4, 0.5, -0.5])
    M = fb.mass_matrix(q, paper=True)
    Jf = fb.foot_jacobians(q, paper=True)
    with pytest.raises(ValueError, match='foot_jacobians'):
        contact_stance_matrices(M, params.stiffness, Jf[:, :, :3], fb.n_b)
    with pytest.raises(ValueError, match='relaxed'):
        contact_stance_matrices(M, params.stiffness, Jf, fb.n_b, relaxed=(0,))
    straight = np.array([0.0, 0.4, 0.3, 0.3])     # knee straight: singular leg
    with pytest.raises(ValueError, match='singular'):
        contact_stance_matrices(fb.mass_matrix(straight, paper=True), params.stiffness,
                                fb.foot_jacobians(straight, paper=True), fb.n_b)
