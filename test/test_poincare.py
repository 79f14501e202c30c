"""Poincaré return map (001 §VI) of the analysis hopper (issue 3 acceptance)."""
import numpy as np
import pytest

from modal_jump.core.control import load_control_config
from modal_jump.core.poincare import (HopperReturnMap, analyse,
                                      jacobian_central, jacobian_regression,
                                      perturbed_model_leg)
from modal_jump.core.robots import load_robot


def test_jacobian_estimators_on_a_linear_map():
    """Both estimators are exact (to round-off) for an affine map, a check of the algebra."""
    rng = np.random.default_rng(1)
    A = rng.normal(size=(14, 14)) * 0.3
    b = rng.normal(size=14)
    P = lambda s: A @ s + b      # noqa: E731
    s0 = rng.normal(size=14)
    np.testing.assert_allclose(jacobian_central(P, s0), A, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(jacobian_regression(P, s0), A, rtol=1e-9, atol=1e-9)
    # quadratic map: the antithetic pairs cancel the curvature exactly
    Q = lambda s: A @ s + 0.5 * s * s       # noqa: E731
    np.testing.assert_allclose(jacobian_regression(Q, s0), A + np.diag(s0), rtol=1e-8, atol=1e-8)


def test_perturbed_model_leg_alternates_signs():
    leg = load_robot('hopper').two_segment_leg()
    p = perturbed_model_leg(leg, 0.1, +1)
    assert np.isclose(p.k1, 1.1 * leg.k1) and np.isclose(p.k2, 0.9 * leg.k2)
    assert np.isclose(p.m_t, 1.1 * leg.m_t) and p.l == leg.l
    m = perturbed_model_leg(leg, 0.1, -1)
    assert np.isclose(m.k1, 0.9 * leg.k1) and np.isclose(m.m_t, 0.9 * leg.m_t)
    with pytest.raises(ValueError):
        perturbed_model_leg(leg, 1.5)


def test_return_map_is_deterministic_and_rejects_bad_states():
    P = HopperReturnMap(load_robot('hopper'), load_control_config())
    s = np.array([0.29, 0.36, -0.18, 0.0, 1.0, -11.7, 3.5, 0.24, -0.27, -0.44, 0.44, 0.27,
                  -0.32, 0.036])
    a, b = P(s), P(s)
    np.testing.assert_array_equal(a, b)
    assert np.all(np.isfinite(a)) and a.shape == (14,)
    with pytest.raises(ValueError):
        P(np.full(14, np.nan))


@pytest.mark.slow
def test_fixed_point_exponentially_stable_nominal_and_with_model_error():
    """Acceptance: all eigenvalue magnitudes < 1 at the nominal fixed point and with the
    controller's joint stiffness and trunk mass off by +-10 % (alternating signs)."""
    robot, cfg = load_robot('hopper'), load_control_config()
    nominal = analyse(robot, cfg, settle_hops=20, fp_iter=2, n_samples=20)
    assert nominal.stable, nominal.magnitudes
    assert nominal.residual < 2.0          # in units of the difference steps
    for sign in (1, -1):
        r = analyse(robot, cfg, perturb=0.1, sign=sign, settle_hops=25, fp_iter=2, n_samples=20)
        assert r.stable, (r.label, r.magnitudes)
        # the fixed point moves but stays a hopping cycle (vz > 0 at takeoff)
        assert r.fixed_point[4] > 0.3
        assert r.residual < 2.0
