"""000 Def. 1 (eq. 7), Def. 2 and the modal transformation eq. (14)-(19)."""
import math

import numpy as np
import pytest

from modal_jump.core import legs
from modal_jump.core.nonlinear_modes import (check_eigenmode_invariance, eigenmode_deviation,
                                             eigenvector_residual, modal_bias,
                                             modal_elastic_force, modal_mass_matrix,
                                             mode_complement)


M_T, L, K = 1.0, 0.3, 10.0
Q0 = np.array([0.6, -0.6])                     # knee angle q2 - q1 = -1.2 rad
W12 = np.array([[-1.0, 1.0], [1.0, 1.0]])     # 000 eq. (12), columns: radial, polar
GRID_Z = np.linspace(-0.3, 0.3, 7)
GRID_ZD = np.linspace(-2.0, 2.0, 5)


def matched(g=0.0, m_l=0.0, k2=K):
    return legs.TwoSegmentLeg(m_t=M_T, m_l=m_l, l=L, k1=K, k2=k2, g=g)


def test_eq7_radial_mode_of_matched_leg_is_a_nonlinear_eigenvector():
    """m_l = 0, k1 = k2, no gravity: along (-1, 1) inertia, centrifugal and elastic forces are
    all parallel to w (hand derivation in docs/notes/modal.md), so eq. (7) holds exactly.
    """
    r = eigenvector_residual(matched(), Q0, W12[:, 0], GRID_Z, GRID_ZD, theta=Q0)
    scale = float(np.max(r.acceleration_norm))
    assert scale > 10.0                                   # non-trivial accelerations
    assert r.max_residual < 1e-12 * scale
    # z_ddot for z_dot = 0 is the linear one, -lam z with lam = k / (m_t l^2 (1 - cos 2 z1))
    c = np.cos(Q0[1] - Q0[0] + 2 * GRID_Z / math.sqrt(2))
    np.testing.assert_allclose(r.z_ddot[:, 2], -K * GRID_Z / (M_T * L * L * (1 - c)),
                               rtol=1e-12, atol=1e-12)


def test_eq7_polar_mode_has_centrifugal_residual():
    """Along (1, 1) the leg rotates rigidly: elastic and inertial forces stay on the mode
    (residual 0 at z_dot = 0) but the centrifugal force pushes radially, ~ z_dot^2.
    """
    r = eigenvector_residual(matched(), Q0, W12[:, 1], GRID_Z, GRID_ZD, theta=Q0)
    res = np.linalg.norm(r.residual, axis=-1)
    np.testing.assert_allclose(res[:, 2], 0.0, rtol=0, atol=1e-12)
    assert np.min(res[:, 0]) > 0.1
    # quadratic in z_dot (the displacement along (1,1) does not change the knee angle)
    np.testing.assert_allclose(res[:, 0] / res[:, 1], (2.0 / 1.0) ** 2, rtol=1e-10)


def test_eq7_mismatched_leg_residual_nonzero():
    r = eigenvector_residual(matched(m_l=0.3, k2=1.7 * K), Q0, W12[:, 0], GRID_Z, [0.0], theta=Q0)
    assert r.max_relative_residual > 1e-2


def test_eq7_requires_equilibrium_and_valid_input():
    with pytest.raises(ValueError, match='not an equilibrium'):
        eigenvector_residual(matched(), Q0, W12[:, 0], GRID_Z, GRID_ZD)      # theta = 0
    with pytest.raises(ValueError, match='w: must be a vector of length 2'):
        eigenvector_residual(matched(), Q0, [1.0, 0.0, 0.0], GRID_Z, GRID_ZD, theta=Q0)
    with pytest.raises(ValueError, match='non-finite'):
        eigenvector_residual(matched(), Q0, W12[:, 0], [np.nan], GRID_ZD, theta=Q0)


def test_def2_invariance_radial_stays_polar_leaves():
    """Def. 2: from a state in W the matched radial mode stays in W (integration error);
    a polar start with velocity leaves it (centrifugal coupling).  ~2.5 periods.
    """
    leg = matched()
    on = check_eigenmode_invariance(leg, Q0, W12[:, 0], -0.2, 0.0, 1.0, theta=Q0)
    assert np.ptp(on.modal_amplitude) > 0.3               # it did oscillate
    assert on.max_deviation_q < 1e-8 and on.max_deviation_dq < 1e-7
    off = check_eigenmode_invariance(leg, Q0, W12[:, 1], 0.0, 1.0, 1.0, theta=Q0)
    assert off.max_deviation_q > 1e-3


def test_eigenmode_deviation_and_complement():
    w = np.array([3.0, 4.0, 0.0])
    Wb = mode_complement(w)
    np.testing.assert_allclose(Wb.T @ w, 0.0, rtol=0, atol=1e-14)
    np.testing.assert_allclose(Wb.T @ Wb, np.eye(2), rtol=0, atol=1e-14)
    q0 = np.array([0.1, 0.2, 0.3])
    dq, dv = eigenmode_deviation(w, q0, [q0 + 0.5 * w, q0 + [0.0, 0.0, 0.2]],
                                 [2.0 * w, [0.0, 0.0, -1.0]])
    np.testing.assert_allclose(dq, [0.0, 0.2], rtol=0, atol=1e-14)
    np.testing.assert_allclose(dv, [0.0, 1.0], rtol=0, atol=1e-14)


@pytest.mark.parametrize('z1', [-0.4, 0.3, 0.9])
def test_modal_transformation_closed_forms_eq18_eq19(z1):
    """000 eq. (18), (19) with W of eq. (12) (not normalized), q = W z, theta = 0."""
    leg = matched()
    z = np.array([z1, 0.2])
    Mh = modal_mass_matrix(leg, W12, z)
    np.testing.assert_allclose(Mh, 2 * M_T * L * L * np.diag([1 - math.cos(2 * z1),
                                                             1 + math.cos(2 * z1)]),
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(modal_elastic_force(leg, W12, z), 2 * K * z, rtol=1e-14)


def test_modal_bias_eq17_and_modal_dynamics_eq14():
    """b_hat of eq. (17) against an independent Coriolis computation (Christoffel symbols by
    central differences of M), and eq. (14) against the joint-space forward dynamics.
    """
    leg = matched(g=9.81, m_l=0.2, k2=13.0)
    W = np.array([[-1.0, 0.8], [1.2, 1.0]])
    z, zd = np.array([0.4, -0.3]), np.array([0.7, -1.1])
    q, dq = W @ z, W @ zd
    h = 1e-6
    dM = [(leg.mass_matrix(q + h * e) - leg.mass_matrix(q - h * e)) / (2 * h) for e in np.eye(2)]
    c = sum(dM[k] * dq[k] for k in range(2)) @ dq - 0.5 * np.array([dq @ dM[i] @ dq
                                                                    for i in range(2)])
    expect = W.T @ (c + leg.gravity_force(q))
    np.testing.assert_allclose(modal_bias(leg, W, z, zd), expect, rtol=1e-8, atol=1e-9)
    zdd = np.linalg.solve(modal_mass_matrix(leg, W, z),
                          -(modal_bias(leg, W, z, zd) + modal_elastic_force(leg, W, z)))
    np.testing.assert_allclose(W @ zdd, leg.forward_dynamics(q, dq), rtol=1e-12, atol=1e-12)


def test_modal_transformation_rejects_bad_input():
    leg = matched()
    with pytest.raises(ValueError, match='non-singular'):
        modal_mass_matrix(leg, np.ones((2, 2)), [0.1, 0.2])
    with pytest.raises(ValueError, match='z: must be a vector of length 2'):
        modal_elastic_force(leg, W12, [0.1])
    with pytest.raises(ValueError, match='non-finite'):
        modal_bias(leg, W12, [0.1, 0.2], [np.inf, 0.0])
