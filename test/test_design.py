"""Problem 1 of 000 (eq. 8, appendix) and the modal gravity condition (eq. 24)."""
import math

import numpy as np
import pytest

from modal_jump.core import design as D
from modal_jump.core.legs import PantographLeg, TwoSegmentLeg
from modal_jump.core.modal import generalized_eigenmodes


def two_segment(**kw):
    p = dict(m_t=1.2, m_l=0.3, l=0.1, k1=2.0, k2=3.5)
    p.update(kw)
    return TwoSegmentLeg(**p)


def pantograph(**kw):
    p = dict(m_t=0.5, m1=0.1, m2=0.2, m3=0.05, l1=0.05, l2=0.1, l3=0.05, I1c=1e-4,
             I2c=0.2 * 0.1 ** 2 / 12, I3c=1e-4, k_lin=1.75, alpha=2.0, beta=1.0)
    p.update(kw)
    return PantographLeg(**p)


# Exact matching is a zero-residual problem: Gauss-Newton converges quadratically and the
# stop happens at round-off; eigenvector directions are good to ~1e-15 rad, so 1e-9 on the
# parameters leaves ample margin while still failing for any real mismatch.
@pytest.mark.parametrize('start', [(0.3, 1.75), (0.05, 0.3), (1.0, 5.0), (0.0, 0.2)])
def test_two_segment_recovers_zero_leg_mass_equal_springs(start):
    leg = two_segment()
    Q = D.task_workspace(leg, n_polar=4, n_knee=4)
    res = D.match_design(leg, ('m_l', 'k2/k1'), Q, zeta0=start)
    assert res.converged
    np.testing.assert_allclose(res.zeta, [0.0, 1.0], rtol=0, atol=1e-9)   # 000 §IV-A
    assert res.cost < 1e-20
    assert res.max_direction_error_rad < 1e-9
    assert res.max_direction_variation_rad < 1e-9
    # physical constraint m_l >= 0 holds for every iterate (projected step)
    assert min(z[0] for z in res.zeta_history) >= 0.0


def test_projection_is_active_from_a_light_start():
    leg = two_segment()
    Q = D.task_workspace(leg, n_polar=4, n_knee=4)
    res = D.match_design(leg, ('m_l', 'k2/k1'), Q, zeta0=(0.05, 0.3))
    # the unconstrained Gauss-Newton step overshoots to m_l < 0 on the way; it is clipped
    assert any(z[0] == 0.0 for z in res.zeta_history[1:-1])


def test_two_segment_matched_eigenvectors_are_eq12():
    leg = two_segment(m_l=0.0, k2=2.0)
    w12 = np.array([[-1.0, 1.0], [1.0, 1.0]]) / math.sqrt(2.0)   # 000 eq. (12), normalized
    for q in D.task_workspace(leg, n_polar=3, n_knee=3):
        lam, W = generalized_eigenmodes(leg.mass_matrix(q), leg.stiffness(q))
        M, K = leg.mass_matrix(q), leg.stiffness(q)
        for i in range(2):
            np.testing.assert_allclose(K @ W[:, i] - lam[i] * M @ W[:, i], 0.0, rtol=0,
                                       atol=1e-12 * lam[i] * np.abs(M).max())
        # eigenvalues of eq. (13) with m_t where 000 prints m_l (m_l = 0 would divide by 0)
        c = math.cos(q[1] - q[0])
        np.testing.assert_allclose(
            lam, np.sort(leg.k1 / (leg.m_t * leg.l ** 2 * np.array([1 - c, 1 + c]))), rtol=1e-12)
        # both columns of eq. 12 appear (sign convention: last component > 0)
        cos = np.abs(w12.T @ W)
        np.testing.assert_allclose(np.sort(cos.max(axis=1)), [1.0, 1.0], rtol=0, atol=1e-12)


def test_residual_jacobian_matches_central_differences():
    leg = two_segment(m_l=0.2, k2=2.6)
    Q = D.task_workspace(leg, n_polar=3, n_knee=3)
    names = ('m_l', 'k2/k1')
    vars_ = [D.VARIABLES[n] for n in names]
    z = np.array([0.2, 1.3])

    def put(zz):
        out = leg
        for v, val in zip(vars_, zz):
            out = v.put(out, val)
        return out

    r, Jr = D.direction_residuals(put(z), Q, variables=vars_, zeta=z)
    fd = np.empty_like(Jr)
    for k, h in enumerate((1e-6, 1e-6)):
        e = np.zeros(2)
        e[k] = h
        fd[:, k] = (D.direction_residuals(put(z + e), Q) - D.direction_residuals(put(z - e), Q)) / (2 * h)
    # central differences: truncation O(h^2 r''') ~ 1e-12, round-off ~ eps |r| / h ~ 1e-10
    np.testing.assert_allclose(Jr, fd, rtol=1e-6, atol=1e-8)


def test_pantograph_jacobian_matches_central_differences():
    leg = pantograph(m3=0.08, I1c=2e-4, I3c=2e-4, alpha=1.4, beta=0.8)
    Q = D.task_workspace(leg, n_polar=2, n_knee=3)
    vars_ = [D.VARIABLES['I1c+I3c'], D.VARIABLES['alpha']]
    z = np.array([4e-4, 1.4])
    put = lambda zz: vars_[1].put(vars_[0].put(leg, zz[0]), zz[1])  # noqa: E731
    _, Jr = D.direction_residuals(put(z), Q, variables=vars_, zeta=z)
    for k, h in enumerate((1e-9, 1e-6)):
        e = np.zeros(2)
        e[k] = h
        fd = (D.direction_residuals(put(z + e), Q) - D.direction_residuals(put(z - e), Q)) / (2 * h)
        np.testing.assert_allclose(Jr[:, k], fd, rtol=1e-5, atol=1e-7 * np.abs(fd).max())


@pytest.mark.parametrize('beta,l1,l3,m3', [(1.0, 0.05, 0.05, 0.1), (0.7, 0.04, 0.06, 0.13),
                                           (1.3, 0.06, 0.04, 0.2)])
def test_pantograph_recovers_eq20_eq21(beta, l1, l3, m3):
    leg = pantograph(beta=beta, l1=l1, l3=l3, l2=l1 + l3, m3=m3)
    Q = D.task_workspace(leg, n_polar=3, n_knee=4)
    res = D.match_design(leg, ('I1c+I3c', 'alpha'), Q)
    assert res.converged
    s20 = PantographLeg.matched_inertia_sum(leg.m1, leg.m2, m3, l1, l3, leg.I2c)   # eq. (20)
    # inertias ~1e-4 kg m^2: 1e-9 relative is far below any physical meaning, far above eps
    np.testing.assert_allclose(res.zeta, [s20, beta / (2 - beta)], rtol=1e-9)      # eq. (21)
    assert res.max_direction_variation_rad < 1e-9
    # the eigenvectors are then eq. (22) at every configuration of Q
    w22 = leg.matched_eigenvectors()
    w22 = w22 / np.linalg.norm(w22, axis=0)
    for q in Q:
        _, W = D.joint_space_modes(res.leg, q)
        np.testing.assert_allclose(np.abs(np.sum(W * w22, axis=0)), 1.0, rtol=0, atol=1e-12)


def test_eq20_independent_derivation():
    """Second computation of eq. (20): w1^T M(q) w2 = 0 for W of eq. (22), from segment Jacobians."""
    def e_dot(a):
        return np.array([np.cos(a), np.sin(a)])

    m_t, m1, m2, m3, l1, l3, beta = 0.5, 0.1, 0.2, 0.13, 0.04, 0.06, 0.7
    l2, I2 = l1 + l3, 0.2 * 0.1 ** 2 / 12

    def mass(q, I13):
        q1, q2 = q
        psi = q1 + beta * (q2 - q1)
        a, b = np.array([1.0, 0.0]), np.array([1 - beta, beta])
        Jh = -(l1 + l3) * np.outer(e_dot(q1), a) - l2 * np.outer(e_dot(psi), b)
        J1 = Jh + l1 / 2 * np.outer(e_dot(q1), a)
        J2 = Jh + l1 * np.outer(e_dot(q1), a) + l2 / 2 * np.outer(e_dot(psi), b)
        J3 = -l3 / 2 * np.outer(e_dot(q1), a)
        return (m_t * Jh.T @ Jh + m1 * J1.T @ J1 + m2 * J2.T @ J2 + m3 * J3.T @ J3
                + I13 * np.outer(a, a) + I2 * np.outer(b, b))

    w1, w2 = np.array([1.0, 1.0]), np.array([beta / (beta - 2), 1.0])
    s20 = PantographLeg.matched_inertia_sum(m1, m2, m3, l1, l3, I2)
    for q in ([0.1, 0.5], [-0.3, 0.4], [0.2, 1.9]):
        a0 = w1 @ mass(q, 0.0) @ w2
        slope = w1 @ mass(q, 1.0) @ w2 - a0
        np.testing.assert_allclose(-a0 / slope, s20, rtol=1e-10)
        leg = PantographLeg(m_t=m_t, m1=m1, m2=m2, m3=m3, l1=l1, l2=l2, l3=l3, I1c=s20 / 2,
                            I2c=I2, I3c=s20 / 2, k_lin=1.0, alpha=1.0, beta=beta)
        np.testing.assert_allclose(leg.mass_matrix(q), mass(q, s20), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize('beta,l1,l3', [(1.0, 0.05, 0.05), (0.7, 0.05, 0.04), (1.3, 0.06, 0.05)])
def test_gravity_condition_gives_eq24(beta, l1, l3):
    leg = pantograph(beta=beta, l1=l1, l3=l3, l2=l1 + l3, m3=0.01)
    W = leg.matched_eigenvectors()
    res = D.solve_modal_gravity(leg, W, mode=0, variable='m3')
    m24 = PantographLeg.gravity_invariant_m3(leg.m1, leg.m2, l1, l3)
    np.testing.assert_allclose(res.value, m24, rtol=1e-12)
    # bhat_g,1(0, z2) = 0 for all z2, also off the sample grid
    for z2 in np.linspace(-1.0, 1.0, 7):
        b = D.modal_gravity_force(res.leg, W, [0.0, z2])
        assert abs(b[0]) <= 1e-14 * res.scale + 1e-17
    assert res.scale > 1e-3     # the condition is not trivially satisfied at m3 = 0


def test_design_pantograph_pipeline():
    cfg = D.load_pantograph_config(_config('pantograph.yaml'))
    out = D.design_pantograph(cfg)
    leg = out.final.leg
    np.testing.assert_allclose(out.gravity.value, 0.1, rtol=1e-12)          # eq. (24), §V-A
    s20 = PantographLeg.matched_inertia_sum(0.1, 0.2, 0.1, 0.05, 0.05, 0.2 * 0.1 ** 2 / 12)
    np.testing.assert_allclose(out.final.zeta, [s20, 1.0], rtol=1e-9)
    np.testing.assert_allclose(s20, 5.416666666666667e-4, rtol=1e-12)       # hand value
    assert leg.k_cub == 0.0 and out.final.converged


def test_nonzero_residual_optimum_is_stationary():
    """m_l fixed > 0: only k2/k1 free, no exact matching; the result is a local minimum."""
    leg = two_segment(m_l=0.2)
    Q = D.task_workspace(leg, n_polar=3, n_knee=3)
    res = D.match_design(leg, ('k2/k1',), Q)
    assert res.converged and res.cost > 1e-3

    def cost(r):
        rr = D.direction_residuals(leg.with_params(k2=r * leg.k1), Q)
        return 0.5 * rr @ rr

    r0 = res.zeta[0]
    assert cost(r0) <= min(cost(r0 * (1 - 1e-4)), cost(r0 * (1 + 1e-4)))


def test_iteration_limit_reports_not_converged():
    leg = two_segment()
    Q = D.task_workspace(leg, n_polar=2, n_knee=2)
    res = D.match_design(leg, ('m_l', 'k2/k1'), Q, max_iter=1)
    assert not res.converged and res.iterations == 1 and res.cost > 1e-6


def test_bad_arguments():
    leg = two_segment()
    Q = D.task_workspace(leg, n_polar=2, n_knee=2)
    with pytest.raises(ValueError, match='unknown design variable'):
        D.match_design(leg, ('mass',), Q)
    with pytest.raises(ValueError, match='gamma'):
        D.match_design(leg, ('m_l',), Q, gamma=0.0)
    with pytest.raises(ValueError, match='zeta0'):
        D.match_design(leg, ('m_l', 'k2/k1'), Q, zeta0=[np.nan, 1.0])
    with pytest.raises(ValueError, match='configurations'):
        D.match_design(leg, ('m_l',), [[0.0, np.inf]])
    with pytest.raises(ValueError, match='knee_range'):
        D.task_workspace(leg, knee_range=(0.0, 1.0))
    length = D.DesignVariable('l', lambda L: L.l, lambda L, v: L.with_params(l=v), 0.0, 0.1)
    with pytest.raises(D.DesignError, match='kinematics'):
        D.match_design(leg, (length,), Q)
    with pytest.raises(D.DesignError, match='singular'):
        D.direction_residuals(leg, [[0.3, 0.3]])          # stretched knee
    with pytest.raises(ValueError, match='W'):
        D.solve_modal_gravity(pantograph(), np.ones((2, 2)))


def _config(name):
    from modal_jump.core.package_data import config_path
    return config_path(name)
