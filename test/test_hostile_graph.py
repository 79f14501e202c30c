"""A hostile graph: messages from another publisher on the nodes' topics (forged stamps,
a restarted source, out-of-limit targets, foreign phase events) are rejected and counted,
and the real stream keeps being answered.

The ROS tests run the stance node and separate publisher nodes (the "bridge" and the
attacker) in one executor of their own Context and ROS_DOMAIN_ID (its block in ros_domains.py).
"""
import math
import time

import numpy as np
import pytest

import ros_domains

from modal_jump.nodes import wire

pytestmark = pytest.mark.ros

DEADLINE = 10.0   # [s] wall, per awaited condition (discovery on a loaded machine)


#: domain ids of the ``ros_graph`` fixture (conftest)
ROS_GRAPH_DOMAINS = ros_domains.block(__name__)


@pytest.fixture
def ros(ros_graph):
    return ros_graph


def _state_msg(layout, stamp_ns, q, theta=None):
    from sensor_msgs.msg import JointState
    n = len(layout.links)
    q = np.asarray(q, float)
    theta = q if theta is None else np.asarray(theta, float)
    pos, vel, eff = layout.message_fields(q, np.zeros(n), np.zeros(n), theta, np.zeros(n),
                                          (0.0, 0.3, 0.0), (0.0, 0.0, 0.0))
    m = JointState(name=list(layout.names), position=[float(x) for x in pos],
                   velocity=[float(x) for x in vel], effort=[float(x) for x in eff])
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(stamp_ns), 10**9)
    return m


def _capture_commands(node):
    cmds = []
    node.pub_cmd.publish = lambda b: cmds.append(
        (wire.decode_joint_state(b).stamp_ns, list(wire.decode_joint_state(b).position)))
    node.pub_array.publish = lambda m: None
    return cmds


# --------------------------------------------------------------------------- stamp window
def test_stamp_window_rejects_out_of_window_and_resyncs_a_consistent_source():
    from modal_jump.nodes.inputs import StampWindow
    ms = 1_000_000
    wall = {'ns': 0}
    w = StampWindow(40 * ms, resync_count=3, quiet_ns=250 * ms, wall_ns=lambda: wall['ns'])
    assert w.check(1 * ms) is None and w.check(2 * ms) is None
    assert w.check(2 * ms) is None                          # lockstep re-publication
    assert w.check(2 * ms + 50 * ms) == 'stamp_ahead'       # forged +50 ms
    assert w.check((2**31 - 1) * 10**9) == 'stamp_ahead'    # forged 2^31 s
    assert w.check(3 * ms) is None                          # the real stream continues
    assert w.check(1 * ms) == 'stamp'                       # backwards
    assert w.check(4 * ms) is None and w.resyncs == 0
    # Another publisher's consistent stream, 100 messages to each re-publication of the
    # waiting lockstep bridge (every 100 ms): never re-synced while the real one flows.
    for rep in range(5):
        for k in range(100):
            wall['ns'] += ms
            assert w.check(10**9 + (100 * rep + k) * ms) == 'stamp_ahead'
        assert w.check(4 * ms) is None
    assert w.resyncs == 0
    # A restarted source (time back to 0, re-published while nobody answers): re-synced
    # once the old stream is quiet for quiet_ns.
    for _ in range(4):                  # three consistent ones, but not quiet for 250 ms yet
        wall['ns'] += 50 * ms
        assert w.check(0) == 'stamp'
    wall['ns'] += 50 * ms
    assert w.check(0) == 'resync'
    assert w.resyncs == 1 and w.last_ns == 0 and w.check(1 * ms) is None
    for bad in ({'max_step_ns': 0}, {'resync_count': 1}, {'quiet_ns': -1}):
        with pytest.raises(ValueError):
            StampWindow(**{'max_step_ns': 10, **bad})


def test_stance_node_keeps_answering_after_a_forged_future_stamp_and_a_bridge_restart(ros):
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState
    from modal_jump.nodes.qos import STATE_PUB_QOS
    from modal_jump.nodes.stance_control_node import StanceControlNode
    ctx, add, spin_until = ros
    node = add(StanceControlNode(context=ctx, parameter_overrides=[
        Parameter('stale_timeout', value=10.0), Parameter('resync_quiet', value=0.1)]))
    cmds = _capture_commands(node)
    bridge = add(Node('fake_bridge', context=ctx))
    attacker = add(Node('attacker', context=ctx))
    pub = bridge.create_publisher(JointState, '/joint_states', STATE_PUB_QOS)
    bad = attacker.create_publisher(JointState, '/joint_states', STATE_PUB_QOS)
    spin_until(lambda: pub.get_subscription_count() >= 1 and bad.get_subscription_count() >= 1,
               'discovery')
    layout = node.setup.layout
    q = np.tile([0.3, -0.3], len(node.setup.legs))
    ms = 1_000_000

    def real(stamp_ns):
        n = len(cmds)
        pub.publish(_state_msg(layout, stamp_ns, q))
        spin_until(lambda: len(cmds) > n, f'answer to {stamp_ns} ns')
        assert cmds[-1][0] == stamp_ns

    for k in range(1, 6):
        real(k * ms)
    # One future-stamped state from another publisher: rejected, counted ...
    for i, stamp in enumerate((5 * ms + 50 * ms, (2**31 - 1) * 10**9), 1):   # int32 sec max
        bad.publish(_state_msg(layout, stamp, q))
        spin_until(lambda: node.reader.rejections['stamp_ahead'] == i, 'the forged state')
    # ... and the real states are answered on.
    for k in range(6, 16):
        real(k * ms)
    assert all(s <= 15 * ms for s, _ in cmds)
    # The attacker alone cannot re-sync the reader while the bridge is on the graph ...
    for _ in range(5):
        seen = node.reader.rejected
        bad.publish(_state_msg(layout, 0, q))
        spin_until(lambda: node.reader.rejected > seen, 'the flooded state')
        end = time.monotonic() + 0.05
        spin_until(lambda: time.monotonic() > end, 'the flood period')
    assert node.reader.reader.window.refused_resyncs >= 1 and node.counts['source_resyncs'] == 0
    # ... a restarted bridge (a new publisher, time back to 0) can: state 0 re-published every
    # 50 ms while unanswered (bounded), answered once the reader re-synced.
    bridge.destroy_publisher(pub)
    pub = add(Node('fake_bridge', context=ctx)).create_publisher(
        JointState, '/joint_states', STATE_PUB_QOS)
    spin_until(lambda: pub.get_subscription_count() >= 1, 'discovery of the new bridge')
    n = len(cmds)
    for _ in range(100):
        seen = node.reader.rejected + len(cmds)     # each state: rejected or answered
        pub.publish(_state_msg(layout, 0, q))
        spin_until(lambda: node.reader.rejected + len(cmds) > seen, 'the restarted state')
        if len(cmds) > n:
            break
        end = time.monotonic() + 0.05
        spin_until(lambda: time.monotonic() > end, 'the re-publication period')
    assert len(cmds) == n + 1 and cmds[-1][0] == 0
    assert node.reader.rejections['stamp'] >= node.config.resync_count - 1
    assert node.counts['source_restarts'] == 1 and node.reader.reader.window.resyncs == 1
    for k in range(1, 6):
        real(k * ms)
    assert all(np.all(np.isfinite(th)) for _, th in cmds)


# --------------------------------------------------------------------------- targets
def _target(names, q, stamp_ns=0, hop=0, **angles):
    from modal_jump_msgs.msg import TouchdownTarget
    t = TouchdownTarget(joint_names=list(names), joint_positions=[float(x) for x in q],
                        hop_index=int(hop), converged=True)
    for k, v in angles.items():
        setattr(t, k, float(v))
    t.header.stamp.sec, t.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    return t


def test_stance_node_rejects_targets_outside_the_motor_box_or_not_finite(ros):
    from modal_jump.nodes.stance_control_node import StanceControlNode
    ctx, add, _ = ros
    node = add(StanceControlNode(context=ctx))
    names = list(node.setup.joint_names)
    lim = node.setup.control.limits
    good = [0.3, -0.3] * (len(names) // 2)
    node.on_target(_target(names, good))
    assert node.counts['rejected_targets'] == 0
    ctrl = node.control.leg_controllers
    kept = {leg: c.target.q_td.copy() for leg, c in ctrl.items()}
    bad = {'range': [[10.0] + good[1:], [-10.0] + good[1:],
                     good[:-1] + [float(lim.upper[1]) + 1e-6],
                     good[:-1] + [float(lim.lower[1]) - 1e-6]],
           'non_finite': [[math.nan] + good[1:], good[:-1] + [math.inf]]}
    for msgs in bad.values():
        for q in msgs:
            node.on_target(_target(names, q, hop=1))
    node.on_target(_target(names, good, hop=1, angle_of_attack=math.nan))
    # the optional target angle and push-off amplitude: finite, within their bounds, <= 1 value
    th_max = node.setup.control.foot_placement.theta_hat_max
    for field, values in (('takeoff_angle_des', [math.nan]), ('takeoff_angle_des', [1.6]),
                          ('push_off_amplitude', [-math.inf]),
                          ('push_off_amplitude', [th_max + 1e-9]),
                          ('push_off_amplitude', [0.1, 0.1])):
        t = _target(names, good, hop=1)
        setattr(t, field, values)
        node.on_target(t)
    for leg, q in kept.items():                      # the last good target is kept
        np.testing.assert_array_equal(ctrl[leg].target.q_td, q)
        assert ctrl[leg].target.hop_index == 0
    assert node.counts['rejected_targets'] == 12
    assert dict(node.target_rejections) == {'range': 6, 'non_finite': 5, 'malformed': 1}
    level, _, values = node._status()
    assert values['rejected_target.range'] == 6 and values['rejected_target.non_finite'] == 5
    # The box edge itself is a valid target, and so are the bounds of the optional fields.
    t = _target(names, [float(lim.upper[0]), float(lim.lower[1])] * (len(names) // 2), hop=2)
    t.takeoff_angle_des, t.push_off_amplitude = [-math.pi / 2], [th_max]
    node.on_target(t)
    assert node.counts['rejected_targets'] == 12
    assert all(c.target.hop_index == 2 for c in ctrl.values())


# --------------------------------------------------------------------------- rate limit
def test_commands_rate_limited_from_the_measured_motors_at_start_restart_and_hold(ros):
    from rclpy.parameter import Parameter
    from modal_jump.nodes.stance_control_node import StanceControlNode
    ctx, add, _ = ros
    node = add(StanceControlNode(context=ctx, parameter_overrides=[
        Parameter('resync_quiet', value=0.0)]))
    cmds = _capture_commands(node)
    clock = {'ns': 0}
    node._now_ns = lambda: clock['ns']
    layout, lim = node.setup.layout, node.setup.control.limits
    n_legs = len(node.setup.legs)
    rate = np.tile(lim.max_rate, n_legs)
    q = np.tile([0.3, -0.3], n_legs)
    # the motors stand away from the controller's first command (its flight posture)
    theta0 = np.clip(q + np.tile([0.5, -0.5], n_legs), np.tile(lim.lower, n_legs),
                     np.tile(lim.upper, n_legs))
    ms = 1_000_000

    def feed(stamp_ns, theta):
        clock['ns'] = max(clock['ns'], stamp_ns)
        node.on_state(_state_msg(layout, stamp_ns, q, theta))

    for k in range(1, 30):
        feed(k * ms, theta0)
    np.testing.assert_allclose(cmds[0][1], theta0, rtol=0, atol=1e-12)   # no jump at start
    assert not np.allclose(cmds[-1][1], theta0)      # ... and moves on from there
    # a stale trip (hold) and resume
    clock['ns'] += 50 * ms
    node.check_stale()
    assert node.safe_hold
    for k in range(30, 60):
        feed(k * ms, theta0)
    # the bridge restarts (time back to 0) with its motors somewhere else
    theta1 = np.tile(lim.safe_posture, n_legs)
    n_before = len(cmds)
    for _ in range(node.config.resync_count):
        feed(0, theta1)
    assert len(cmds) == n_before + 1 and node.counts['source_restarts'] == 1
    np.testing.assert_allclose(cmds[-1][1], theta1, rtol=0, atol=1e-12)
    for k in range(1, 30):
        feed(k * ms, theta1)
    # every published step within max_rate over its stamp interval (restart: a new series)
    series = [cmds[:n_before], cmds[n_before:]]
    for seq in series:
        for (t0, a), (t1, b) in zip(seq, seq[1:]):
            dt = max(t1 - t0, 0) * 1e-9
            assert np.all(np.abs(np.subtract(b, a)) <= rate * dt + 1e-12), (t0, t1)


# --------------------------------------------------------------------------- phase events
def _event(event, hop, k_ms, leg='leg', prev=0, phase=0):
    from modal_jump_msgs.msg import PhaseEvent
    ev = PhaseEvent(event=event, hop_index=int(hop), previous_phase=int(prev),
                    phase=int(phase))
    ev.leg = leg
    ev.header.stamp.sec, ev.header.stamp.nanosec = divmod(k_ms * 1_000_000, 10**9)
    return ev


def test_phase_event_filter_source_and_order():
    from modal_jump.nodes.inputs import PhaseEventFilter
    graph = {'/phase_events': ['stance_control_node']}
    f = PhaseEventFilter(lambda t: graph[t])
    assert f.accept(_event('touchdown', 1, 10)) and f.accept(_event('takeoff', 1, 50))
    assert not f.accept(_event('takeoff', 1, 60))                 # the same hop again
    assert not f.accept(_event('touchdown', 0, 70))               # an older hop
    assert f.accept(_event('touchdown', 2, 80))
    assert not f.accept(_event('touchdown', 3, 79))               # stamp went back
    assert f.accept(_event('safe_hold', 0, 80, leg=''))           # whole-robot event
    graph['/phase_events'] = ['stance_control_node', 'attacker']
    assert not f.accept(_event('touchdown', 3, 90))               # cannot be attributed
    graph['/phase_events'] = ['stance_control_node']
    assert f.accept(_event('touchdown', 3, 90))
    assert f.accept(_event('touchdown', 0, 5)) and f.restarts == 1  # a restarted stance node
    assert dict(f.rejections) == {'repeat': 1, 'order': 2, 'foreign_source': 1}
    assert f.accepted == 6
    assert not f.accept(object()) and f.rejections['malformed'] == 1


def test_foreign_phase_events_drive_neither_planner_nor_efficiency(ros):
    from modal_jump_msgs.msg import PhaseEvent
    from rclpy.node import Node
    from modal_jump.nodes.efficiency_node import EfficiencyNode
    from modal_jump.nodes.mode_matching_node import ModeMatchingNode
    from modal_jump.nodes.qos import PHASE_EVENTS_QOS
    from rclpy.parameter import Parameter
    ctx, add, spin_until = ros
    mm = add(ModeMatchingNode(context=ctx, parameter_overrides=[
        Parameter('robot', value='hopper')]))
    mm.pub_target.publish = lambda m: None
    eff = add(EfficiencyNode(context=ctx, parameter_overrides=[
        Parameter('joint_names', value=['leg_thigh', 'leg_pulley'])]))
    stance = add(Node('stance_control_node', context=ctx))
    attacker = add(Node('attacker', context=ctx))
    stance.create_publisher(PhaseEvent, '/phase_events', PHASE_EVENTS_QOS)
    bad = attacker.create_publisher(PhaseEvent, '/phase_events', PHASE_EVENTS_QOS)

    def publishers():
        return sorted(i.node_name for i in mm.get_publishers_info_by_topic('/phase_events'))

    spin_until(lambda: publishers() == ['attacker', 'stance_control_node'], 'discovery')
    for k in range(1, 21):          # fake takeoffs and touchdowns while the attacker is on
        mm.on_phase_event(_event('takeoff', k, 10 * k))
        eff.on_phase_event(_event('touchdown', k, 10 * k + 5))
    assert mm._pending is None and mm.counts['plans'] == 1        # the drop plan only
    assert eff._boundaries == [] and eff.meter.cycles_completed == 0
    assert mm.events.rejections['foreign_source'] == 20 and mm.events.accepted == 0
    assert eff.events.rejections['foreign_source'] == 20
    assert mm.counts['rejected_events'] == 20 and eff.event_rejections == 20
    _, _, values = mm._status()
    assert values['rejected_event.foreign_source'] == 20
    attacker.destroy_publisher(bad)
    spin_until(lambda: publishers() == ['stance_control_node'], 'the attacker gone')
    mm.on_phase_event(_event('takeoff', 1, 300))
    assert mm.events.accepted == 1 and mm._pending == (300_000_000, 1)
    eff.on_phase_event(_event('touchdown', 1, 305))
    assert eff.events.accepted == 1 and eff._boundaries == [305_000_000]


# --------------------------------------------------------------------------- wall watchdog
def test_stance_watchdog_and_diagnostics_run_on_wall_time_while_sim_time_stands(ros):
    """A stalled bridge stops simulated time: the stale watchdog (wall time) still trips and
    /diagnostics keep coming; a state the node itself withholds (waiting for the drop
    target) is not stale input.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState
    from modal_jump.nodes.qos import DIAGNOSTICS_QOS, STATE_PUB_QOS
    from modal_jump.nodes.stance_control_node import StanceControlNode
    ctx, add, spin_until = ros
    node = add(StanceControlNode(context=ctx, parameter_overrides=[
        Parameter('use_sim_time', value=True), Parameter('stale_timeout', value=0.05),
        Parameter('diagnostics_period', value=0.05)]))
    cmds = _capture_commands(node)
    events = []
    node.pub_events.publish = lambda m: events.append(m.event)
    bridge = add(Node('fake_bridge', context=ctx))
    pub = bridge.create_publisher(JointState, '/joint_states', STATE_PUB_QOS)
    diags = []
    bridge.create_subscription(DiagnosticArray, '/diagnostics',
                               lambda m: diags.append(m), DIAGNOSTICS_QOS)
    spin_until(lambda: pub.get_subscription_count() >= 1, 'discovery')
    layout, q = node.setup.layout, np.tile([0.3, -0.3], len(node.setup.legs))
    for k in range(1, 6):
        n = len(cmds)
        t0 = time.monotonic()               # the watchdog is fed after this, on reception
        pub.publish(_state_msg(layout, k * 1_000_000, q))
        spin_until(lambda: len(cmds) > n, 'answer')
    assert node.get_clock().now().nanoseconds == 0          # no /clock: sim time stands
    d0 = len(diags)
    spin_until(lambda: node.safe_hold, 'the stale trip on wall time')
    assert time.monotonic() - t0 >= 0.05 and events == ['safe_hold']
    assert node.counts['stale_trips'] == 1
    spin_until(lambda: len(diags) >= d0 + 3, 'diagnostics while sim time stands')
    n = len(cmds)
    pub.publish(_state_msg(layout, 6_000_000, q))
    spin_until(lambda: len(cmds) > n, 'answer after the stall')
    assert not node.safe_hold and events == ['safe_hold', 'resume']
    # The node withholds its answer (waits for a drop target that never comes): not stale.
    waiting = add(StanceControlNode(context=ctx, parameter_overrides=[
        Parameter('stale_timeout', value=0.02), Parameter('target_timeout', value=1.0),
        Parameter('drop_plan_timeout', value=0.3)]))
    wcmds = _capture_commands(waiting)
    waiting.on_state(_state_msg(layout, 1_000_000, q))
    assert wcmds == []
    spin_until(lambda: len(wcmds) == 1, 'the answer after the drop-plan timeout')
    assert waiting.counts['stale_trips'] == 0 and not waiting.safe_hold
    assert waiting.counts['target_timeouts'] == 1


# --------------------------------------------------------------------------- bridge commands
def _command(names, pos, stamp_ns):
    from sensor_msgs.msg import JointState
    m = JointState(name=list(names), position=[float(x) for x in pos])
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(stamp_ns), 10**9)
    return m


def test_bridge_takes_commands_from_one_source_inside_the_controller_limits(ros):
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState
    from modal_jump.nodes.qos import COMMAND_QOS
    from sim_bridge.bridge_node import SimBridgeNode
    ctx, add, spin_until = ros
    bridge = add(SimBridgeNode(context=ctx, parameter_overrides=[
        Parameter('robot', value='hopper'), Parameter('command_timeout', value=0.05)]))
    names = list(bridge.names)
    stance = add(Node('stance_control_node', context=ctx))
    attacker = add(Node('attacker', context=ctx))
    pub = stance.create_publisher(JointState, '/motor_commands', COMMAND_QOS)
    bad = attacker.create_publisher(JointState, '/motor_commands', COMMAND_QOS)
    spin_until(lambda: pub.get_subscription_count() >= 1 and bad.get_subscription_count() >= 1
               and bridge.count_publishers('/motor_commands') == 2, 'discovery')
    theta0 = bridge.sim.state.theta.copy()
    # While another node publishes on /motor_commands nothing is applied: the loop holds.
    for _ in range(5):
        bad.publish(_command(names, [0.0, 0.0], 0))
    pub.publish(_command(names, theta0, 0))
    c = bridge.counters
    spin_until(lambda: c['commands_accepted'] + c['commands_rejected'] >= 6, 'the commands')
    assert c['steps'] == 0 and c['commands_accepted'] == 0
    assert bridge.rejections == {'foreign_source': 6}
    lim = bridge.command_limits
    attacker.destroy_publisher(bad)
    spin_until(lambda: bridge.count_publishers('/motor_commands') == 1, 'the attacker gone')
    dt = 1_000_000
    pub.publish(_command(names, theta0, 0))
    spin_until(lambda: bridge.counters['steps'] == 1, 'step 1')
    np.testing.assert_array_equal(bridge.sim.state.theta_des, theta0)
    # 10 rad: clamped to the controller's box and to its rate limit over one period.
    pub.publish(_command(names, [10.0, -10.0], dt))
    spin_until(lambda: bridge.counters['steps'] == 2, 'step 2')
    want = np.clip(theta0 + np.array([1.0, -1.0]) * lim.max_rate * 1e-3 * (1 + 1e-9),
                   lim.lower, lim.upper)
    np.testing.assert_allclose(bridge.sim.state.theta_des, want, rtol=0, atol=1e-15)
    assert np.all(bridge.sim.state.theta_des <= lim.upper)
    assert np.all(bridge.sim.state.theta_des >= lim.lower)
    assert bridge.counters['commands_limited'] == 1
    _, _, values = bridge._status()
    assert values['rejected.foreign_source'] == 6 and values['commands_limited'] == 1


def test_free_running_bridge_watchdog_moves_to_the_safe_posture_without_commands(ros):
    from rclpy.parameter import Parameter
    from sim_bridge.bridge_node import SimBridgeNode
    ctx, add, spin_until = ros
    bridge = add(SimBridgeNode(context=ctx, parameter_overrides=[
        Parameter('robot', value='hopper'), Parameter('lockstep', value=False),
        Parameter('command_watchdog', value=0.05)]))
    lim = bridge.command_limits
    t0 = time.monotonic()
    start = bridge.sim.state.theta_des.copy()
    spin_until(lambda: bridge.counters['watchdog_ticks'] >= 20, 'the watchdog hold')
    assert time.monotonic() - t0 >= 0.05 and bridge.counters['watchdog_trips'] == 1
    bridge._stop.set()
    bridge._driver.join(timeout=5.0)
    ticks = bridge.counters['watchdog_ticks']
    now = bridge.sim.state.theta_des
    # toward the safe posture, never faster than the rate limit
    assert np.all(np.abs(now - lim.safe_posture) <= np.abs(start - lim.safe_posture) + 1e-12)
    assert np.all(np.abs(now - start) <= lim.max_rate * 1e-3 * ticks + 1e-12)
    assert not np.array_equal(now, start) or np.array_equal(start, lim.safe_posture)


def test_every_state_reader_survives_a_future_stamp_and_a_restarted_source(ros):
    """Efficiency and mode matching read the same stream with the same window: a forged
    future state is rejected, the real ones go on, a restarted source re-syncs.
    """
    from rclpy.parameter import Parameter
    from modal_jump.nodes.efficiency_node import EfficiencyNode
    from modal_jump.nodes.mode_matching_node import ModeMatchingNode
    ctx, add, _ = ros
    quiet = [Parameter('resync_quiet', value=0.0)]
    eff = add(EfficiencyNode(context=ctx, parameter_overrides=quiet))
    mm = add(ModeMatchingNode(context=ctx, parameter_overrides=quiet))
    mm.pub_mode.publish = mm.pub_target.publish = lambda m: None
    layout = mm.setup.layout
    q = np.tile([0.3, -0.3], len(mm.setup.legs))
    ms = 1_000_000
    feed = [(k * ms) for k in range(1, 6)] + [5 * ms + 50 * ms] + [k * ms for k in range(6, 11)]
    for stamp in feed:
        msg = _state_msg(layout, stamp, q)
        eff.on_state(msg)
        mm.on_state(msg)
    for node in (eff, mm):
        assert node.reader.accepted == 10 and dict(node.reader.rejections) == {'stamp_ahead': 1}
    assert eff._last_ns == 10 * ms and next(reversed(mm._trunk)) == 10 * ms
    for stamp in (0, 0, 0, ms, 2 * ms):        # the bridge restarted: time back to 0
        msg = _state_msg(layout, stamp, q)
        eff.on_state(msg)
        mm.on_state(msg)
    assert eff.source_restarts == 1 and mm.counts['source_restarts'] == 1
    assert eff._last_ns == 2 * ms and list(mm._trunk) == [0, ms, 2 * ms]
