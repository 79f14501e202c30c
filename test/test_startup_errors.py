"""Start-up and command-line errors end with exit status 2 and one line naming the problem.

Each case runs as its own subprocess: the five node executables (``python -m <module>``) with
a missing, unparsable or malformed ``--params-file``, a parameter they do not declare, or a
bad value; ``modal-jump record`` with a bad ``--topics`` / ``--output``; ``--plot`` into a
directory that does not exist.  Every case must exit with its status, print no traceback,
and end stderr with a line that names the problem (rcl may log a line of its own before it).
The cases of one table start together on a thread pool (each process spends ~1 s importing).
"""
from __future__ import annotations

import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

import ros_domains

#: every process of this file runs alone in this domain (none of them talks to another)
(DOMAIN_ID,) = ros_domains.block(__name__)

NODES = {
    'sim_bridge_node': 'sim_bridge.bridge_node',
    'stance_control_node': 'modal_jump.nodes.stance_control_node',
    'mode_matching_node': 'modal_jump.nodes.mode_matching_node',
    'efficiency_node': 'modal_jump.nodes.efficiency_node',
    'recorder_node': 'modal_jump.nodes.recorder_node',
}


def _files(d: Path) -> dict:
    """The bad input files of the cases, written into ``d``."""
    files = {
        'broken': 'efficiency_node: [\n',
        'top_list': '- a\n- b\n',
        'no_ros_parameters': 'efficiency_node:\n  window: 3.0\n',
        'mixed_list': 'efficiency_node:\n  ros__parameters:\n    joint_names: [1, "a"]\n',
        'orphan_ros_parameters': 'ros__parameters:\n  window: 1.0\n',
        # accepted by the structure check, refused by rcl's parser
        'rcl_refuses': ('efficiency_node:\n  ros__parameters:\n    window: 1.0\n'
                        '  sub:\n    ros__parameters:\n      x: 1\n'),
        'unknown_key': 'efficiency_node:\n  ros__parameters:\n    windw: 3.0\n',
    }
    out = {}
    for name, text in files.items():
        out[name] = d / f'{name}.yaml'
        out[name].write_text(text)
    out['binary'] = d / 'binary.yaml'
    out['binary'].write_bytes(bytes(range(256)) * 4)
    out['missing'] = d / 'missing.yaml'
    out['a_file'] = d / 'a_file'
    out['a_file'].write_text('not a directory\n')
    return out


def _node(name: str, *ros_args) -> list:
    return [sys.executable, '-m', NODES[name], '--ros-args', *map(str, ros_args)]


def _cli(*args) -> list:
    return [sys.executable, '-m', 'modal_jump.cli', *map(str, args)]


def ros_cases(f: dict) -> dict:
    """Cases that start rclpy: id -> (argv, exit status, text of stderr's last line)."""
    cases = {}
    for name in NODES:
        cases[f'{name}-params-file-missing'] = (
            _node(name, '--params-file', f['missing']), 2,
            f'--params-file {f["missing"]}: no such file')
        cases[f'{name}-params-file-unparsable'] = (
            _node(name, '--params-file', f['broken']), 2, 'broken.yaml: not valid YAML (')
        cases[f'{name}-unknown-parameter'] = (
            _node(name, '-p', 'no_such_parameter:=1'), 2,
            f'invalid parameter: no_such_parameter: not a parameter of {name}')
    e = 'efficiency_node'
    cases.update({
        'params-file-binary': (_node(e, '--params-file', f['binary']), 2,
                               'binary.yaml: not a text file'),
        'params-file-directory': (_node(e, '--params-file', f['a_file'].parent), 2,
                                  ': not a file'),
        'params-file-no-name': (_node(e, '--params-file'), 2, '--params-file: needs a file name'),
        'params-file-top-level-list': (_node(e, '--params-file', f['top_list']), 2,
                                       'top_list.yaml: top level must be a mapping'),
        'params-file-no-ros-parameters': (
            _node(e, '--params-file', f['no_ros_parameters']), 2,
            'efficiency_node.window: expected a node section with ros__parameters'),
        'params-file-mixed-list': (_node(e, '--params-file', f['mixed_list']), 2,
                                   'joint_names: a list must hold one type (got int, str)'),
        'params-file-orphan-ros-parameters': (
            _node(e, '--params-file', f['orphan_ros_parameters']), 2,
            'ros__parameters needs a node name above it'),
        'params-file-rcl-refuses': (_node(e, '--params-file', f['rcl_refuses']), 2,
                                    "invalid ROS arguments: failed to initialize rcl: Couldn't "
                                    'parse params file'),
        'params-file-unknown-key': (_node(e, '--params-file', f['unknown_key']), 2,
                                    "windw: not a parameter of efficiency_node (did you mean "
                                    "'window'?)"),
        'duplicate-joint-names': (_node(e, '-p', "joint_names:=['a','b','a']"), 2,
                                  "joint_names: 'a' appears twice"),
        'recorder-output-is-a-file': (_node('recorder_node', '-p', f'output:={f["a_file"]}'),
                                      2, 'output: ' + repr(str(f['a_file']))
                                      + ' exists and is not a directory'),
        'recorder-output-unwritable': (_node('recorder_node', '-p', 'output:=/proc/x'), 2,
                                       "output: cannot write a bag in '/proc/x'"),
        'recorder-bad-topic': (_node('recorder_node', '-p', "topics:=['/bad topic!']"), 2,
                               "topics: '/bad topic!' is not a valid topic name"),
        'record-output-proc': (_cli('record', '--output', '/proc/x', '--duration', '1'), 2,
                               "output: cannot write a bag in '/proc/x'"),
        'record-output-is-a-file': (_cli('record', '--output', f['a_file'], '--duration', '1'),
                                    2, 'exists and is not a directory'),
        'record-bad-topic': (_cli('record', '--topics', '/bad topic!', '--output',
                                  f['a_file'].parent / 'never', '--duration', '1'), 2,
                             "topics: '/bad topic!' is not a valid topic name"),
        # valid arguments, but nothing arrives: the bag is written, the status says so
        'record-topic-nobody-publishes': (
            _cli('record', '--topics', '/nobody_publishes_this', '--output',
                 f['a_file'].parent / 'empty_bag', '--duration', '1'), 1,
            'recorded nothing on /nobody_publishes_this (no publisher)'),
    })
    return cases


def cli_cases(f: dict) -> dict:
    """Cases without rclpy: id -> (argv, exit status, text of stderr's last line)."""
    missing = '/nonexistent_dir_of_modal_jump/x.png'
    return {
        'design-binary-config': (_cli('design', 'two-segment', '--config', f['binary']), 2,
                                 'binary.yaml: not a text file'),
        'invariance-plot-no-directory': (
            _cli('invariance', '--plot', missing), 2,
            'argument --plot: /nonexistent_dir_of_modal_jump/x.png: directory '
            '/nonexistent_dir_of_modal_jump does not exist'),
        'hop-plot-no-directory': (_cli('hop', '--plot', missing), 2,
                                  'argument --plot: /nonexistent_dir_of_modal_jump/x.png'),
        'poincare-plot-no-directory': (_cli('poincare', '--plot', missing), 2,
                                       'argument --plot: /nonexistent_dir_of_modal_jump/x.png'),
        'hop-plot-is-a-directory': (_cli('hop', '--plot', f['a_file'].parent), 2,
                                    'is a directory, not a file'),
        'run-params-file-missing': (_cli('run', '--composed', '--params-file', f['missing'],
                                         '--duration', '1'), 2,
                                    f'modal-jump run: --params-file {f["missing"]}: no such file'),
        'run-params-file-unparsable': (_cli('run', '--params-file', f['broken'], '--duration',
                                            '1'), 2, 'broken.yaml: not valid YAML ('),
    }


def _run_all(cases: dict, cwd: Path) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')

    def one(argv):
        return subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True,
                              timeout=120)
    with ThreadPoolExecutor(max_workers=4) as pool:
        futures = {k: pool.submit(one, argv) for k, (argv, _, _) in cases.items()}
        return {k: fut.result() for k, fut in futures.items()}


def _table(tmp_path_factory, make):
    d = tmp_path_factory.mktemp('startup_errors')
    cases = make(_files(d))
    return cases, _run_all(cases, d)


@pytest.fixture(scope='module')
def ros_results(tmp_path_factory):
    return _table(tmp_path_factory, ros_cases)


@pytest.fixture(scope='module')
def cli_results(tmp_path_factory):
    return _table(tmp_path_factory, cli_cases)


def _check(case, result) -> None:
    _, status, text = case
    err = result.stderr
    assert 'Traceback' not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines, f'nothing on stderr (exit {result.returncode})'
    assert result.returncode == status, err
    assert text in lines[-1], lines[-1]


def _ids(make) -> list:
    fake = {k: Path('/x') / k for k in ('broken', 'top_list', 'no_ros_parameters', 'mixed_list',
                                        'orphan_ros_parameters', 'rcl_refuses', 'unknown_key',
                                        'binary', 'missing', 'a_file')}
    return list(make(fake))


@pytest.mark.ros
@pytest.mark.parametrize('case_id', _ids(ros_cases))
def test_ros_start_up_error(ros_results, case_id):
    cases, results = ros_results
    _check(cases[case_id], results[case_id])


@pytest.mark.parametrize('case_id', _ids(cli_cases))
def test_cli_error(cli_results, case_id):
    cases, results = cli_results
    _check(cases[case_id], results[case_id])


@pytest.mark.ros
def test_record_writes_no_bag_on_invalid_arguments(ros_results):
    """The refused commands created nothing: the bad topic is refused before the bag."""
    cases, _ = ros_results

    def output(case_id):
        argv = cases[case_id][0]
        return Path(argv[argv.index('--output') + 1])
    assert not output('record-bad-topic').exists()
    assert any(output('record-topic-nobody-publishes').glob('*.mcap'))   # a valid run: a bag


def test_plot_directory_is_not_created(cli_results):
    assert not os.path.exists('/nonexistent_dir_of_modal_jump')
