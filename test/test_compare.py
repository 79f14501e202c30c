"""``modal-jump compare``: the table's structure and physically checkable numbers."""
from __future__ import annotations

import json
import numpy as np

import pytest

from modal_jump.cli import main
from modal_jump.cli.compare import (CASES, QUADRUPED_CASES, QUADRUPED_TASK, TASK, _human,
                                    calibrate, compare, quadruped_row)

#: keys every measured row has, on every robot
COMMON_KEYS = {'case', 'label', 'fell', 'apex', 'speed', 'eta', 'motor_work_per_hop', 'cot',
               'apex_error', 'speed_error', 'matched', 'push_hops_survived', 'largest_push',
               'largest_push_impulse', 'push_limit', 'wall_time_s', 'speed_command',
               'apex_command', 'calibration'}
ROW_KEYS = COMMON_KEYS | {'robot', 'controller', 'k2_over_k1', 'fell_before_measurement',
                          'eta_window', 'max_identity_residual'}


def _linear_plant(fall_above=None):
    """A plant whose speed is 0.8 x its command + 0.01 and whose apex is its command - 0.02
    (falls for speed commands above ``fall_above``); counts its runs.
    """
    runs = []

    def measure(c):
        runs.append(c)
        if fall_above is not None and c[0] > fall_above:
            return None, None
        return {'speed': 0.8 * c[0] + 0.01, 'apex': c[1] - 0.02}, len(runs)
    return measure, runs


def test_calibration_hits_a_linear_plant_in_two_steps():
    """First step: speed taken proportional to its command (0.8 x + 0.01 is not), apex one to
    one (exact); after Broyden's update the second step leaves the speed error at
    ``1 - 0.8 / J00`` of the first step's residual (J00 = 0.876 here): < 0.2 %.
    """
    measure, runs = _linear_plant()
    fig, payload, cmd, hist = calibrate(measure, (0.1, 0.38), {'speed': 0.1, 'apex': 0.38},
                                        steps=2, tol=1e-9)
    assert len(runs) == 3 and payload == 3
    np.testing.assert_allclose(cmd, ((0.1 - 0.01) / 0.8, 0.40), rtol=2e-3)
    np.testing.assert_allclose([fig['speed'], fig['apex']], [0.1, 0.38], rtol=2e-3)
    assert abs(hist[2]['speed_error']) < 0.1 * abs(hist[1]['speed_error'])
    assert [h['fell'] for h in hist] == [False] * 3


def test_calibration_stops_within_tolerance_and_backs_off_a_fall():
    measure, runs = _linear_plant()
    _, _, cmd, hist = calibrate(measure, (0.1125, 0.40), {'speed': 0.1, 'apex': 0.38},
                                steps=2, tol=0.02)
    assert len(runs) == 1 and cmd == (0.1125, 0.40)          # already within 2 %
    # the first correction (command 0.1 / 0.09 x 0.1 = 0.111) falls: halfway back
    measure, runs = _linear_plant(fall_above=0.108)
    fig, _, cmd, hist = calibrate(measure, (0.1, 0.38), {'speed': 0.1, 'apex': 0.38},
                                  steps=2, tol=1e-9)
    assert [h['fell'] for h in hist] == [False, True, False]
    assert runs[2][0] == pytest.approx(0.5 * (runs[0][0] + runs[1][0]), rel=1e-12)
    assert fig['speed'] == pytest.approx(0.8 * runs[2][0] + 0.01)  # the best standing run


def test_cases_cover_the_issue():
    quad = {(c[2], c[3]) for c in QUADRUPED_CASES}
    assert ('robot_quadruped.yaml', 'modal') in quad and ('robot_quadruped.yaml', 'raibert') in quad
    kinds = {(c[2], c[3]) for c in CASES}
    assert ('robot_hopper_analysis.yaml', 'modal') in kinds       # modal leg + modal control
    assert ('robot_hopper_nonmodal.yaml', 'modal') in kinds       # same control, non-modal leg
    assert ('robot_hopper_analysis.yaml', 'raibert') in kinds     # Raibert, same leg


def test_human_table_of_a_fallen_and_a_measured_row():
    rows = [{'label': 'a', 'fell_before_measurement': True},
            {'label': 'b', 'fell_before_measurement': False, 'eta': 1.5, 'motor_work_per_hop': 0.5,
             'cot': 2.0, 'apex': 0.38, 'speed': 0.1, 'apex_error': 0.0, 'speed_error': 0.01,
             'push_hops_survived': 3, 'push_limit': 8, 'largest_push': 0.3}]
    text = _human({'rows': rows}, 'modal-jump compare')
    assert 'fell during the warm-up' in text
    assert 'command: modal-jump compare' in text
    assert '3/8' in text


def test_bad_arguments_exit_2(capsys):
    assert main(['compare', '--cases', 'nope']) == 2
    assert main(['compare', '--measure', '1']) == 2
    assert main(['compare', '--push-step', '0']) == 2


@pytest.mark.slow
def test_quick_table_raibert_json(capsys):
    """The quick run (4 warm-up hops, 2 measured, 2 pushes) of the Raibert case as JSON."""
    assert main(['compare', '--quick', '--json', '--cases', 'raibert']) == 0
    table = json.loads(capsys.readouterr().out)
    assert table['command'] == 'modal-jump compare --quick --cases raibert'
    assert table['task'] == TASK
    (row,) = table['rows']
    assert ROW_KEYS <= set(row)
    assert not row['fell_before_measurement']
    # eq. (25) is a ratio of positive works: > 0; < 2 for a controller that moves its motors
    # through a whole cycle each stance (measured 0.82)
    assert 0.0 < row['eta'] < 2.0
    assert row['motor_work_per_hop'] > 0.0 and row['cot'] > 0.0
    # the cost of transport is the work over m g distance: recompute it from the row
    hops = table['settings']['measured_hops'] - 1
    dist = row['speed'] * hops * (row['stance_time'] + 2 * 1.4 / 9.81)
    assert row['cot'] == pytest.approx(row['motor_work_per_hop'] * hops / (1.1 * 9.81 * dist),
                                       rel=0.3)
    # the energy identity int P_m - int P_j = dU_spring holds per hop up to the sampled
    # quadrature of the cycle ends (< 1 % of the positive motor work)
    assert row['max_identity_residual'] < 0.01
    assert 0 <= row['push_hops_survived'] <= row['push_limit'] == 2
    # the same controller in the pybullet hopper (3 s, energy ledger), pushed as well
    (b,) = table['bridge_rows']
    assert COMMON_KEYS <= set(b)
    assert not b['fell'] and 0.0 < b['eta'] < 2.0 and b['cot'] > 0.0
    assert b['motor_work_per_hop'] > 0.0
    assert 0 <= b['push_hops_survived'] <= b['push_limit'] == 2
    assert table['quadruped_rows'] == []


@pytest.mark.slow
def test_default_table_modal_against_raibert_on_the_modal_leg():
    """Default hop counts, modal and Raibert on the modal leg, both simulators: every row that
    stands matches the task within 5 % after the calibration, eq. (25) ranks the modal
    controller above Raibert's on the same leg, the Raibert rows survive pushes (measured:
    all 8 on the analysis hopper), the pushes are counted within the ladder.
    """
    table = compare(cases=['modal', 'raibert'])
    rows = {r['case']: r for r in table['rows']}
    bridge = {r['case']: r for r in table['bridge_rows']}
    for r in list(rows.values()) + list(bridge.values()):
        assert not r['fell']
        assert r['matched'], r['case']
        assert abs(r['apex_error']) <= 0.05 and abs(r['speed_error']) <= 0.05
        assert 0 <= r['push_hops_survived'] <= r['push_limit'] == 8
        assert r['largest_push'] == pytest.approx(0.2 * r['push_hops_survived'])
    for t in (rows, bridge):
        assert t['modal']['eta'] > t['raibert']['eta']
        assert t['modal']['motor_work_per_hop'] < t['raibert']['motor_work_per_hop']
    assert rows['raibert']['push_hops_survived'] >= 4
    r = rows['raibert']
    assert r['eta_tolerance_change'] < 1e-3 * r['eta']


@pytest.mark.slow
@pytest.mark.sim
def test_quadruped_modal_row_defines_the_task():
    """The modal quadruped's packaged pronk (30 s from a 2 cm drop, last 20 hops) is the
    quadruped task within 5 %; eq. (25) > 1 (the springs return energy each hop; measured
    1.50), one push counted.
    """
    (case,) = [c for c in QUADRUPED_CASES if c[0] == 'quadruped_modal']
    row = quadruped_row(case, pushes=1)
    assert not row['fell'] and row['matched']
    assert row['apex'] == pytest.approx(QUADRUPED_TASK['apex'], rel=0.05)
    assert row['speed'] == pytest.approx(QUADRUPED_TASK['speed'], rel=0.05)
    assert 1.0 < row['eta'] < 5.0
    assert row['push_limit'] == 1 and row['push_hops_survived'] in (0, 1)


@pytest.mark.sim
def test_bridge_push_changes_the_horizontal_velocity_only():
    """``BridgeSim.push(dv)``: the base's horizontal velocity changes by ``dv`` exactly, the
    vertical one and the joint velocities not at all (an impulse on the whole robot).
    """
    from sim_bridge.sim import BridgeSim
    with BridgeSim('hopper') as sim:
        st0 = sim.reset(sim.drop_state(0.05))
        st1 = sim.push(-0.4)
        np.testing.assert_allclose(st1.base_twist[0] - st0.base_twist[0], -0.4, rtol=1e-12)
        np.testing.assert_allclose(st1.base_twist[1:], st0.base_twist[1:], rtol=0, atol=1e-15)
        np.testing.assert_allclose(st1.dq, st0.dq, rtol=0, atol=1e-15)
        np.testing.assert_allclose(st1.base_pose, st0.base_pose, rtol=0, atol=1e-15)
        with pytest.raises(ValueError):
            sim.push(float('nan'))
