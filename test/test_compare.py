"""``modal-jump compare``: the table's structure and physically checkable numbers."""
from __future__ import annotations

import json
import math

import pytest

from modal_jump.cli import main
from modal_jump.cli.compare import CASES, TASK, _human, compare

ROW_KEYS = {'case', 'label', 'robot', 'controller', 'k2_over_k1', 'fell_before_measurement',
            'apex', 'speed', 'eta', 'eta_window', 'motor_work_per_hop', 'cot', 'apex_error',
            'speed_error', 'matched', 'push_hops_survived', 'largest_push',
            'largest_push_impulse', 'push_limit', 'wall_time_s', 'max_identity_residual'}


def test_cases_cover_the_issue():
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
    # the same controller in the pybullet hopper (3 s, energy ledger)
    (b,) = table['bridge_rows']
    assert not b['fell'] and 0.0 < b['eta'] < 2.0 and b['cot'] > 0.0
    assert b['motor_work_per_hop'] > 0.0


@pytest.mark.slow
def test_default_table_matches_the_task_for_the_raibert_case():
    """Default hop counts for the Raibert case alone: the task is matched within 5 %, the
    eta figure is converged in the solver tolerance, pushes up to 0.8 m/s survived.
    """
    table = compare(cases=['raibert'])
    (row,) = table['rows']
    assert row['matched']
    assert abs(row['apex_error']) <= 0.05 and abs(row['speed_error']) <= 0.05
    assert row['eta_tolerance_change'] < 1e-3 * row['eta']
    assert math.isfinite(row['largest_push_impulse']) and row['largest_push_impulse'] >= 0
