"""The executables as separate processes, started and stopped the way ``make demo`` does."""
import math
import os

import pytest

import ros_domains
from bag_content import SAMPLED_TOPICS, deterministic_content

pytestmark = [pytest.mark.ros, pytest.mark.sim, pytest.mark.slow]

DOMAINS = ros_domains.block(__name__)


def test_processes_hop_record_and_stop_cleanly(tmp_path, request):
    from modal_jump.cli import demo_system
    params = None
    if os.environ.get('MJ_NODES_PARAMS'):
        params = os.environ['MJ_NODES_PARAMS']
    domain = ros_domains.pick(__name__, request.node.nodeid, DOMAINS[:4])
    s = demo_system.run_demo(sim_time=1.5, wall_timeout=200.0, runs_dir=str(tmp_path),
                             domain_id=domain, params_file=params, quiet=True, composed=False)
    assert s['outcome'] == 'done', s
    # SIGINT ends every node with status 0 (Jazzy main idiom); the bag is complete.
    assert all(code == 0 for code in s['exit_codes'].values()), s['exit_codes']
    assert s['complete']
    c = s['counts']
    # Lockstep: one command per bridge step.  The bridge re-publishes a state whose command is
    # late (e.g. state 0 while the nodes' start gates wait for DDS discovery, which can take
    # a discovery period of ~3 s), so raw counts differ; distinct stamps must not: every
    # state but the last is answered, and every command answers a state.
    assert c['/motor_commands'] >= 1400 and c['/joint_states'] >= 1400
    content = deterministic_content(s['bag'], until_ns=10**12)
    states = {t for t, _ in content['/joint_states']}
    commands = {t for t, _ in content['/motor_commands']}
    assert commands <= states
    assert len(states) - len(commands) <= 1, (len(states), len(commands))
    assert c['/phase_events'] > 0 and c['/touchdown_target'] >= 1 and c['/mode_state'] > 0
    assert s['hops'] >= 1
    assert s['safe_holds'] == 0
    assert math.isfinite(s['apex_height_median'])


def test_lockstep_runs_with_the_same_seed_record_identical_messages(tmp_path, request):
    """Bridge in lockstep, same seed -> identical recorded messages per topic.

    Two runs of the demo's processes (separate processes over DDS, recorder included); per
    topic the distinct (stamp, decoded payload) pairs up to 1.2 s of simulated time are compared
    (``bag_content.deterministic_content``: /diagnostics left out, /efficiency compared by its
    per-cycle fields — both carry wall-clock-timer content).
    """
    from modal_jump.cli import demo_system
    # a domain id per run: a process of run 0 still winding down cannot reach run 1
    domain = ros_domains.pick(__name__, request.node.nodeid, DOMAINS[4::2])
    contents = []
    for run in range(2):
        s = demo_system.run_demo(sim_time=1.3, wall_timeout=200.0,
                                 runs_dir=str(tmp_path / f'run{run}'), domain_id=domain + run,
                                 quiet=True, composed=False)
        assert s['outcome'] == 'done', s
        assert s['complete']
        contents.append(deterministic_content(s['bag'], until_ns=1_200_000_000))
    a, b = contents
    assert set(a) == set(b)
    for topic in ('/joint_states', '/motor_states', '/odom', '/motor_commands',
                  '/phase_events', '/touchdown_target', '/clock'):
        assert topic in a, topic
    assert len(a['/motor_commands']) >= 1100 and len(a['/touchdown_target']) >= 2
    for topic in SAMPLED_TOPICS:
        if topic in a:
            sa, sb = dict(a[topic]), dict(b[topic])
            common = sorted(set(sa) & set(sb))
            # at most a few samples of the best-effort monitoring stream may be missing
            assert len(common) >= 0.9 * max(len(sa), len(sb)), (topic, len(sa), len(sb))
            a[topic] = [(k, sa[k]) for k in common]
            b[topic] = [(k, sb[k]) for k in common]
    for topic in sorted(a):
        if a[topic] != b[topic]:
            first = next((i for i, (x, y) in enumerate(zip(a[topic], b[topic])) if x != y),
                         min(len(a[topic]), len(b[topic])))
            pytest.fail(f'{topic}: runs differ ({len(a[topic])} vs {len(b[topic])} messages, '
                        f'first difference at #{first}: '
                        f'{a[topic][first][0] if first < len(a[topic]) else None} ns)')
