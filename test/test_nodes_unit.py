"""Node plumbing: validation by name, NaN, mis-sized, stale -> hold -> resume, parameters, fuzz.

Callbacks are called directly with constructed messages (deterministic, no executor); each
test has its own rclpy Context and ROS_DOMAIN_ID.
"""
import math
import os
import subprocess
import sys

import numpy as np
import pytest

import ros_domains

from modal_jump.nodes import wire

pytestmark = pytest.mark.ros

JOINTS = ['fore_thigh', 'fore_pulley', 'hind_thigh', 'hind_pulley']


#: domain ids of the ``ros_context`` fixture (conftest); the last id of the block is the
#: subprocess test's
ROS_CONTEXT_DOMAINS = ros_domains.block(__name__)[:-1]


@pytest.fixture
def ctx(ros_context):
    return ros_context


def _make(ctx, cls, **overrides):
    return ctx.make(cls, **overrides)


def _js(names, pos, vel=None, eff=None, sec=0, nsec=0):
    from sensor_msgs.msg import JointState
    m = JointState(name=list(names), position=[float(x) for x in pos])
    if vel is not None:
        m.velocity = [float(x) for x in vel]
    if eff is not None:
        m.effort = [float(x) for x in eff]
    m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
    return m


def _rs(layout, k_ms, q, dq=None, tau=None, theta=None, dtheta=None, pose=(0.0, 0.3, 0.0),
        twist=(0.0, 0.0, 0.0), order=None, stamp_ns=None):
    """A robot state JointState (``StateLayout``: links, motors, base) with stamp ``k_ms``
    ms, its joints in ``order`` (indices into ``layout.names``) if given.
    """
    n = len(layout.links)
    q = np.asarray(q, float)
    dq = np.zeros(n) if dq is None else dq
    tau = np.zeros(n) if tau is None else tau
    theta = q if theta is None else theta
    dtheta = np.zeros(n) if dtheta is None else dtheta
    pos, vel, eff = layout.message_fields(q, dq, tau, theta, dtheta, pose, twist)
    names = list(layout.names)
    if order is not None:
        names, pos, vel, eff = ([x[i] for i in order] for x in (names, pos, vel, eff))
    t_ns = k_ms * 1_000_000 if stamp_ns is None else stamp_ns
    return _js(names, pos, vel, eff, *divmod(t_ns, 10**9))


# --------------------------------------------------------------------------- JointStateReader
def test_reader_orders_by_name_and_rejects_malformed():
    from modal_jump.nodes.inputs import JointStateReader
    r = JointStateReader(JOINTS, require_effort=True, max_abs_velocity=100.0)
    s = r.read(_js(JOINTS, [1, 2, 3, 4], [5, 6, 7, 8], [9, 10, 11, 12], sec=1))
    np.testing.assert_array_equal(s.position, [1, 2, 3, 4])
    # Same joints in another order -> same arrays in our order.
    perm = [2, 0, 3, 1]
    s2 = r.read(_js([JOINTS[i] for i in perm], [[1, 2, 3, 4][i] for i in perm],
                    [[5, 6, 7, 8][i] for i in perm], [[9, 10, 11, 12][i] for i in perm], sec=2))
    np.testing.assert_array_equal(s2.position, [1, 2, 3, 4])
    np.testing.assert_array_equal(s2.effort, [9, 10, 11, 12])
    bad = {
        'names': [_js(JOINTS[:3], [0] * 3, [0] * 3, [0] * 3, sec=3),                 # missing
                  _js(JOINTS[:3] + ['elbow'], [0] * 4, [0] * 4, [0] * 4, sec=3),    # unknown
                  _js(JOINTS[:3] + ['fore_thigh'], [0] * 4, [0] * 4, [0] * 4, sec=3)],  # dup
        'length': [_js(JOINTS, [0] * 3, [0] * 4, [0] * 4, sec=3),
                   _js(JOINTS, [0] * 4, [0] * 4, [], sec=3)],
        'non_finite': [_js(JOINTS, [0, math.nan, 0, 0], [0] * 4, [0] * 4, sec=3),
                       _js(JOINTS, [0] * 4, [0, 0, math.inf, 0], [0] * 4, sec=3)],
        'range': [_js(JOINTS, [0] * 4, [0, 0, 0, 1e3], [0] * 4, sec=3)],
        'stamp': [_js(JOINTS, [0] * 4, [0] * 4, [0] * 4, sec=1)],
    }
    for reason, msgs in bad.items():
        for m in msgs:
            assert r.read(m) is None, reason
    assert dict(r.rejections) == {k: len(v) for k, v in bad.items()}
    assert r.accepted == 2
    np.testing.assert_array_equal(r.last.position, [1, 2, 3, 4])   # last good kept
    # Equal stamp (lockstep re-publication) is accepted.
    assert r.read(_js(JOINTS, [0] * 4, [0] * 4, [0] * 4, sec=2)) is not None


def test_watchdog_transitions():
    from modal_jump.nodes.watchdog import StaleWatchdog
    w = StaleWatchdog(0.02)
    assert w.check(10**9) is None            # not armed before the first input
    w.feed(0)
    assert w.check(20_000_000) is None       # exactly the timeout: not yet stale
    assert w.check(20_000_001) == 'stale'
    assert w.check(30_000_000) is None       # reported once
    assert w.feed(31_000_000) == 'resumed'
    assert not w.stale and w.trips == 1


# --------------------------------------------------------------------------- parameters
def test_invalid_startup_parameter_names_parameter_and_range(ctx):
    from modal_jump.nodes.params import ParameterError
    from modal_jump.nodes.efficiency_node import EfficiencyNode
    with pytest.raises(ParameterError, match=r'window: must be .*0\.01, 600\.0'):
        _make(ctx, EfficiencyNode, window=-1.0)


def test_runtime_parameter_changes_validated_with_reason(ctx):
    from rclpy.parameter import Parameter
    from modal_jump.nodes.efficiency_node import EfficiencyNode
    node = _make(ctx, EfficiencyNode)
    ok = node.set_parameters([Parameter('window', value=0.5)])[0]
    assert ok.successful and node.meter.window == 0.5 and node.config.window == 0.5
    bad = node.set_parameters([Parameter('window', value=1e6)])[0]
    assert not bad.successful and 'window' in bad.reason
    assert node.config.window == 0.5
    ro = node.set_parameters([Parameter('max_abs_effort', value=1.0)])[0]
    assert not ro.successful and 'read-only' in ro.reason.lower()
    desc = node.describe_parameter('window')
    assert desc.floating_point_range[0].step == 0.0 and desc.description


def test_parameter_errors_name_the_parameter_behind_the_work():
    from modal_jump.nodes.params import ParameterError, parameter_errors
    with pytest.raises(ParameterError, match=r'^robot_config: x\.yaml: cannot read$'):
        with parameter_errors('robot_config'):
            raise OSError('x.yaml: cannot read')
    with pytest.raises(ParameterError, match=r'^gui: no display$'):
        with parameter_errors(''):
            raise ValueError('gui: no display')
    with pytest.raises(ParameterError, match=r'^window: must be'):
        with parameter_errors('other'):             # already named: passed through as is
            raise ParameterError('window: must be in [0.01, 600.0]')
    with pytest.raises(KeyError):
        with parameter_errors('robot_config'):      # not a configuration error
            raise KeyError('bug')


def test_invalid_parameter_exits_nonzero_with_name():
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domains.block(__name__)[-1]))
    r = subprocess.run([sys.executable, '-m', 'modal_jump.nodes.efficiency_node', '--ros-args',
                        '-p', 'publish_rate:=0.0'], env=env, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2
    assert 'publish_rate' in r.stderr and '[0.1, 1000.0]' in r.stderr


# --------------------------------------------------------------------------- efficiency node
def test_efficiency_node_cycles_match_batch(ctx):
    from modal_jump_msgs.msg import PhaseEvent
    from modal_jump.core.efficiency import efficiency
    from modal_jump.nodes.efficiency_node import EfficiencyNode
    node = _make(ctx, EfficiencyNode, window=0.3)
    published = []
    node.pub.publish = published.append
    dt, w = 1e-3, 2 * math.pi * 3.0
    t = np.arange(0, 1.0, dt)
    dq = np.stack([np.cos(w * t), 0.5 * np.cos(w * t + 0.3)] * 2, axis=1)
    dth = 0.4 * np.stack([np.cos(w * t + 1.0), np.cos(w * t)] * 2, axis=1)
    tau = np.stack([np.sin(w * t), np.sin(w * t + 0.2)] * 2, axis=1)
    from modal_jump.nodes.robot_setup import state_layout
    layout = state_layout('quadruped', JOINTS)
    # joints in another order than the bridge's, motors mixed between the links
    order = [6, 3, 1, 4, 0, 10, 2, 8, 5, 9, 7]
    td = {200: 1, 533: 2, 866: 3}
    for i, ti in enumerate(t):
        sec, nsec = divmod(int(round(ti * 1e9)), 10**9)
        node.on_state(_rs(layout, 0, [0] * 4, dq[i], tau[i], dtheta=dth[i], order=order,
                          stamp_ns=int(round(ti * 1e9))))
        if i in td:
            ev = PhaseEvent(event='touchdown', hop_index=td[i])
            ev.header.stamp.sec, ev.header.stamp.nanosec = sec, nsec
            node.on_phase_event(ev)
            node.on_phase_event(ev)   # the other leg's touchdown of the same hop: no boundary
    assert node.meter.cycles_completed == 2
    pj, pm = np.sum(dq * tau, axis=1), np.sum(dth * tau, axis=1)
    ref = efficiency(pj[533:867], pm[533:867], t[533:867])
    c = node.meter.last_cycle
    np.testing.assert_allclose(c.eta, ref.eta, rtol=1e-12)
    np.testing.assert_allclose(published[-1].eta_cycle, ref.eta, rtol=1e-12)
    np.testing.assert_allclose(published[-1].positive_motor_work_cycle,
                               ref.positive_motor_work, rtol=1e-12)
    assert published[-1].cycle_index == 1
    assert node.reader.rejected == 0 and node.reader.accepted == len(t)


# --------------------------------------------------------------------------- stance node
def _state(node, k, q=None, dq=None, theta=None, tau=None, z=0.3, vx=0.0, vz=0.0):
    """Feed one robot state (links, motors, trunk in one message) with stamp k ms."""
    n = len(node.setup.joint_names)
    q = np.full(n, 0.3) * np.tile([1, -1], n // 2) if q is None else q
    node.on_state(_rs(node.setup.layout, k, q, dq, tau, theta, pose=(0.0, z, 0.0),
                      twist=(vx, vz, 0.0)))


class _Capture:
    def __init__(self, node):
        self.cmds, self.events = [], []
        # /motor_commands goes out pre-encoded (modal_jump.nodes.wire)
        node.pub_cmd.publish = lambda b: self.cmds.append(
            (wire.decode_joint_state(b).stamp_ns, list(wire.decode_joint_state(b).position)))
        node.pub_events.publish = lambda m: self.events.append(m.event)
        node.pub_array.publish = lambda m: None


def _assert_commands_ok(node, cmds):
    lo, hi = node._lower, node._upper
    for _, th in cmds:
        th = np.asarray(th)
        assert np.all(np.isfinite(th)) and np.all(th >= lo) and np.all(th <= hi)


def test_stance_node_lockstep_answers_each_state_once(ctx):
    from modal_jump.nodes.stance_control_node import StanceControlNode
    node = _make(ctx, StanceControlNode)
    cap = _Capture(node)
    for k in range(1, 21):
        _state(node, k)
    assert [s for s, _ in cap.cmds] == [k * 1_000_000 for k in range(1, 21)]
    # The bridge re-publishes state 20 (our command was lost): answered again, same command.
    _state(node, 20)
    assert cap.cmds[-1] == cap.cmds[-2] and node.counts['republished_answers'] >= 1
    _assert_commands_ok(node, cap.cmds)


def test_stance_node_rejects_bad_input_and_never_commands_nonsense(ctx):
    from modal_jump.nodes.stance_control_node import StanceControlNode
    node = _make(ctx, StanceControlNode)
    cap = _Capture(node)
    names = list(node.setup.layout.names)
    n = len(names)
    _state(node, 1)
    n0 = len(cap.cmds)
    node.on_state(_js(names, [math.nan] * n, [0] * n, [0] * n, 0, 2_000_000))
    node.on_state(_js(names[:-1], [0] * (n - 1), [0] * (n - 1), [0] * (n - 1), 0, 2_000_000))
    node.on_state(_js(names, [0] * n, [0] * n, [0] * (n - 1), 0, 2_000_000))
    node.on_state(_js(names, [0] * n, [0] * (n - 3) + [60.0, 0, 0], [0] * n, 0, 2_000_000))
    assert len(cap.cmds) == n0                      # nothing answered on rejected input
    assert node.reader.rejected == 4
    assert dict(node.reader.rejections) == {'non_finite': 1, 'names': 1, 'length': 1,
                                            'range': 1}   # trunk speed 60 > 50 m/s
    _state(node, 2, q=np.array([0.3, -0.3, 0.3, -0.3])[[0, 1, 2, 3]])
    assert len(cap.cmds) == n0 + 1
    _assert_commands_ok(node, cap.cmds)


def test_stance_node_stale_input_holds_and_resumes(ctx):
    from modal_jump.nodes.stance_control_node import StanceControlNode
    node = _make(ctx, StanceControlNode, stale_timeout=0.02)
    cap = _Capture(node)
    clock = {'ns': 0}
    node._now_ns = lambda: clock['ns']
    for k in range(1, 6):
        clock['ns'] = k * 1_000_000
        _state(node, k)
    last = cap.cmds[-1][1]
    clock['ns'] = 5_000_000 + 20_000_000
    node.check_stale()
    assert not node.safe_hold                       # exactly the timeout: still fresh
    clock['ns'] += 1
    node.check_stale()
    assert node.safe_hold and cap.events[-1] == 'safe_hold'
    assert cap.cmds[-1][1] == last                   # motors hold the last command
    node.check_stale()
    assert cap.events.count('safe_hold') == 1        # reported once
    clock['ns'] += 1_000_000
    _state(node, 6)
    assert not node.safe_hold and cap.events[-1] == 'resume'
    assert cap.cmds[-1][0] == 6_000_000
    _assert_commands_ok(node, cap.cmds)


# --------------------------------------------------------------------------- fuzz
def _random_joint_state(rng, names, need_effort):
    """A JointState that is malformed in one random way (or occasionally valid)."""
    from sensor_msgs.msg import JointState
    n = len(names)
    kind = rng.integers(0, 9)
    nm = list(names)
    pos, vel, eff = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)
    if kind == 0:
        nm = list(rng.permutation(nm))                 # valid, other order
    elif kind == 1:
        nm = nm[:rng.integers(0, n)]                   # missing
    elif kind == 2:
        nm[rng.integers(0, n)] = 'bogus'               # unknown
    elif kind == 3:
        pos = rng.normal(size=rng.integers(0, 2 * n))  # mis-sized
    elif kind == 4:
        vel[rng.integers(0, n)] = rng.choice([np.nan, np.inf, -np.inf])
    elif kind == 5:
        pos[rng.integers(0, n)] = rng.choice([1e6, -1e9, np.nan])
    elif kind == 6:
        eff = np.array([]) if need_effort else eff
    elif kind == 7:
        nm[0] = nm[-1]                                 # duplicate
    m = JointState(name=nm, position=pos.tolist(), velocity=vel.tolist(), effort=eff.tolist())
    stamp = int(rng.integers(0, 2_000_000_000))        # backwards half of the time
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp, 10**9)
    return m


@pytest.mark.fuzz
def test_fuzz_malformed_messages(ctx, fuzz_count):
    from modal_jump_msgs.msg import PhaseEvent, TouchdownTarget
    from modal_jump.nodes.efficiency_node import EfficiencyNode
    from modal_jump.nodes.mode_matching_node import ModeMatchingNode
    from modal_jump.nodes.stance_control_node import StanceControlNode
    rng = np.random.default_rng(12345)
    stance = _make(ctx, StanceControlNode)
    eff = _make(ctx, EfficiencyNode)
    mm = _make(ctx, ModeMatchingNode)
    cap = _Capture(stance)
    mm.pub_mode.publish = lambda m: None
    targets = []
    mm.pub_target.publish = targets.append
    names = list(stance.setup.joint_names)
    state_names = list(stance.setup.layout.names)     # links, motors, trunk: one message
    N = fuzz_count
    for i in range(N):
        js = _random_joint_state(rng, state_names, True)
        stance.on_state(js)
        eff.on_state(js)
        mm.on_state(js)
        if i % 10 == 0:
            t = TouchdownTarget(joint_names=list(rng.permutation(names))[:rng.integers(0, 5)],
                                joint_positions=rng.normal(size=rng.integers(0, 5)).tolist())
            stance.on_target(t)
            ev = PhaseEvent(event=str(rng.choice(['takeoff', 'touchdown', 'x'])),
                            hop_index=int(rng.integers(0, 5)))
            ev.header.stamp.sec = int(rng.integers(0, 3))
            eff.on_phase_event(ev)
            mm.on_phase_event(ev)
    _assert_commands_ok(stance, cap.cmds)
    for m in targets:
        assert np.all(np.isfinite(m.joint_positions))
    # Counters match what was rejected: every message is either accepted or counted.
    for r in (stance.reader, eff.reader, mm.reader):
        assert r.accepted + r.rejected == N
        assert r.rejected > N // 2
    assert stance.counts['guard_replaced'] == 0


def _corrupt(rng, b: bytes) -> bytes:
    """Serialized bytes made malformed in one random way (or left valid)."""
    r = rng.random()
    if r < 0.25:
        return b
    if r < 0.5:
        return b[:int(rng.integers(0, len(b)))]                    # truncated
    if r < 0.75:
        a = bytearray(b)
        for _ in range(int(rng.integers(1, 6))):
            a[int(rng.integers(0, len(a)))] = int(rng.integers(0, 256))   # bit rot
        return bytes(a)
    return bytes(rng.integers(0, 256, int(rng.integers(0, 120)), dtype=np.uint8))


@pytest.mark.fuzz
def test_fuzz_malformed_bytes_on_the_raw_subscriptions(ctx, fuzz_count):
    """The 1 kHz subscriptions are raw (CDR bytes): ``fuzz_count`` random valid, malformed,
    truncated and garbage byte strings per stream — no exception escapes, every message is
    accepted or counted, no bad command is published.
    """
    from rclpy.serialization import serialize_message
    from modal_jump.nodes.efficiency_node import EfficiencyNode
    from modal_jump.nodes.mode_matching_node import ModeMatchingNode
    from modal_jump.nodes.stance_control_node import StanceControlNode
    rng = np.random.default_rng(99)
    stance = _make(ctx, StanceControlNode)
    eff = _make(ctx, EfficiencyNode)
    mm = _make(ctx, ModeMatchingNode)
    cap = _Capture(stance)
    mm.pub_mode.publish = lambda m: None
    mm.pub_target.publish = lambda m: None
    names = list(stance.setup.layout.names)           # links, motors, trunk: one message
    N = fuzz_count
    for i in range(N):
        js = _corrupt(rng, serialize_message(_random_joint_state(rng, names, True)))
        stance.on_state(js)
        eff.on_state(js)
        mm.on_state(js)
    _assert_commands_ok(stance, cap.cmds)
    for r in (stance.reader, eff.reader, mm.reader):
        assert r.accepted + r.rejected == N
        assert r.rejections['malformed'] > N // 10       # the decoder's errors are counted
        assert r.accepted > 0
    assert stance.counts['guard_replaced'] == 0


# --------------------------------------------------------------------------- deterministic targets
def _target(node, stamp_ns, hop, q=None):
    from modal_jump_msgs.msg import TouchdownTarget
    names = list(node.setup.joint_names)
    q = [0.3, -0.3] * (len(names) // 2) if q is None else q
    t = TouchdownTarget(joint_names=names, joint_positions=[float(x) for x in q],
                        hop_index=int(hop), converged=True)
    t.header.stamp.sec, t.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    return t


def test_plan_target_and_amplitude_reach_the_stance_controller(ctx):
    """Hopper with the analysis gains (apex law, eq. (20)'s threshold scheduled on the
    target): the mode-matching node publishes its plan's ``alpha_des`` and ``theta_hat``; the
    stance node schedules the threshold on the message's target and pushes off with its
    amplitude; empty fields fall back to the configured target and amplitude.
    """
    from modal_jump.core.control.state_machine import scheduled_threshold
    from modal_jump.nodes.mode_matching_node import ModeMatchingNode
    from modal_jump.nodes.stance_control_node import StanceControlNode
    kw = dict(robot='hopper', control_config='hopper_analysis_control.yaml')
    mm = _make(ctx, ModeMatchingNode, takeoff_angle_des=0.2, **kw)
    out = []
    mm.pub_target.publish = out.append
    mm._publish_drop_plan()
    plan = mm.planners['leg'].last_plan
    assert plan.alpha_des == 0.2 and plan.theta_hat is not None
    assert list(out[-1].takeoff_angle_des) == [0.2]
    assert list(out[-1].push_off_amplitude) == [plan.theta_hat]
    node = _make(ctx, StanceControlNode, **kw)
    c = node.control.leg_controllers['leg']
    cfg = node.setup.control
    sm = cfg.state_machine
    assert sm.eps_tau_n_taper > 0 and cfg.foot_placement.takeoff_angle_des != 0.2
    msg = out[-1]
    msg.push_off_amplitude = [0.31]
    node.on_target(msg)
    assert node.counts['rejected_targets'] == 0
    assert c.target.alpha_des == 0.2 and c._push_off_amplitude() == 0.31
    assert c.machine.config.eps_tau_n == pytest.approx(
        scheduled_threshold(sm.eps_tau_n, sm.eps_tau_n_taper, 0.2), rel=1e-15)
    msg.takeoff_angle_des, msg.push_off_amplitude = [], []
    node.on_target(msg)
    assert c.target.alpha_des is None and c._push_off_amplitude() == cfg.stance.theta_hat
    assert c.machine.config.eps_tau_n == pytest.approx(scheduled_threshold(
        sm.eps_tau_n, sm.eps_tau_n_taper, cfg.foot_placement.takeoff_angle_des), rel=1e-15)


def test_stance_node_waits_for_the_target_of_each_hop(ctx, monkeypatch):
    """Per-leg rule (hopper; common_plan off): target_timeout > 0: the first state waits for
    the drop plan, the state after a takeoff (new hop index) waits for the target stamped with
    the takeoff; a second leg's takeoff of the same hop does not wait; a missing target is
    given up after target_timeout (wall).
    """
    import dataclasses
    from modal_jump.core.control import Phase, PhaseEvent
    from modal_jump.nodes import stance_control_node as scn
    from modal_jump.nodes.robot_setup import TakeoffPlanRule
    wall = {'t': 100.0}
    monkeypatch.setattr(scn.time, 'monotonic', lambda: wall['t'])
    node = _make(ctx, scn.StanceControlNode, target_timeout=1.0)
    node.plan_rule = TakeoffPlanRule(node.setup.legs, common=False)
    cap = _Capture(node)
    real_step = node.control.step
    takeoffs = {5: ('fore', 3), 8: ('fore', 4), 10: ('hind', 4), 12: ('fore', 5)}  # k: leg, hop

    def step(t, meas):
        cmds = real_step(t, meas)
        k = int(round(t * 1e3))
        if k in takeoffs:
            leg, hop = takeoffs[k]
            ev = PhaseEvent(t=t, hop_index=hop, previous=Phase.PUSH_OFF, phase=Phase.FLIGHT,
                            event='takeoff', modal_force=0.0, normal_force=0.0)
            cmds = dict(cmds)
            cmds[leg] = dataclasses.replace(cmds[leg], events=(ev,))
        return cmds
    node.control.step = step
    ms = 1_000_000
    _state(node, 1)
    assert cap.cmds == [] and node.counts['target_waits'] == 1     # waits for the drop plan
    node.on_target(_target(node, 0, 0))
    assert [s for s, _ in cap.cmds] == [1 * ms]
    for k in range(2, 7):
        _state(node, k)
    # takeoff in step 5 (hop 3): state 6 waits for the target stamped 5 ms, hop 3
    assert [s for s, _ in cap.cmds] == [k * ms for k in range(1, 6)]
    node.on_target(_target(node, 5 * ms, 2))          # another hop: not it
    node.on_target(_target(node, 4 * ms, 3))          # another stamp: not it
    assert cap.cmds[-1][0] == 5 * ms
    node.on_target(_target(node, 5 * ms, 3))
    assert cap.cmds[-1][0] == 6 * ms
    for k in (7, 8):
        _state(node, k)
    n8 = len(cap.cmds)                                # takeoff in 8 (hop 4)
    node.on_target(_target(node, 8 * ms, 4))          # its target before state 9 is in:
    assert len(cap.cmds) == n8                        # state 8 is not answered again
    _state(node, 9)
    assert cap.cmds[-1][0] == 9 * ms                  # 9 answered at once
    for k in (10, 11):
        _state(node, k)                               # hind takeoff of hop 4: no new plan
    assert [s for s, _ in cap.cmds][-2:] == [10 * ms, 11 * ms]
    for k in (12, 13):
        _state(node, k)
    assert cap.cmds[-1][0] == 12 * ms                 # takeoff in 12 (hop 5): 13 waits
    wall['t'] += 0.999
    node._check_target_wait()
    assert cap.cmds[-1][0] == 12 * ms and node.counts['target_timeouts'] == 0
    wall['t'] += 0.002
    node._check_target_wait()                         # gave up: previous target, counted
    assert cap.cmds[-1][0] == 13 * ms and node.counts['target_timeouts'] == 1
    assert [s for s, _ in cap.cmds] == [k * ms for k in range(1, 14)]
    assert node.counts['target_waits'] == 3            # drop plan, hop 3, hop 5
    _assert_commands_ok(node, cap.cmds)


def test_stance_node_common_plan_waits_after_the_last_takeoff_only(ctx, monkeypatch):
    """common_plan (quadruped default): the first foot's takeoff does not wait; the state after
    the last foot's takeoff waits for the target stamped with that takeoff (same rule as the
    mode-matching node, robot_setup.TakeoffPlanRule).
    """
    import dataclasses
    from modal_jump.core.control import Phase, PhaseEvent
    from modal_jump.nodes import stance_control_node as scn
    monkeypatch.setattr(scn.time, 'monotonic', lambda: 100.0)
    node = _make(ctx, scn.StanceControlNode, target_timeout=1.0)
    assert node.plan_rule.common
    cap = _Capture(node)
    real_step = node.control.step
    F, S, P = Phase.FLIGHT, Phase.STANCE, Phase.PUSH_OFF
    events = {2: [('fore', F, S, 'touchdown', 0), ('hind', F, S, 'touchdown', 0)],
              5: [('fore', P, F, 'takeoff', 1)], 7: [('hind', P, F, 'takeoff', 1)]}

    def step(t, meas):
        cmds = dict(real_step(t, meas))
        for leg, prev, ph, name, hop in events.get(int(round(t * 1e3)), ()):
            ev = PhaseEvent(t=t, hop_index=hop, previous=prev, phase=ph, event=name,
                            modal_force=0.0, normal_force=0.0)
            cmds[leg] = dataclasses.replace(cmds[leg], events=(ev,))
        return cmds
    node.control.step = step
    node.on_target(_target(node, 0, 0))               # the drop plan
    ms = 1_000_000
    for k in range(1, 9):
        _state(node, k)
    assert [s for s, _ in cap.cmds] == [k * ms for k in range(1, 8)]   # 8 waits, 6 did not
    node.on_target(_target(node, 5 * ms, 1))          # stamp of the first takeoff: not it
    assert cap.cmds[-1][0] == 7 * ms
    node.on_target(_target(node, 7 * ms, 1))
    assert cap.cmds[-1][0] == 8 * ms
    assert node.counts['target_waits'] == 1 and node.counts['target_timeouts'] == 0
    # forward-gait ramp: one common takeoff -> y_des = 1/ramp_hops of the gains file's
    # (the first foot's takeoff at 5 ms did not count)
    s = node.setup
    frac = 1.0 / s.control.quadruped.ramp_hops
    assert node.control.common_takeoffs == 1
    for leg in s.legs:
        np.testing.assert_allclose(node.control.leg_controllers[leg].config.stance.y_des,
                                   frac * s.control.stance.y_des, rtol=1e-15, atol=0)


def test_ramp_fraction_and_stance_ramp_saturate():
    from modal_jump.nodes.robot_setup import RobotControl, load_setup, ramp_fraction, ramp_hops
    assert [ramp_fraction(n, 4) for n in (0, 1, 3, 4, 9)] == [0.0, 0.25, 0.75, 1.0, 1.0]
    assert ramp_fraction(0, 0) == 1.0                      # no ramp: the file's values
    assert ramp_hops(load_setup('hopper')) == 0.0
    s = load_setup('quadruped')
    rc = RobotControl(s)
    y_end = s.control.stance.y_des
    assert y_end > 0 and ramp_hops(s) > 0
    assert {c.config.stance.y_des for c in rc.leg_controllers.values()} == {0.0}
    for n in range(1, int(ramp_hops(s)) + 3):
        rc.advance_ramp()
        want = min(1.0, n / ramp_hops(s)) * y_end
        for c in rc.leg_controllers.values():
            np.testing.assert_allclose(c.config.stance.y_des, want, rtol=1e-15, atol=0)


def test_control_config_bare_name_is_a_packaged_file(tmp_path, monkeypatch):
    """``control_config``: a path that exists is used as given, a bare name that is not a file
    in the working directory names a packaged file, anything else reaches the loader (which
    names the missing file).
    """
    from modal_jump.core.config import ConfigError
    from modal_jump.core.package_data import config_path
    from modal_jump.nodes.robot_setup import control_file, load_setup
    monkeypatch.chdir(tmp_path)
    fine = 'quadruped_control_fine_step.yaml'
    assert control_file('quadruped', fine) == str(config_path(fine))
    assert control_file('quadruped') == str(config_path('quadruped_control.yaml'))
    assert load_setup('quadruped', '', fine).control.foot_placement.takeoff_angle_des == 0.387
    (tmp_path / fine).write_text(config_path('quadruped_control.yaml').read_text())
    assert control_file('quadruped', fine) == fine                  # the local file wins
    assert load_setup('quadruped', '', fine).control.foot_placement.takeoff_angle_des == 0.471
    assert control_file('quadruped', 'nosuch.yaml') == 'nosuch.yaml'
    with pytest.raises((ConfigError, OSError), match='nosuch.yaml'):
        load_setup('quadruped', '', 'nosuch.yaml')


def test_mode_matching_takeoff_target_ramp_quadruped_parameter_hopper(ctx):
    """Quadruped (common plan, ramp_hops): the target starts at 0 and ramps while
    takeoff_angle_des is not given; given at start-up or set at runtime (also to the value it
    has) it is the target.  Hopper: the parameter.  Exact: the planners store the value.
    """
    from rclpy.parameter import Parameter
    from modal_jump.nodes.mode_matching_node import ModeMatchingNode
    quad = _make(ctx, ModeMatchingNode)
    assert quad._ramp_hops > 0
    assert {p.desired_takeoff_angle() for p in quad.planners.values()} == {0.0}
    quad._on_config(quad.config)                  # another parameter's update keeps the ramp
    assert {p.desired_takeoff_angle() for p in quad.planners.values()} == {0.0}
    assert quad.set_parameters([Parameter('takeoff_angle_des', value=0.0)])[0].successful
    assert not quad._ramped(quad.config)          # the same value, set: the ramp is over
    assert quad.set_parameters([Parameter('takeoff_angle_des', value=0.2)])[0].successful
    assert {p.desired_takeoff_angle() for p in quad.planners.values()} == {0.2}
    given = _make(ctx, ModeMatchingNode, takeoff_angle_des=0.3)
    assert {p.desired_takeoff_angle() for p in given.planners.values()} == {0.3}
    hop = _make(ctx, ModeMatchingNode, robot='hopper', takeoff_angle_des=0.3)
    assert {p.desired_takeoff_angle() for p in hop.planners.values()} == {0.3}


def _trunk(node, k_ms, vx, vz, z=0.3):
    """A robot state of stamp ``k_ms`` with this trunk (world frame, no pitch)."""
    n = len(node.setup.joint_names)
    return _rs(node.setup.layout, k_ms, np.full(n, 0.3) * np.tile([1, -1], n // 2),
               pose=(0.0, z, 0.0), twist=(vx, vz, 0.0))


def test_mode_matching_plans_from_the_takeoff_stamp_whatever_the_arrival_order(ctx):
    """The takeoff event may arrive before the state of its stamp (other publisher): the
    plan waits for it, and equals the plan of a node that got the state first.
    """
    from modal_jump_msgs.msg import PhaseEvent
    from modal_jump.nodes.mode_matching_node import ModeMatchingNode
    from modal_jump.nodes.robot_setup import TakeoffPlanRule
    nodes = [_make(ctx, ModeMatchingNode), _make(ctx, ModeMatchingNode)]
    got = []
    for n in nodes:
        n.plan_rule = TakeoffPlanRule(n.setup.legs, common=False)     # per-leg (hopper) rule
        out = []
        n.pub_target.publish = out.append
        got.append(out)
    ev = PhaseEvent(event='takeoff', hop_index=1)
    ev.header.stamp.nanosec = 7_000_000
    vel = {k: (0.05 * k, 0.8 - 0.01 * k) for k in range(1, 10)}
    early, late = nodes
    for k in range(1, 7):
        early.on_state(_trunk(early, k, *vel[k]))
        late.on_state(_trunk(late, k, *vel[k]))
    early.on_phase_event(ev)                  # event first: pending
    assert got[0] == []
    early.on_state(_trunk(early, 7, *vel[7]))     # its state: planned now
    late.on_state(_trunk(late, 7, *vel[7]))
    late.on_phase_event(ev)                   # state first
    for n in nodes:
        n.on_state(_trunk(n, 8, *vel[8]))
    assert len(got[0]) == len(got[1]) == 1
    a, b = got[0][0], got[1][0]
    assert a.header.stamp.nanosec == b.header.stamp.nanosec == 7_000_000
    assert a.hop_index == b.hop_index == 1
    assert list(a.joint_positions) == list(b.joint_positions)
    assert a.takeoff_velocity_angle == b.takeoff_velocity_angle
    assert math.isclose(a.takeoff_velocity_angle, math.atan2(*vel[7]), abs_tol=1e-12)
    assert early.counts['inexact_plans'] == late.counts['inexact_plans'] == 0


def test_takeoff_plan_rule_common_waits_for_the_last_foot_per_leg_for_a_new_hop():
    from modal_jump.core.control import Phase
    from modal_jump.nodes.robot_setup import TakeoffPlanRule, load_setup, uses_common_plan
    F, S = int(Phase.FLIGHT), int(Phase.STANCE)
    common = TakeoffPlanRule(('fore', 'hind'), common=True)
    per_leg = TakeoffPlanRule(('fore', 'hind'), common=False)
    seq = [('fore', 'touchdown', S, 0), ('hind', 'touchdown', S, 0),
           ('fore', 'takeoff', F, 1), ('hind', 'takeoff', F, 1),     # hop 1: last = hind
           ('hind', 'touchdown', S, 1), ('fore', 'touchdown', S, 1),
           ('hind', 'takeoff', F, 2), ('fore', 'takeoff', F, 2)]     # hop 2: last = fore
    assert [common.feed(*e) for e in seq] == [None] * 3 + [1] + [None] * 3 + [2]
    assert [per_leg.feed(*e) for e in seq] == [None] * 2 + [1] + [None] * 3 + [2, None]
    # a lone leg never waits for another one
    assert not TakeoffPlanRule(('leg',), common=True).common
    assert uses_common_plan(load_setup('quadruped'))      # config/quadruped_control.yaml
    assert not uses_common_plan(load_setup('hopper'))


def _leg_event(leg, event, phase, hop, k_ms):
    from modal_jump_msgs.msg import PhaseEvent
    ev = PhaseEvent(event=event, hop_index=hop, phase=int(phase))
    ev.leg = leg
    ev.header.stamp.sec, ev.header.stamp.nanosec = divmod(k_ms * 1_000_000, 10**9)
    return ev


def test_mode_matching_common_plan_once_per_hop_from_the_last_takeoff(ctx):
    """Quadruped, common_plan: no target at the first foot's takeoff; at the last one, one
    target for both legs from the trunk-centre velocity and the mean hip height at that stamp
    with one beta — equal to independent planners driven by hand (same beta law).
    """
    from modal_jump.core.control import FootPlacementPlanner, Phase
    from modal_jump.core.leg_state import hip_state, planar_trunk_state
    from modal_jump.nodes.mode_matching_node import ModeMatchingNode
    node = _make(ctx, ModeMatchingNode)          # takeoff_angle_des not given: the ramp
    assert node.plan_rule.common
    out = []
    node.pub_target.publish = out.append
    s = node.setup
    ref = {leg: FootPlacementPlanner(s.models[leg], s.control.foot_placement) for leg in s.legs}
    for p in ref.values():
        p.set_desired_takeoff_angle(0.0)
        p.initial_plan(0.0)          # as the node (drop plan): matching starts from the same q
    beta = 0.0
    F, S = Phase.FLIGHT, Phase.STANCE
    a_end, n_ramp = s.control.foot_placement.takeoff_angle_des, s.control.quadruped.ramp_hops
    for hop, (k1, k2, vx) in enumerate([(10, 12, 0.05), (30, 33, -0.08)], start=1):
        for p in ref.values():      # ramp: plan k uses (k - 1) / ramp_hops of the file's target
            p.set_desired_takeoff_angle(min(1.0, (hop - 1) / n_ramp) * a_end)
        for k in range(k1 - 3, k2 + 2):
            node.on_state(_trunk(node, k, vx + 1e-3 * k, 0.6 - 1e-3 * k, z=0.25 + 1e-4 * k))
        for leg in s.legs:
            node.on_phase_event(_leg_event(leg, 'touchdown', S, hop - 1, k1 - 5))
        node.on_phase_event(_leg_event('hind', 'takeoff', F, hop, k1))
        assert len(out) == hop - 1                      # first foot left: no plan yet
        node.on_phase_event(_leg_event('fore', 'takeoff', F, hop, k2))
        assert len(out) == hop
        msg = out[-1]
        assert msg.header.stamp.nanosec == k2 * 1_000_000 and msg.hop_index == hop
        # independent: trunk state of stamp k2 -> hips -> centre velocity, mean hip height
        pose, twist = planar_trunk_state((0.0, 0.25 + 1e-4 * k2), (0.0, 0.0, 0.0, 1.0),
                                         (vx + 1e-3 * k2, 0.6 - 1e-3 * k2), 0.0)
        hips = [hip_state(pose, twist, s.hip_offsets[leg]) for leg in s.legs]
        v = 0.5 * (np.asarray(hips[0][1]) + np.asarray(hips[1][1]))
        z = 0.5 * (hips[0][0] + hips[1][0]) - s.foot_radius
        for leg in s.legs:          # one step of the law (the integral) ...
            ref[leg].beta = beta
            ref[leg].on_takeoff(k2 * 1e-3, v, hop, takeoff_height=z)
        beta = ref[s.legs[0]].beta
        # ... and the flight planned with its PI form (quadruped.k_alpha_p)
        err = math.atan2(*v) - ref[s.legs[0]].desired_takeoff_angle(v)
        b_max = s.control.foot_placement.beta_max
        b_plan = min(max(beta - s.control.quadruped.k_alpha_p * err, -b_max), b_max)
        q = []
        for leg in s.legs:
            ref[leg].beta = b_plan
            q.extend(ref[leg].on_takeoff(k2 * 1e-3, v, hop, takeoff_height=z,
                                         update_beta=False).q_td)
            ref[leg].beta = beta
        np.testing.assert_allclose(msg.joint_positions, q, rtol=0, atol=1e-12)  # same iteration
        np.testing.assert_allclose(msg.angle_of_attack, b_plan, rtol=0, atol=1e-15)
        assert math.isclose(msg.takeoff_velocity_angle, math.atan2(*v), abs_tol=1e-12)
        # the plan's (ramped) target travels with it; no apex law in this file: no amplitude
        np.testing.assert_allclose(msg.takeoff_angle_des, [ref[s.legs[0]].desired_takeoff_angle(v)],
                                   rtol=0, atol=1e-15)
        assert len(msg.push_off_amplitude) == 0
        assert {p.beta for p in node.planners.values()} == {beta}
    assert beta != 0.0                                   # the law stepped (alpha_TO != 0)
    assert node.counts['inexact_plans'] == 0


def test_mode_matching_adds_the_hop_feedback_beta(ctx):
    """Quadruped, common plan past ``quadruped.feedback_hops``: the node adds the beta share
    of ``HopFeedback`` — zero at the first such takeoff (it starts the running mean), then
    ``u0 + u1`` on the fore leg's angle of attack with ``u0 = k_vx_beta dvx`` and ``u1 =
    k_rate_beta d(rate)`` (no pitch) against the same node without it; the law's integral is
    the same in both.
    """
    from modal_jump.core.control import Phase
    from modal_jump.nodes.mode_matching_node import ModeMatchingNode
    nodes = [_make(ctx, ModeMatchingNode), _make(ctx, ModeMatchingNode)]
    q = nodes[0].setup.control.quadruped
    assert q.feedback_hops > 0 and nodes[0].setup.legs[0] == 'fore'
    nodes[1]._hop_feedback = None
    got = []
    for n in nodes:
        n._common_plans = int(q.feedback_hops)
        out = []
        n.pub_target.publish = out.append
        got.append(out)
    F, S = Phase.FLIGHT, Phase.STANCE
    states = [(0.27, 0.6, -0.7), (0.29, 0.58, -0.55)]
    for hop, (vx, vz, rate) in enumerate(states, start=1):
        k = 20 * hop
        for n in nodes:
            lay = n.setup.layout
            m = len(n.setup.joint_names)
            n.on_state(_rs(lay, k, np.full(m, 0.3) * np.tile([1, -1], m // 2),
                           pose=(0.0, 0.25, 0.0), twist=(vx, vz, rate)))
            for leg in n.setup.legs:
                n.on_phase_event(_leg_event(leg, 'touchdown', S, hop - 1, k - 5))
            n.on_phase_event(_leg_event('hind', 'takeoff', F, hop, k))
            n.on_phase_event(_leg_event('fore', 'takeoff', F, hop, k))
    (a1, a2), (b1, b2) = got
    assert a1.angle_of_attack == b1.angle_of_attack            # first state: the mean
    lim = q.beta_feedback_limit
    u0 = min(max(q.k_vx_beta * (states[1][0] - states[0][0]), -lim), lim)
    u1 = min(max(q.k_rate_beta * (states[1][2] - states[0][2]), -lim), lim)
    assert abs(u0 + u1) > 1e-3
    assert a2.angle_of_attack - b2.angle_of_attack == pytest.approx(u0 + u1, abs=1e-12)
    assert nodes[0]._common_beta == pytest.approx(nodes[1]._common_beta, abs=1e-15)


def test_common_plan_rejects_bad_input_by_name():
    from modal_jump.core.control import FootPlacementPlanner
    from modal_jump.core.control.common_plan import common_plan
    from modal_jump.nodes.robot_setup import load_setup
    s = load_setup('quadruped')
    pl = {leg: FootPlacementPlanner(s.models[leg], s.control.foot_placement) for leg in s.legs}
    with pytest.raises(ValueError, match='planners'):
        common_plan({}, 0.0, (0.0, 0.5), 0.2, 1)
    with pytest.raises(ValueError, match='beta'):
        common_plan(pl, 0.0, (0.0, 0.5), 0.2, 1, beta=float('nan'))
    with pytest.raises(ValueError, match='velocity'):
        common_plan(pl, 0.0, (0.0, 0.5, 1.0), 0.2, 1)
    with pytest.raises(ValueError, match='t:'):
        common_plan(pl, float('inf'), (0.0, 0.5), 0.2, 1)


def test_start_gates_count_every_subscriber_and_bad_specs_name_the_entry():
    from modal_jump.cli import demo_system as ds
    from modal_jump.nodes.params import ParameterError
    from modal_jump.nodes.startup import parse_start_when
    assert parse_start_when('') == {}
    assert parse_start_when('/a:2, b/c:0, ~/d:1') == {'/a': 2, 'b/c': 0, '~/d': 1}
    for bad in (':1', '/a', '/a:x', '/a:-1'):
        with pytest.raises(ParameterError, match='start_when'):
            parse_start_when(bad)
    names = [n for n, _, _ in ds.PROCESSES]
    g = ds.start_gates(names, ds.MONITOR_SUBSCRIPTIONS)
    spec = {k: parse_start_when(v[v.index('-p') + 1].split(':=', 1)[1]) for k, v in g.items()}
    # /phase_events: mode matching, efficiency, recorder + the demo monitor
    assert spec['stance_control_node'] == {'phase_events': 4, 'motor_commands': 2}
    # /joint_states: the three nodes and the recorder; /clock: stance node, recorder, monitor
    assert spec['sim_bridge_node'] == {'joint_states': 4, '/clock': 3}
    assert spec['mode_matching_node'] == {'mode_state': 1, 'touchdown_target': 2}
    assert 'start_delay:=0.3' in g['stance_control_node']


def test_start_gate_counts_own_publishers_then_waits_the_delay(ctx, monkeypatch):
    """StartGate: closed until every listed publisher has its count, then ``delay`` of wall
    time more (monotonic clock, driven here), then open for good; unknown topics refused.
    """
    import rclpy
    from std_msgs.msg import Empty
    from modal_jump.nodes import startup
    from modal_jump.nodes.params import ParameterError
    node = rclpy.create_node('gate_test', context=ctx)
    ctx.test_nodes.append(node)
    pub = node.create_publisher(Empty, '/gated', 10)
    with pytest.raises(ParameterError, match="'/other' is not published"):
        startup.StartGate(node, '/other:1', {'/gated': pub})
    assert startup.StartGate(node, '', {'/gated': pub}).is_open
    counts = {'n': 0}
    monkeypatch.setattr(pub, 'get_subscription_count', lambda: counts['n'])
    now = {'t': 100.0}
    monkeypatch.setattr(startup.time, 'monotonic', lambda: now['t'])
    gate = startup.StartGate(node, '/gated:2', {'/gated': pub}, delay=0.3)
    counts['n'] = 1
    assert not gate.poll()
    counts['n'] = 2
    assert not gate.poll()                 # counts met at t = 100.0: the delay starts
    now['t'] = 100.29
    assert not gate.poll()
    now['t'] = 100.31
    assert gate.poll() and gate.is_open
    counts['n'] = 0
    assert gate.poll()                     # stays open when subscribers leave
    only_delay = startup.StartGate(node, '', {}, delay=0.5)
    assert not only_delay.is_open and not only_delay.poll()
    now['t'] = 100.82                      # 0.51 s after its first poll
    assert only_delay.poll()
    # names resolve in the node's namespace: relative, private and absolute spellings of one
    # publisher are the same entry; a topic of another namespace is not this node's
    spaced = rclpy.create_node('gate_test', namespace='/robot7', context=ctx)
    ctx.test_nodes.append(spaced)
    pubs = {'gated': spaced.create_publisher(Empty, 'gated', 10),
            '~/own': spaced.create_publisher(Empty, '~/own', 10)}
    assert pubs['gated'].topic_name == '/robot7/gated'
    for spec in ('gated:0', '/robot7/gated:0', '~/own:0', '/robot7/gate_test/own:0'):
        assert startup.StartGate(spaced, spec, pubs).poll(), spec
    with pytest.raises(ParameterError, match="'/gated' is not published"):
        startup.StartGate(spaced, '/gated:1', pubs)
    with pytest.raises(ParameterError, match='not a valid topic name'):
        startup.StartGate(spaced, '9x:1', pubs)


def test_drained_subscriptions_take_everything_in_order_and_count_overflows(ctx):
    """DrainedSubscriptions: every waiting message is taken (as bytes, in publish order per
    topic, round robin over topics); a batch that fills the QoS depth counts an overflow.
    """
    import time
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from modal_jump.nodes.drain import DrainedSubscriptions
    pub_node = rclpy.create_node('drain_test_pub', context=ctx)
    sub_node = rclpy.create_node('drain_test_sub', context=ctx)
    ctx.test_nodes.extend([pub_node, sub_node])
    qos = QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE)
    got = {'/a': [], '/b': []}
    inputs = DrainedSubscriptions(sub_node, 1.0)      # timer never fires within the test
    assert inputs.batched
    inputs.add(JointState, '/a', qos, got['/a'].append)
    inputs.add(JointState, '/b', qos, got['/b'].append)
    enc = wire.JointStateEncoder(['x'])
    pubs = {t: pub_node.create_publisher(JointState, t, qos) for t in got}
    from rclpy.duration import Duration

    def publish(n):
        for k in range(n):
            for p in pubs.values():
                p.publish(enc.encode(k, [float(k)]))
        for p in pubs.values():         # reliable: in the reader's queue once acknowledged
            assert p.wait_for_all_acked(Duration(seconds=5))

    # discovery handshake (both sides matched): warm-up messages until each topic got one
    end = time.monotonic() + 10
    while not all(got.values()):
        assert time.monotonic() < end, 'no discovery'
        if all(p.get_subscription_count() for p in pubs.values()):
            publish(1)
        inputs.drain()
        time.sleep(0.02)
    for t in got:
        got[t].clear()
    inputs.taken = 0

    def drain_all(expect):
        total, end = 0, time.monotonic() + 5
        while total < expect and time.monotonic() < end:
            total += inputs.drain()
            time.sleep(0.01)
        return total
    publish(10)
    assert drain_all(20) == 20
    for t in got:
        assert [wire.decode_joint_state(b).position[0] for b in got[t]] == list(range(10))
    assert inputs.overflows == 0 and inputs.taken == 20
    for t in got:
        got[t].clear()
    publish(50)                                    # more than the depth of 20 per topic
    n = inputs.drain()
    assert n == 40 and inputs.overflows == 2        # the 20 newest of each, both full
    assert [wire.decode_joint_state(b).position[0] for b in got['/a']] == list(range(30, 50))
    inputs.destroy()


# --------------------------------------------------------------------------- robot state layout
@pytest.mark.parametrize('robot', ['quadruped', 'hopper'])
def test_state_layout_base_joints_are_the_urdf_planar_joints(robot):
    """``BASE_JOINTS``: the non-fixed joints of the URDF's planar base, in URDF order."""
    import xml.etree.ElementTree as ET
    from modal_jump.core.package_data import urdf_path
    from modal_jump.nodes.robot_setup import BASE_JOINTS, load_setup
    root = ET.parse(urdf_path(f'{robot}.urdf')).getroot()
    base = [j.get('name') for j in root.iter('joint')
            if j.get('name').startswith('base_') and j.get('type') != 'fixed']
    assert list(BASE_JOINTS[robot]) == base
    layout = load_setup(robot).layout
    links = list(load_setup(robot).joint_names)
    assert list(layout.names) == links + [n + '_motor' for n in links] + base


def test_robot_state_reader_splits_by_name_with_a_range_per_joint():
    from modal_jump.nodes.inputs import RobotStateReader
    from modal_jump.nodes.robot_setup import state_layout
    lay = state_layout('hopper', ['leg_thigh', 'leg_pulley'])
    r = RobotStateReader(lay, max_abs_position=1.0, max_abs_trunk_speed=5.0)
    order = [5, 2, 0, 4, 1, 3]                           # any order, by name
    s = r.read(_rs(lay, 3, [0.5, -0.5], [1.0, 2.0], [3.0, 4.0], [0.6, -0.4], [5.0, 6.0],
                   pose=(12.0, 0.4, 0.0), twist=(1.5, -2.0, 0.0), order=order))
    assert s.stamp_ns == 3_000_000
    np.testing.assert_array_equal(s.q, [0.5, -0.5])
    np.testing.assert_array_equal(s.dq, [1.0, 2.0])
    np.testing.assert_array_equal(s.tau, [3.0, 4.0])
    np.testing.assert_array_equal(s.theta, [0.6, -0.4])
    np.testing.assert_array_equal(s.dtheta, [5.0, 6.0])
    # x = 12 m is beyond the joints' 1 rad but within the trunk's range; no pitch joint: 0
    np.testing.assert_array_equal(s.pose, [12.0, 0.4, 0.0])
    np.testing.assert_array_equal(s.twist, [1.5, -2.0, 0.0])
    assert r.read(_rs(lay, 4, [0.5, -0.5], twist=(5.5, 0.0, 0.0))) is None   # trunk speed
    assert r.read(_rs(lay, 4, [1.5, -0.5])) is None                          # joint range
    assert dict(r.rejections) == {'range': 2} and r.accepted == 1


def test_demo_substeps_is_validated_before_anything_starts(tmp_path):
    """``run_demo(substeps=)`` (``--substeps``) outside [0, 100] or not an integer is refused
    before a run folder or a process exists.
    """
    from modal_jump.cli.demo_system import main, run_demo
    for bad in (-1, 101, 2.5, True):
        with pytest.raises(ValueError, match='substeps'):
            run_demo(1.0, runs_dir=str(tmp_path), substeps=bad)
    assert not any(tmp_path.iterdir())
    with pytest.raises(SystemExit) as e:
        main(['--substeps', '-1', '--runs-dir', str(tmp_path)])
    assert e.value.code == 2 and not any(tmp_path.iterdir())


def test_demo_speed_over_whole_hops_and_after_the_ramp():
    """The demo's speeds are the trunk x between two takeoffs over their time: a trunk at
    0.1 m/s for 10 s, then 0.3 m/s, gives 0.1 over takeoffs in the first part, 0.3 after the
    switch and the time-weighted mean across it; fewer than two takeoffs give nan.
    """
    from modal_jump.cli import demo_system as ds
    t = np.arange(0.0, 20.0 + 1e-9, 0.001)
    x = np.where(t < 10.0, 0.1 * t, 1.0 + 0.3 * (t - 10.0))
    takeoffs = [0.5 * k for k in range(1, 40)]          # 0.5 .. 19.5 s
    assert ds._mean_speed(t, x, takeoffs[:19]) == pytest.approx(0.1, abs=1e-9)   # .. 9.5 s
    assert ds._mean_speed(t, x, takeoffs[20:]) == pytest.approx(0.3, abs=1e-9)   # 10.5 s ..
    assert ds._mean_speed(t, x, takeoffs) == pytest.approx((0.1 * 9.5 + 0.3 * 9.5) / 19.0,
                                                           abs=1e-9)
    assert math.isnan(ds._mean_speed(t, x, takeoffs[:1]))
