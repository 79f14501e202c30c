"""Float fast paths of the modal hot loop: ``legs.stance_terms``, the
float kernel of ``StanceModalModel.mode`` and the secant step of ``match_mode`` must give the
same numbers / the same fixed point as the plain implementations.
"""
import math

import numpy as np
import pytest
from scipy.optimize import fsolve

from modal_jump.core import legs
from modal_jump.core.matching import match_mode, nullspace_row
from modal_jump.core.stance import StanceModalModel

LEGS = [legs.TwoSegmentLeg(m_t=1.0, m_l=0.05, l=0.15, k1=6.0, k2=4.0),
        legs.paper_pantograph(alpha_scale=1.5),
        # generic pantograph: beta != 1, l2 != l1 + l3, all masses and inertias non-zero
        legs.PantographLeg(m_t=1.0, m1=0.1, m2=0.2, m3=0.05, l1=0.1, l2=0.17, l3=0.06,
                           I1c=1e-4, I2c=2e-4, I3c=1e-5, k_lin=2.0, alpha=0.7, beta=0.7)]
IDS = ['two_segment', 'paper_pantograph', 'generic_pantograph']
NAMES = ('mass_matrix', 'mass_matrix_derivative', 'hip_jacobian', 'hip_jacobian_derivative')


class PublicOnly:
    """The leg seen only through its public methods (forces StanceModalModel's generic path)."""

    def __init__(self, leg):
        self._leg = leg

    def __getattr__(self, name):
        if name.startswith('_'):
            raise AttributeError(name)
        return getattr(self._leg, name)


@pytest.mark.parametrize('leg', LEGS, ids=IDS)
def test_stance_terms_equal_separate_methods(leg):
    rng = np.random.default_rng(3)
    for q in rng.uniform(-2.0, 2.0, size=(20, 2)):
        terms = leg.stance_terms(q)
        assert len(terms) == 4
        for t, name in zip(terms, NAMES):
            ref = getattr(leg, name)(q)
            assert t.shape == ref.shape
            # same kernel, same operations: agreement to round-off of O(1) numbers
            np.testing.assert_allclose(t, ref, rtol=0, atol=1e-15)


@pytest.mark.parametrize('leg', LEGS, ids=IDS)
def test_stance_terms_bad_input(leg):
    with pytest.raises(ValueError, match='q'):
        leg.stance_terms([0.1, math.nan])
    with pytest.raises(ValueError, match='shape'):
        leg.stance_terms([0.1, 0.2, 0.3])


@pytest.mark.parametrize('leg', LEGS, ids=IDS)
def test_mode_float_kernel_equals_public_method_path(leg):
    fast, generic = StanceModalModel(leg), StanceModalModel(PublicOnly(leg))
    assert fast._terms != generic._terms          # the two paths really differ
    for q in ([-0.5, 0.5], [-0.8, -0.1], [0.3, 1.0], [0.6, -0.4]):
        for w_des in (None, [1.0, 0.2]):
            a, b = fast.mode(np.array(q), w_des), generic.mode(np.array(q), w_des)
            # identical float arithmetic after the leg terms, which agree to ~1e-17
            np.testing.assert_allclose(a.lam, b.lam, rtol=1e-13)
            np.testing.assert_allclose(a.w, b.w, rtol=0, atol=1e-13)
            np.testing.assert_allclose(a.y, b.y, rtol=0, atol=1e-13)
            np.testing.assert_allclose(a.dy_dq, b.dy_dq, rtol=0, atol=1e-12)


def _eq18_residual(model, q, y_des, q_nom):
    """001 eq. (18) fixed point conditions, written independently: ``y(q) - y_des`` and
    ``Z(q) (q_nom - q)``.
    """
    mj = model.mode(q)
    return np.array([mj.y[0] - y_des, float(nullspace_row(mj.dy_dq) @ (q_nom - q))])


@pytest.mark.parametrize('y_des', [-0.35, -0.1, 0.2, 0.35])
def test_match_mode_secant_step_keeps_the_eq18_fixed_point(y_des):
    model = StanceModalModel(LEGS[0])
    q_nom = np.array([-0.5, 0.5])
    res = match_mode(model.mode, q_nom, y_des, q_nom, tol=1e-12)
    ref = fsolve(lambda q: _eq18_residual(model, q, y_des, q_nom), q_nom, xtol=1e-13)
    np.testing.assert_allclose(_eq18_residual(model, ref, y_des, q_nom), 0.0, rtol=0,
                               atol=1e-12)
    assert abs(res.y[0] - y_des) < 1e-12
    # |q - q*| <~ |g| / |dg/dq| with |dg/dq| ~ 1: null residual bounds the distance
    assert res.null_residual < 1e-6
    np.testing.assert_allclose(res.q, ref, rtol=0, atol=10 * res.null_residual + 1e-10)


def test_match_mode_iterations_bounded_for_touchdown_targets():
    """The benchmark case: the paper's step needed up to 40 iterations for |y_des| <= 0.35
    (linear convergence of the nullspace row), the secant step needs <= 10.
    """
    model = StanceModalModel(LEGS[0])
    q_nom = np.array([-0.5, 0.5])
    for y_des in np.linspace(-0.35, 0.35, 15):
        res = match_mode(model.mode, q_nom, y_des, q_nom, tol=1e-9)
        assert res.converged and res.iterations <= 10
        assert abs(res.y[0] - y_des) < 1e-9
