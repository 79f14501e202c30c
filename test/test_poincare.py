"""Poincaré return map (001 §VI, Fig. 8-9) of the event-accurate analysis hopper."""
import dataclasses
import math

import numpy as np
import pytest

from modal_jump.core.control import load_control_config
from modal_jump.core.package_data import config_path
from modal_jump.core.poincare import (SECTIONS, STATE_NAMES, STEP_SCALE, HybridReturnMap, analyse,
                                      chi_of, jacobian_central, jacobian_regression,
                                      newton_fixed_point, perturbed_model_leg)
from modal_jump.core.robots import load_robot


def _robot():
    return load_robot('hopper', config_path('robot_hopper_analysis.yaml'))


def _config(angle_deg):
    cfg = load_control_config(config_path('hopper_analysis_control.yaml'))
    return dataclasses.replace(cfg, foot_placement=dataclasses.replace(
        cfg.foot_placement, takeoff_angle_des=math.radians(angle_deg)))


def test_jacobian_estimators_on_a_linear_map():
    """Both estimators are exact (to round-off) for an affine map, a check of the algebra."""
    rng = np.random.default_rng(1)
    A = rng.normal(size=(14, 14)) * 0.3
    b = rng.normal(size=14)
    P = lambda s: A @ s + b      # noqa: E731
    s0 = rng.normal(size=14)
    np.testing.assert_allclose(jacobian_central(P, s0, STEP_SCALE), A, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(jacobian_regression(P, s0, STEP_SCALE), A, rtol=1e-9, atol=1e-9)
    # quadratic map: the antithetic pairs cancel the curvature exactly
    Q = lambda s: A @ s + 0.5 * s * s       # noqa: E731
    np.testing.assert_allclose(jacobian_regression(Q, s0, STEP_SCALE), A + np.diag(s0),
                               rtol=1e-8, atol=1e-8)


def test_newton_finds_the_fixed_point_of_an_affine_map():
    rng = np.random.default_rng(2)
    A = rng.normal(size=(5, 5)) * 0.2
    b = rng.normal(size=5)
    P = lambda s: A @ s + b      # noqa: E731
    s, res, hist = newton_fixed_point(P, np.zeros(5), A, steps=2)
    np.testing.assert_allclose(s, np.linalg.solve(np.eye(5) - A, b), rtol=1e-12, atol=1e-12)
    assert res < 1e-12 and hist[0] > hist[-1]


def test_perturbed_model_leg_alternates_signs():
    """001 Fig. 9: stiffness and trunk inertia off by 10 %, signs alternating between them."""
    leg = _robot().two_segment_leg()
    p = perturbed_model_leg(leg, 0.1, +1)
    assert np.isclose(p.k1, 1.1 * leg.k1) and np.isclose(p.k2, 1.1 * leg.k2)
    assert np.isclose(p.m_t, 0.9 * leg.m_t) and p.l == leg.l
    m = perturbed_model_leg(leg, 0.1, -1)
    assert np.isclose(m.k1, 0.9 * leg.k1) and np.isclose(m.k2, 0.9 * leg.k2)
    assert np.isclose(m.m_t, 1.1 * leg.m_t)
    n = perturbed_model_leg(leg, -0.1, +1)           # a negative fraction: the other signs
    assert np.isclose(n.k1, m.k1) and np.isclose(n.k2, m.k2) and np.isclose(n.m_t, m.m_t)
    j = perturbed_model_leg(leg, 0.1, +1, pattern='joints')   # signs alternating over the joints
    assert np.isclose(j.k1, 1.1 * leg.k1) and np.isclose(j.k2, 0.9 * leg.k2)
    assert np.isclose(j.m_t, 1.1 * leg.m_t)
    with pytest.raises(ValueError):
        perturbed_model_leg(leg, 1.5)
    with pytest.raises(ValueError):
        perturbed_model_leg(leg, 0.1, pattern='mass')


def test_chi_has_the_components_of_001_fig8():
    s = np.arange(14.0)
    chi = chi_of(s)
    assert len(chi) == 8 and chi[0] == 0.0 and chi[1:] == tuple(s[:7])


def test_return_map_rejects_bad_states():
    for section in SECTIONS:
        P = HybridReturnMap(_robot(), _config(10.0), section=section)
        with pytest.raises(ValueError):
            P(np.full(len(P.names), np.nan))
        with pytest.raises(ValueError):
            P(np.zeros(3))
    with pytest.raises(ValueError):
        HybridReturnMap(_robot(), _config(10.0), section='touchdown')


@pytest.mark.slow
@pytest.mark.parametrize('section', SECTIONS)
def test_return_map_is_deterministic(section):
    P = HybridReturnMap(_robot(), _config(10.0), section=section)
    s, _ = P.settle(5)
    assert s.shape == (len(P.names),) and np.all(np.isfinite(s))
    a, b = P(s), P(s)
    np.testing.assert_array_equal(a, b)
    assert np.all(np.isfinite(a)) and a.shape == (len(P.names),)


@pytest.mark.slow
def test_apex_section_is_the_centre_of_mass_apex():
    """The apex state has the centre of mass at rest vertically (located root, to the
    solver's event tolerance) and the controller's plan; its takeoff state is a takeoff.
    """
    P = HybridReturnMap(_robot(), _config(10.0), section='apex')
    s, sim = P.settle(5)
    ctl = P.controller()
    y = s
    v = ctl.takeoff_velocity(y[1:3], y[5:7], y[3:5])
    assert abs(v[1]) < 1e-6, v
    np.testing.assert_allclose(s[14:16], sim.controller.target.q_td, rtol=0, atol=1e-12)
    to = P.to_takeoff(s)
    assert to.shape == (len(STATE_NAMES),) and to[4] > 0.5     # leaving the ground upwards


@pytest.fixture(scope='module')
def nominal():
    return analyse(_robot(), _config(24.0), settle_hops=40, decay_hops=30)


@pytest.mark.long
@pytest.mark.slow
def test_forward_fixed_point_converged_and_exponentially_stable(nominal):
    """001 Fig. 8: the fixed point of the forward cycle at 24 deg, converged far below a
    difference step, every Jacobian estimate with all eigenvalue magnitudes below one.
    """
    r = nominal
    assert r.residual < 0.05, r.residual
    assert abs(math.degrees(r.takeoff_angle) - 24.0) < 0.1
    assert r.stable, r.eigenvalues
    # the iterated deviation (no differences) decays: the slowest pair (0.93 per hop, period
    # 10 hops) first amplifies the 3-step start; measured max 12.2 steps over hops 1-10 and
    # 2.5 over hops 21-30 (0.93^20 = 0.23)
    early, late = max(r.decay[1:11]), max(r.decay[21:31])
    assert late < 0.4 * early and late < r.decay[0], r.decay


@pytest.mark.long
@pytest.mark.slow
def test_eigenvalues_agree_across_steps_and_methods(nominal):
    """The eigenvalue magnitudes agree within 0.02 over the central steps x0.03, x0.1, x0.3 (a
    factor of 10) and the regression fit at x0.1 (measured: all within 0.018, the four above
    0.5 within 0.012, the largest 0.848-0.860).
    """
    assert len(nominal.eigenvalues) == 4
    assert nominal.spread < 0.02, nominal.spread
    assert nominal.leading_spread() < 0.02, nominal.leading_spread()


@pytest.mark.long
@pytest.mark.slow
def test_eigenvalues_agree_on_the_apex_section_at_10_deg():
    """Away from a grazing contact event the apex map is smooth: the four largest eigenvalue
    magnitudes (0.85, a pair at 0.53, 0.45) agree within 0.02 over the step factors and the
    regression fit (measured at central factors 0.1-1 and the fit at 0.3: the four largest
    within 0.006).
    """
    r = analyse(_robot(), _config(10.0), settle_hops=40, decay_hops=0)
    assert r.residual < 0.05 and abs(math.degrees(r.takeoff_angle) - 10.0) < 0.1
    mags = np.array([np.abs(v)[:4] for v in r.eigenvalues.values()])
    assert np.max(mags.max(axis=0) - mags.min(axis=0)) < 0.02, mags
    assert r.stable and 0.8 < r.max_magnitude < 0.95, r.max_magnitude


@pytest.mark.long
@pytest.mark.slow
@pytest.mark.parametrize('sign', [1, -1])
def test_fixed_point_with_model_error(nominal, sign):
    """001 Fig. 9: the controller's model with stiffness and trunk inertia 10 % off (signs
    alternating between them), started from the nominal fixed point: a nearby fixed point
    (the takeoff angle within 1 deg), exponentially stable.  With the stiffness 10 % low the
    modal force of eq. (20) reads low and the push-off comes by the modal-phase rule.
    """
    r = analyse(_robot(), _config(24.0), perturb=0.1, sign=sign, start=nominal,
                settle_hops=10, decay_hops=4)
    assert r.residual < 0.05 and abs(math.degrees(r.takeoff_angle) - 24.0) < 1
    assert r.stable, r.eigenvalues
