"""Modal-matching recursion (001 eq. 14, 16-18) on a two-segment leg and synthetic models."""
import math

import numpy as np
import pytest

from modal_jump.core.matching import (MatchingError, MatchingInputError, ModeJacobian,
                                      match_mode, match_mode_implicit, nullspace_row)
from modal_jump.core.modal import (direction_coordinates, direction_jacobian,
                                   eigen_derivatives, generalized_eigenmodes, select_mode)
from modal_jump.core.stance import StanceModalModel


class TwoSegmentDouble:
    """Test double of ``legs.TwoSegmentLeg`` written from 000 eq. (9) and the hip kinematics
    ``hip = -l (e(q1) + e(q2))``, ``e(a) = (sin a, -cos a)``.
    """

    def __init__(self, m_t, m_l, l, k1, k2):
        self.m_t, self.m_l, self.l, self.k1, self.k2 = m_t, m_l, l, k1, k2

    def mass_matrix(self, q):
        c = math.cos(q[1] - q[0])
        a, b = self.m_t + self.m_l / 4, self.m_t + 5 * self.m_l / 4
        return self.l ** 2 * np.array([[a, (self.m_t + self.m_l / 2) * c],
                                       [(self.m_t + self.m_l / 2) * c, b]])

    def mass_matrix_derivative(self, q):
        s = math.sin(q[1] - q[0]) * (self.m_t + self.m_l / 2) * self.l ** 2
        return np.array([[[0, s], [s, 0]], [[0, -s], [-s, 0]]])

    def hip_position(self, q):
        return -self.l * np.array([math.sin(q[0]) + math.sin(q[1]),
                                   -math.cos(q[0]) - math.cos(q[1])])

    def hip_jacobian(self, q):
        return -self.l * np.array([[math.cos(q[0]), math.cos(q[1])],
                                   [math.sin(q[0]), math.sin(q[1])]])

    def hip_jacobian_derivative(self, q):
        l = self.l
        return np.array([[[l * math.sin(q[0]), 0], [-l * math.cos(q[0]), 0]],
                         [[0, l * math.sin(q[1])], [0, -l * math.cos(q[1])]]])

    def stiffness(self, q, theta=None):
        return np.diag([self.k1, self.k2])


LEG = TwoSegmentDouble(m_t=1.0, m_l=0.2, l=0.3, k1=10.0, k2=15.0)
Q_NOM = np.array([0.5, -0.5])


@pytest.fixture(scope='module')
def stance():
    return StanceModalModel(LEG)


@pytest.mark.parametrize('y_des', [-0.3, -0.1, 0.0, 0.15, 0.3])
@pytest.mark.parametrize('q0', [[0.5, -0.5], [0.3, -0.6], [0.8, -0.2]])
def test_match_mode_converges_from_several_starts(stance, q0, y_des):
    res = match_mode(stance.mode, q0, y_des, Q_NOM)
    assert res.converged and 1 <= res.iterations <= 20
    assert res.residual < 1e-9
    # independent re-evaluation of the mode at the result (selection + angle)
    lam, W = generalized_eigenmodes(stance.inertia(res.q), stance.stiffness(res.q))
    k = select_mode(W, [0.0, 1.0])
    np.testing.assert_allclose(math.atan2(W[0, k], W[1, k]), y_des, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.w, W[:, k], rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.lam, lam[k], rtol=1e-12)


def test_match_mode_matched_leg_closed_form():
    """m_l = 0, k1 = k2: the bouncing mode lies along the leg axis, y = -(q1 + q2)/2 and
    dy/dq = (-1/2, -1/2) exactly, so one Newton step solves the y row exactly.
    """
    sm = StanceModalModel(TwoSegmentDouble(m_t=2.0, m_l=0.0, l=0.4, k1=9.0, k2=9.0))
    q_nom = np.array([0.6, -0.7])
    mj = sm.mode(q_nom)
    np.testing.assert_allclose(mj.y, [-(q_nom[0] + q_nom[1]) / 2], rtol=0, atol=1e-14)
    np.testing.assert_allclose(mj.dy_dq, [[-0.5, -0.5]], rtol=0, atol=1e-12)
    for y_des in (-0.2, 0.1, 0.25):
        res = match_mode(sm.mode, q_nom, y_des, q_nom)
        np.testing.assert_allclose(-(res.q[0] + res.q[1]) / 2, y_des, rtol=0, atol=1e-12)
        # nullspace row (1, -1)/sqrt2 keeps the knee angle q2 - q1 of q_nom
        np.testing.assert_allclose(res.q[1] - res.q[0], q_nom[1] - q_nom[0], rtol=0, atol=1e-12)
        assert res.iterations == 1
        assert res.null_residual < 1e-12


def test_match_mode_gamma_slower_but_converges(stance):
    fast = match_mode(stance.mode, Q_NOM, 0.2, Q_NOM)
    slow = match_mode(stance.mode, Q_NOM, 0.2, Q_NOM, gamma=0.5, max_iter=100)
    assert slow.converged and slow.iterations > fast.iterations
    assert abs(slow.y[0] - 0.2) < 1e-9


def test_match_mode_fails_clearly(stance):
    with pytest.raises(MatchingError, match='no convergence in 1 iterations'):
        match_mode(stance.mode, Q_NOM, 0.3, Q_NOM, max_iter=1)
    with pytest.raises(MatchingError, match='singular leg configuration'):
        match_mode(stance.mode, [0.4, 0.4], 0.1, Q_NOM)       # straight knee
    with pytest.raises(MatchingError, match='non-finite'):
        match_mode(stance.mode, [np.nan, 0.0], 0.1, Q_NOM)
    with pytest.raises(ValueError, match='q_nominal'):
        match_mode(stance.mode, Q_NOM, 0.1, [0.0, 0.0, 0.0])
    with pytest.raises(MatchingInputError, match='gamma'):
        match_mode(stance.mode, Q_NOM, 0.1, Q_NOM, gamma=0.0)

    def nan_mode(q):
        return ModeJacobian(lam=1.0, w=np.array([0.0, 1.0]), y=np.array([np.nan]),
                            dy_dq=np.ones((1, 2)))
    with pytest.raises(MatchingError, match='non-finite mode'):
        match_mode(nan_mode, Q_NOM, 0.1, Q_NOM)

    def flat_mode(q):
        return ModeJacobian(lam=1.0, w=np.array([0.0, 1.0]), y=np.array([0.0]),
                            dy_dq=np.zeros((1, 2)))
    with pytest.raises(MatchingError, match='singular J_aug'):
        match_mode(flat_mode, Q_NOM, 0.1, Q_NOM)


def test_nullspace_row_orientation():
    rng = np.random.default_rng(1)
    for m in (2, 3, 4):
        a = rng.normal(size=(m - 1, m))
        Z = nullspace_row(a)
        np.testing.assert_allclose(a @ Z, 0.0, rtol=0, atol=1e-13)
        np.testing.assert_allclose(np.linalg.norm(Z), 1.0, rtol=1e-14)
        assert np.linalg.det(np.vstack([a, Z])) > 0.0
    np.testing.assert_allclose(nullspace_row([3.0, 4.0]), [-0.8, 0.6], rtol=1e-15)
    with pytest.raises(MatchingError, match='rank deficient'):
        nullspace_row([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0]])
    with pytest.raises(MatchingInputError, match='shape'):
        nullspace_row(np.eye(3))


def _mode3(q):
    """A 3-DoF model: M(q) = M0 + sum_i sin(q_i) A_i, K = K0, modes in q-space, sphere chart."""
    rng = np.random.default_rng(5)
    B = rng.normal(size=(3, 3))
    M0 = B @ B.T + 3 * np.eye(3)
    A = [(lambda X: 0.4 * (X + X.T))(rng.normal(size=(3, 3))) for _ in range(3)]
    K0 = np.diag([2.0, 5.0, 9.0])
    M = M0 + sum(math.sin(q[i]) * A[i] for i in range(3))
    dM = np.array([math.cos(q[i]) * A[i] for i in range(3)])
    lam, W = generalized_eigenmodes(M, K0)
    k = 2
    _, dw = eigen_derivatives(M, K0, dM, np.zeros_like(dM), lam[k], W[:, k])
    w = W[:, k]
    return ModeJacobian(lam=lam[k], w=w, y=direction_coordinates(w),
                        dy_dq=direction_jacobian(w) @ dw)


def test_match_mode_three_dof_chart():
    q0 = np.array([0.1, -0.2, 0.3])
    y0 = _mode3(q0).y
    y_des = y0 + np.array([0.03, -0.02])
    res = match_mode(_mode3, q0, y_des, q0)
    np.testing.assert_allclose(_mode3(res.q).y, y_des, rtol=0, atol=1e-9)
    assert res.iterations >= 2


def test_match_mode_implicit_stance(stance):
    """Z = (hip x, hip z, q1, q2), phi(z) = x - hip(q) (001 eq. 3 for the pinned foot)."""
    def mode_z(z):
        mj = stance.mode(z[2:])
        return ModeJacobian(lam=mj.lam, w=mj.w, y=mj.y,
                            dy_dq=np.hstack([np.zeros((1, 2)), mj.dy_dq]))

    def phi(z):
        return z[:2] - LEG.hip_position(z[2:]), np.hstack([np.eye(2), -LEG.hip_jacobian(z[2:])])

    z_nom = np.concatenate([LEG.hip_position(Q_NOM), Q_NOM])
    for z0 in (z_nom, z_nom + np.array([0.01, -0.02, 0.05, 0.03])):   # second one infeasible
        res = match_mode_implicit(mode_z, phi, z0, 0.2, z_nom)
        assert res.converged and res.iterations >= 2
        np.testing.assert_allclose(phi(res.q)[0], 0.0, rtol=0, atol=1e-9)
        np.testing.assert_allclose(stance.mode(res.q[2:]).y, [0.2], rtol=0, atol=1e-9)
    with pytest.raises(MatchingError, match='no convergence'):
        match_mode_implicit(mode_z, phi, z_nom, 0.2, z_nom, max_iter=1)
    with pytest.raises(MatchingInputError, match='do not fit'):
        match_mode_implicit(mode_z, lambda z: (np.zeros(3), np.zeros((3, 4))), z_nom, 0.2, z_nom)
