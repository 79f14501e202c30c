"""All four nodes and the bridge (lockstep) composed in ONE process on ONE executor.

A few seconds of simulated hopping; the behaviour is asserted from the messages: phases cycle
in order, motor commands finite and within limits and answering the state they belong to,
eta published and > 0, the recorded bag holds what the recorder counted.
"""
import math
import os
import time

import numpy as np
import pytest

import ros_domains
from bag_content import SAMPLED_TOPICS, deterministic_content

pytestmark = [pytest.mark.ros, pytest.mark.sim]

SIM_SECONDS = 3.0
WALL_DEADLINE = 240.0   # [s] bound of the wait; never reached when things work

DOMAINS = ros_domains.block(__name__)


@pytest.fixture
def system(request, tmp_path):
    import rclpy
    from rclpy.parameter import Parameter
    from modal_jump.nodes.startup import make_executor
    from sim_bridge.bridge_node import SimBridgeNode
    from modal_jump.nodes.efficiency_node import EfficiencyNode
    from modal_jump.nodes.mode_matching_node import ModeMatchingNode
    from modal_jump.nodes.recorder_node import RecorderNode
    from modal_jump.nodes.stance_control_node import StanceControlNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domains.pick(__name__, request.node.nodeid, DOMAINS[:6]))
    # The node processes' default executor (EventsExecutor; MJ_EXECUTOR=single for the other).
    ex = make_executor(context=ctx)
    nodes = []
    ctl = {}
    if os.environ.get('MJ_CONTROL_CONFIG'):
        ctl = {'control_config': os.environ['MJ_CONTROL_CONFIG']}
    sim = [Parameter('use_sim_time', value=True)]

    def make(cls, **params):
        node = cls(context=ctx, parameter_overrides=[Parameter(k, value=v)
                                                     for k, v in params.items()] + sim)
        nodes.append(node)
        ex.add_node(node)
        return node

    try:
        rec = RecorderNode(context=ctx, parameter_overrides=[
            Parameter('output', value=str(tmp_path / 'bag')),
            Parameter('topics', value=['/phase_events', '/motor_commands', '/efficiency',
                                       '/touchdown_target'])])
        nodes.append(rec)
        ex.add_node(rec)
        eff = make(EfficiencyNode)
        mm = make(ModeMatchingNode, **ctl)
        # target_timeout: the stance node waits for each hop's touchdown target (as in
        # config/nodes.yaml), so the waiting path runs here too.
        sc = make(StanceControlNode, stale_timeout=1.0, target_timeout=5.0, **ctl)
        bridge = make(SimBridgeNode, robot='quadruped', lockstep=True)
        yield ctx, ex, {'rec': rec, 'eff': eff, 'mm': mm, 'sc': sc, 'bridge': bridge}
    finally:
        ex.shutdown()
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_composed_system_hops(system):
    from modal_jump_msgs.msg import Efficiency, PhaseEvent
    from sensor_msgs.msg import JointState
    from modal_jump.nodes.qos import COMMAND_QOS, LATCHED_QOS, PHASE_EVENTS_QOS
    from modal_jump.nodes.recording import bag_summary
    ctx, ex, n = system
    import rclpy
    probe = rclpy.create_node('probe', context=ctx)
    ex.add_node(probe)
    events, cmds, effs = [], [], []
    probe.create_subscription(PhaseEvent, '/phase_events', events.append, PHASE_EVENTS_QOS)
    probe.create_subscription(JointState, '/motor_commands', cmds.append, COMMAND_QOS)
    probe.create_subscription(Efficiency, '/efficiency', effs.append, LATCHED_QOS)
    bridge, sc = n['bridge'], n['sc']
    deadline = time.monotonic() + WALL_DEADLINE
    while bridge._state.t < SIM_SECONDS:
        assert time.monotonic() < deadline, f'sim time {bridge._state.t} s at wall deadline'
        assert not bridge.failed, bridge.failed
        ex.spin_once(timeout_sec=0.05)
    # Let the last messages arrive (bounded).
    for _ in range(200):
        ex.spin_once(timeout_sec=0.0)
    ex.remove_node(probe)
    probe.destroy_node()

    # Lockstep: every bridge step was answered by exactly one fresh command.
    assert bridge.counters['steps'] >= int(SIM_SECONDS / 1e-3) - 1
    assert sc.counts['guard_replaced'] == 0
    lo, hi = sc._lower, sc._upper
    th = np.array([list(m.position) for m in cmds])
    assert th.shape[0] > 1000 and np.all(np.isfinite(th))
    assert np.all(th >= lo) and np.all(th <= hi)
    stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in cmds])
    assert np.all(np.diff(stamps) >= 0)

    # Phases cycle in order per leg: FLIGHT -> STANCE -> PUSH_OFF -> FLIGHT (the state machine
    # also lets a stance end in flight directly when the leg unloads before push-off), and
    # every event starts from the phase the previous one ended in.
    F, S, P = PhaseEvent.FLIGHT, PhaseEvent.STANCE, PhaseEvent.PUSH_OFF
    allowed = {(F, S), (S, P), (P, F), (S, F)}
    per_leg = {}
    for e in events:
        if e.event in ('touchdown', 'push_off', 'takeoff'):
            per_leg.setdefault(e.leg, []).append(e)
    assert per_leg, 'no phase events'
    for leg, seq in per_leg.items():
        for e in seq:
            assert (e.previous_phase, e.phase) in allowed, f'{leg}: {e.event} {e.previous_phase}->{e.phase}'
        for a, b in zip(seq, seq[1:]):
            assert b.previous_phase == a.phase, f'{leg}: {a.event} then {b.event}'
        hops = [e.hop_index for e in seq if e.event == 'takeoff']
        assert len(hops) >= 2, f'{leg}: fewer than 2 hops in {SIM_SECONDS} s'
        assert hops == sorted(hops)

    # eta published, > 0 for completed cycles.
    done = [e for e in effs if e.cycle_duration > 0]
    assert done, 'no completed efficiency cycle'
    assert all(e.eta_cycle > 0 for e in done if math.isfinite(e.eta_cycle))
    assert any(math.isfinite(e.eta_cycle) for e in done)

    # The bag holds exactly what the recorder received (close() takes what is still queued).
    rec = n['rec']
    rec.close()
    received = dict(rec.received)
    s = bag_summary(rec.bag.path)
    assert s.complete and s.counts == received


@pytest.mark.slow
def test_composed_and_separate_processes_record_identical_messages(tmp_path, request):
    """``modal-jump run --composed`` (every node in one process, one executor) and separate
    processes, same seed and parameters, lockstep: per topic the same distinct (stamp,
    decoded payload) pairs up to 1.2 s of simulated time (as the determinism test of two
    separate-process runs, ``bag_content.deterministic_content``).
    """
    from modal_jump.cli import demo_system
    # a domain id per run: a process of run 0 still winding down cannot reach run 1
    domain = ros_domains.pick(__name__, request.node.nodeid, DOMAINS[6::2])
    contents = []
    for run, composed in enumerate((True, False)):
        s = demo_system.run_demo(sim_time=1.3, wall_timeout=200.0,
                                 runs_dir=str(tmp_path / f'run{run}'), domain_id=domain + run,
                                 quiet=True, composed=composed)
        assert s['outcome'] == 'done', s
        assert s['complete'] and set(s['exit_codes'].values()) == {0}, s['exit_codes']
        contents.append(deterministic_content(s['bag'], until_ns=1_200_000_000))
    a, b = contents
    assert set(a) == set(b)
    assert len(a['/motor_commands']) >= 1100 and len(a['/touchdown_target']) >= 2
    for topic in SAMPLED_TOPICS:          # best-effort monitoring: common stamps
        if topic in a:
            sa, sb = dict(a[topic]), dict(b[topic])
            common = sorted(set(sa) & set(sb))
            assert len(common) >= 0.9 * max(len(sa), len(sb)), (topic, len(sa), len(sb))
            a[topic] = [(k, sa[k]) for k in common]
            b[topic] = [(k, sb[k]) for k in common]
    for topic in sorted(a):
        assert a[topic] == b[topic], f'{topic}: composed and separate runs differ'
