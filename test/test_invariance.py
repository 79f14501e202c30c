"""Invariance simulation of 000 §V-A (Fig. 4)."""
import math
import os

import numpy as np
import pytest

from modal_jump.core import invariance as I
from modal_jump.core.legs import PantographLeg

# DOP853 at rtol 1e-10 / atol 1e-12 on angles ~0.5 rad: the global error over a second is
# ~1e-9 rad.  "On the mode to integration tolerance" is asserted as < 1e-7 rad, "off the
# mode" as > 1 deg: seven orders of magnitude apart.
ON_MODE = 1e-7
OFF_MODE = math.radians(1.0)


@pytest.fixture(scope='module')
def runs():
    return {case: I.simulate_invariance(case, duration=1.0) for case in I.CASES}


def test_section_va_parameters():
    leg = I.invariance_leg('matched')
    assert leg.l2 == pytest.approx(0.1, rel=1e-15)
    # erratum: 000 prints I2c = m2/l2^2/12; a uniform rod has m2 l2^2 / 12
    np.testing.assert_allclose(leg.I2c, 0.2 * 0.1 ** 2 / 12, rtol=1e-15)
    np.testing.assert_allclose(leg.m3, 0.1, rtol=1e-12)                     # eq. (24)
    np.testing.assert_allclose(leg.I1c, leg.I3c, rtol=0)
    np.testing.assert_allclose(leg.I1c + leg.I3c, 5.416666666666667e-4, rtol=1e-12)  # eq. (20)
    assert leg.alpha == 1.0 and leg.beta == 1.0 and leg.k_cub == 0.5        # eq. (21)
    assert I.invariance_leg('mismatched').alpha == pytest.approx(1.5, rel=1e-15)


def test_matched_case_stays_on_radial_mode(runs):
    r = runs['matched']
    assert r.max_off_mode_deviation_rad < ON_MODE
    # it does oscillate: from 15 deg to beyond the 30 deg equilibrium
    np.testing.assert_allclose(r.z[0, 1], math.radians(15.0), rtol=1e-14)
    assert r.z[:, 1].max() > math.radians(40.0)
    # the joints move on the straight line q = W (0, z2) (Fig. 4a, upper plot)
    line = r.q @ np.array([1.0, 1.0]) / 2.0                  # beta = 1: z_polar = (q1 + q2)/2
    assert np.abs(line).max() < ON_MODE


def test_mismatched_case_leaves_mode(runs):
    assert runs['mismatched'].max_off_mode_deviation_rad > OFF_MODE


@pytest.mark.parametrize('case', sorted(I.CASES))
def test_energy_is_conserved(runs, case):
    r = runs[case]
    # no damping: E = T + U_g + U_e stays constant to integration accuracy
    assert r.relative_energy_error < 1e-7
    assert r.oscillation_energy > 1e-3                    # J; the comparison is meaningful


def test_equilibrium_is_static_and_on_mode():
    for case in I.CASES:
        leg = I.invariance_leg(case)
        W = I.modal_matrix(leg)
        q_eq = W @ np.array([0.0, math.radians(30.0)])
        theta = I.static_rest_positions(leg, q_eq)
        f = leg.elastic_force(q_eq, theta) + leg.gravity_force(q_eq)
        np.testing.assert_allclose(f, 0.0, rtol=0, atol=1e-14 * np.abs(leg.gravity_force(q_eq)).max())
        if case == 'matched':
            # eq. (24) removes the polar modal gravity force, so the rest positions lie on
            # the radial mode themselves
            np.testing.assert_allclose(np.linalg.solve(W, theta)[0], 0.0, rtol=0, atol=1e-14)
    r = I.simulate_invariance('mismatched', duration=0.3, deflection_deg=0.0)
    np.testing.assert_allclose(r.q, r.q[:1].repeat(len(r.q), axis=0), rtol=0, atol=1e-9)


def test_linear_springs_any_beta_invariant_cubic_needs_beta_one():
    """000 §IV-B: linear elasticity gives constant modes for any beta; the cubic case needs beta = 1."""
    lin = I.simulate_invariance('matched', duration=0.5, params={'beta': 0.8, 'k_cub': 0.0,
                                                                 'l3': 0.04})
    assert lin.max_off_mode_deviation_rad < ON_MODE
    cub = I.simulate_invariance('matched', duration=0.5, params={'beta': 0.8, 'k_cub': 0.5,
                                                                 'l3': 0.04})
    assert cub.max_off_mode_deviation_rad > 1e-4


def test_modal_matrix_is_eq22():
    leg = I.invariance_leg('matched', {'beta': 0.6})
    W = I.modal_matrix(leg)
    np.testing.assert_allclose(W, [[1.0, 0.6 / (0.6 - 2.0)], [1.0, 1.0]], rtol=1e-15)
    # the polar column keeps the knee fixed, the radial column keeps the polar angle fixed
    q = np.array([0.1, 0.9])
    J = leg.task_jacobian(q)
    np.testing.assert_allclose((J @ W)[1, 0], 0.0, atol=1e-15)
    np.testing.assert_allclose((J @ W)[0, 1], 0.0, atol=1e-15)


def test_plot_writes_png(runs, tmp_path):
    path = I.plot_invariance([runs['matched'], runs['mismatched']], tmp_path / 'fig4.png')
    with open(path, 'rb') as fh:
        assert fh.read(8) == b'\x89PNG\r\n\x1a\n'


def test_bad_arguments():
    with pytest.raises(ValueError, match='case'):
        I.simulate_invariance('chaotic')
    with pytest.raises(ValueError, match='duration'):
        I.simulate_invariance('matched', duration=0.0)
    with pytest.raises(ValueError, match='duration'):
        I.simulate_invariance('matched', duration=float('nan'))
    with pytest.raises(ValueError, match='beta'):
        I.invariance_leg('matched', {'beta': 2.0})
    with pytest.raises(ValueError, match='unknown'):
        I.invariance_leg('matched', {'m4': 1.0})
    with pytest.raises(ValueError, match='m3'):
        # l3 >> l1 with a heavy shank: eq. (24) asks for a negative foot mass
        I.invariance_leg('matched', {'l1': 0.02, 'l3': 0.08, 'm1': 0.0})
    with pytest.raises(ValueError, match='stretched'):
        I.simulate_invariance('matched', equilibrium_deg=0.0)
    with pytest.raises(ValueError, match='q_eq'):
        I.static_rest_positions(I.invariance_leg('matched'), [np.nan, 0.0])
    assert isinstance(I.invariance_leg('matched'), PantographLeg)


def test_demo_writes_figure_under_timestamped_run(tmp_path, capsys):
    from modal_jump.cli import demo
    out = demo.run_invariance_demo(tmp_path / 'a' / 'b', duration=0.3)
    assert os.path.isfile(out['figure']) and set(out['cases']) == set(I.CASES)
    assert out['cases']['matched']['max_off_mode_deviation_rad'] < ON_MODE
    assert demo.main(['--runs', str(tmp_path / 'runs'), '--duration', '0.3',
                      '--invariance-only']) == 0
    (stamp,) = os.listdir(tmp_path / 'runs')
    assert os.path.isfile(tmp_path / 'runs' / stamp / 'invariance.png')
    assert 'figure:' in capsys.readouterr().out
