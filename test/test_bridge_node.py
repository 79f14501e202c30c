"""sim_bridge_node over ROS 2: lockstep protocol, message contents, command rejection.

Each test has its own ``rclpy.Context`` and ROS domain id; bridge and a probe node share one
``SingleThreadedExecutor``.  Waits are condition loops with a deadline, never fixed sleeps.
"""
import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('modal_jump_msgs.msg')
pytest.importorskip('pybullet')

import ros_domains  # noqa: E402

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from modal_jump_msgs.msg import ContactState  # noqa: E402
from modal_jump.nodes.qos import COMMAND_QOS  # noqa: E402
from modal_jump.nodes.stamps import ns_to_stamp, stamp_to_ns  # noqa: E402
from sim_bridge.bridge_node import (SimBridgeNode, parse_motor_command,  # noqa: E402
                                    CommandError)
from sim_bridge.sim import BridgeSim, load_robot_params  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.sim]

DEADLINE = 20.0          # [s] wall bound of every wait (never reached when things work)
DT_NS = 1_000_000


def _domain_id() -> int:
    # One id of the module's block per test process.
    ids = ros_domains.block(__name__)
    return ids[os.getpid() % len(ids)]


class Probe:
    """Test node: records bridge output, publishes motor commands."""

    def __init__(self, context):
        self.node = rclpy.create_node('bridge_probe', context=context)
        self.joints, self.motors, self.odom, self.clock = [], [], [], []
        self.contacts, self.diag = [], []
        n = self.node
        n.create_subscription(JointState, '/joint_states', self.joints.append,
                              qos_profile_sensor_data)
        n.create_subscription(JointState, '/motor_states', self.motors.append,
                              qos_profile_sensor_data)
        n.create_subscription(Odometry, '/odom', self.odom.append, qos_profile_sensor_data)
        n.create_subscription(Clock, '/clock', self.clock.append, 10)
        n.create_subscription(ContactState, '/ground_truth/contacts', self.contacts.append,
                              qos_profile_sensor_data)
        n.create_subscription(DiagnosticArray, '/diagnostics', self.diag.append, 10)
        self.pub = n.create_publisher(JointState, '/motor_commands', COMMAND_QOS)

    def command(self, names, positions, stamp_ns):
        msg = JointState(name=list(names), position=[float(p) for p in positions])
        msg.header.stamp = ns_to_stamp(stamp_ns)
        self.pub.publish(msg)


@pytest.fixture
def ros():
    os.environ['ROS_DOMAIN_ID'] = str(_domain_id())
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=_domain_id())
    executor = SingleThreadedExecutor(context=context)
    nodes = []

    def make_bridge(**params):
        # The probe commands (the bridge's one command source here) and steps the motors
        # beyond the controller's box and rate (the simulation's own limits are under test).
        params = {'command_source': 'bridge_probe', 'control_limits': False, **params}
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        bridge = SimBridgeNode(context=context, parameter_overrides=overrides)
        nodes.append(bridge)
        executor.add_node(bridge)
        return bridge

    probe = Probe(context)
    nodes.append(probe.node)
    executor.add_node(probe.node)

    def spin_until(cond, what):
        end = time.monotonic() + DEADLINE
        while not cond():
            if time.monotonic() > end:
                raise AssertionError(f'timed out waiting for {what}')
            executor.spin_once(timeout_sec=0.01)

    yield make_bridge, probe, spin_until, executor
    for n in nodes:
        executor.remove_node(n)
        n.destroy_node()
    executor.shutdown()
    rclpy.try_shutdown(context=context)


def _stamps(msgs):
    return [stamp_to_ns(m.header.stamp) for m in msgs]


def test_lockstep_advances_exactly_one_step_per_command(ros):
    make_bridge, probe, spin_until, executor = ros
    # clock_period 0: /clock at every step, so /clock == state stamp can be checked per step;
    # tools_rate 1 kHz: /motor_states, /odom and contacts at every step too
    bridge = make_bridge(robot='quadruped', lockstep=True, drop_height=0.02, clock_period=0.0,
                         tools_rate=1000.0)
    names = bridge.names
    assert names == ('fore_thigh', 'fore_pulley', 'hind_thigh', 'hind_pulley')
    # the probe may join after the first publish: the watchdog re-publishes state 0
    bridge.set_parameters([Parameter('command_timeout', value=0.02)])
    spin_until(lambda: probe.joints and probe.motors and probe.odom and probe.contacts
               and probe.pub.get_subscription_count() >= 1, 'state 0 and matched command')
    bridge.set_parameters([Parameter('command_timeout', value=5.0)])
    assert set(_stamps(probe.joints)) == {0}

    # reference: the same simulation without ROS
    # robot_config empty: the node loaded the package's robot_quadruped.yaml, as this does
    ref = BridgeSim('quadruped', load_robot_params('quadruped'), dt=1e-3, seed=0)
    ref_state = ref.reset(ref.drop_state(0.02))
    rng = np.random.default_rng(1)
    theta0 = np.array(probe.motors[-1].position)
    for k in range(25):
        cmd = theta0 + rng.normal(0.0, 0.1, 4)
        order = rng.permutation(4)                     # by name, any order
        n_before = len(probe.joints)
        probe.command([names[i] for i in order], cmd[order], k * DT_NS)
        spin_until(lambda: any(s == (k + 1) * DT_NS for s in _stamps(probe.joints)),
                   f'state {k + 1}')
        ref_state = ref.step(cmd)
        # exactly one step per command (a late re-publish of state k may still arrive)
        assert [t for t in _stamps(probe.joints[n_before:]) if t > k * DT_NS] == \
            [(k + 1) * DT_NS]
        assert bridge.counters['steps'] == k + 1
    ref.close()
    # no command answers state 25: a bounded spin shows no further step
    for _ in range(30):
        executor.spin_once(timeout_sec=0.005)
    assert max(_stamps(probe.joints)) == 25 * DT_NS
    assert bridge.counters['steps'] == 25 and bridge.counters['commands_rejected'] == 0

    # contents equal the direct simulation bit for bit (names, order, units): one message
    # with links, motors (<joint>_motor) and the URDF's planar base joints
    js, ms = probe.joints[-1], probe.motors[-1]
    motors = [n + '_motor' for n in names]
    assert list(js.name) == list(names) + motors + ['base_x', 'base_z', 'base_pitch']
    assert list(ms.name) == list(names)
    np.testing.assert_array_equal(js.position[:4], ref_state.q)        # [rad] paper q1, q2
    np.testing.assert_array_equal(js.velocity[:4], ref_state.dq)       # [rad/s]
    np.testing.assert_array_equal(js.effort[:4], ref_state.tau)        # [Nm] spring torque
    np.testing.assert_array_equal(js.position[4:8], ref_state.theta)   # [rad] motors
    np.testing.assert_array_equal(js.velocity[4:8], ref_state.dtheta)  # [rad/s]
    np.testing.assert_array_equal(js.effort[4:8], ref_state.tau)       # the drives' load
    np.testing.assert_array_equal(js.position[8:], ref_state.base_pose)   # x, z [m], pitch
    np.testing.assert_array_equal(js.velocity[8:], ref_state.base_twist)  # world frame
    np.testing.assert_array_equal(js.effort[8:], 0.0)                    # unactuated
    np.testing.assert_array_equal(ms.position, ref_state.theta)
    np.testing.assert_array_equal(ms.velocity, ref_state.dtheta)
    spin_until(lambda: _stamps(probe.odom)[-1] == 25 * DT_NS and
               stamp_to_ns(probe.clock[-1].clock) == 25 * DT_NS, 'odom/clock 25')
    odom = probe.odom[-1]
    assert (odom.header.frame_id, odom.child_frame_id) == ('odom', 'trunk')
    assert odom.pose.pose.position.x == ref_state.base_pose[0]
    assert odom.pose.pose.position.z == ref_state.base_pose[1]
    o = odom.pose.pose.orientation
    assert math.isclose(o.x**2 + o.y**2 + o.z**2 + o.w**2, 1.0, rel_tol=1e-12)
    assert math.isclose(2 * math.atan2(o.y, o.w), ref_state.base_pose[2], abs_tol=1e-12)
    contacts = probe.contacts[-1]
    assert list(contacts.foot_names) == ['fore_foot', 'hind_foot']
    assert len(contacts.in_contact) == 2 and len(contacts.normal_force) == 2


def test_bad_commands_are_rejected_and_counted(ros):
    make_bridge, probe, spin_until, executor = ros
    bridge = make_bridge(robot='hopper', lockstep=True, command_timeout=0.05)
    names = list(bridge.names)
    spin_until(lambda: probe.joints and probe.pub.get_subscription_count() >= 1, 'state 0')
    good = [0.4, -0.5]
    bad = [
        (names, [0.1], 0, 'size'),                                  # mis-sized
        (['leg_thigh', 'leg_knee'], good, 0, 'unknown_name'),
        (['leg_thigh'], [0.1], 0, 'missing_name'),
        (['leg_thigh', 'leg_thigh'], good, 0, 'duplicate_name'),
        (names, [math.nan, 0.0], 0, 'non_finite'),
        (names, [0.0, math.inf], 0, 'non_finite'),
        (names, good, 5 * DT_NS, 'future_stamp'),
    ]
    for n, p, stamp, _ in bad:
        probe.command(n, p, stamp)
    spin_until(lambda: bridge.counters['commands_rejected'] == len(bad), 'rejections')
    assert bridge.counters['steps'] == 0
    expected = {}
    for *_, reason in bad:
        expected[reason] = expected.get(reason, 0) + 1
    assert bridge.rejections == expected
    # a good one (reversed order) steps, and a late duplicate of it is stale
    probe.command(names[::-1], good[::-1], 0)
    spin_until(lambda: bridge.counters['steps'] == 1, 'step 1')
    np.testing.assert_array_equal(bridge.sim.state.theta_des, good)
    probe.command(names, good, 0)
    spin_until(lambda: bridge.rejections.get('stale_stamp') == 1, 'stale rejection')
    assert bridge.counters['duplicate_answers'] == 1     # expected: counted, not an error
    # out of limits: clamped, counted, not rejected
    probe.command(names, [100.0, -100.0], DT_NS)
    spin_until(lambda: bridge.counters['steps'] == 2, 'step 2')
    np.testing.assert_array_equal(bridge.sim.state.theta_des,
                                  [bridge.sim.theta_upper[0], bridge.sim.theta_lower[1]])
    assert bridge.counters['commands_clamped'] == 1
    # the watchdog re-publishes the state while waiting; diagnostics carry the counters
    spin_until(lambda: bridge.counters['republished'] >= 1, 'republish')
    bridge.diagnostics.publish()
    spin_until(lambda: probe.diag, 'diagnostics')
    values = {kv.key: kv.value for kv in probe.diag[-1].status[0].values}
    assert values['commands_rejected'] == str(len(bad) + 1)
    assert values['rejected.non_finite'] == '2'
    assert values['commands_clamped'] == '1'


def test_start_gate_holds_state_zero_until_the_subscribers_are_matched(ros):
    """``start_when``: no state before ``/joint_states`` has 3 subscriptions (the probe has
    one); state 0 once two more subscribe.  Diagnostics are stamped with wall time
    (diagnostics.py) and give the simulated time as ``sim_time``.
    """
    from rclpy.parameter import Parameter as P
    make_bridge, probe, spin_until, executor = ros
    bridge = make_bridge(robot='hopper', start_when='/joint_states:3', diagnostics_period=0.05)
    bridge.set_parameters([P('command_timeout', value=0.02)])
    spin_until(lambda: probe.diag and bridge.pub_joints.get_subscription_count() >= 1,
               'diagnostics and the probe matched')
    for _ in range(20):
        executor.spin_once(timeout_sec=0.01)
    assert not probe.joints and not bridge.gate.is_open
    values = {kv.key: kv.value for kv in probe.diag[-1].status[0].values}
    assert values['sim_time'] == '0.000000'                         # sim time of state 0
    # wall stamp: published during this test, well within its 60 s
    assert abs(stamp_to_ns(probe.diag[-1].header.stamp) * 1e-9 - time.time()) < 60.0
    late = [probe.node.create_subscription(JointState, '/joint_states', lambda m: None,
                                           qos_profile_sensor_data) for _ in range(2)]
    spin_until(lambda: probe.joints, 'state 0 after the gate opened')
    assert bridge.gate.is_open and set(_stamps(probe.joints)) == {0}
    for sub in late:
        probe.node.destroy_subscription(sub)


def test_free_running_steps_without_commands_and_counts_the_held_ones(ros):
    """Free-running (a hardware driver): steps on the wall clock; a tick without an answer
    to the last state holds the previous command and counts it; an answer in time counts as
    on time.  The hopper's state message has no pitch joint.
    """
    make_bridge, probe, spin_until, _ = ros
    bridge = make_bridge(robot='hopper', lockstep=False)
    spin_until(lambda: bridge.counters['steps'] >= 20 and probe.joints, '20 free steps')
    stamps = _stamps(probe.joints)
    assert stamps == sorted(stamps) and all(s % DT_NS == 0 for s in stamps)
    assert list(probe.joints[-1].name) == ['leg_thigh', 'leg_pulley', 'leg_thigh_motor',
                                           'leg_pulley_motor', 'base_x', 'base_z']
    c = bridge.counters
    assert c['held_commands'] >= 19 and c['commands_on_time'] == 0
    assert not probe.motors and not probe.odom        # tools_rate 0: off
    spin_until(lambda: probe.pub.get_subscription_count() >= 1, 'command matched')
    theta = list(probe.joints[-1].position[2:4])
    steps = c['steps']
    spin_until(lambda: c['steps'] > steps, 'one more step')
    probe.command(bridge.names, theta, bridge.stamp_ns)       # answers the current state
    spin_until(lambda: c['commands_on_time'] + c['late_commands'] >= 1, 'command accepted')
    assert c['commands_accepted'] == c['commands_on_time'] + c['late_commands'] == 1


def test_tools_topics_at_tools_rate_by_step_index(ros):
    make_bridge, probe, spin_until, _ = ros
    bridge = make_bridge(robot='hopper', lockstep=False, tools_rate=100.0)
    spin_until(lambda: len(probe.odom) >= 3 and len(probe.motors) >= 3, 'three tools states')
    assert all(t % (10 * DT_NS) == 0 for t in _stamps(probe.odom) + _stamps(probe.motors))
    assert bridge.counters['steps'] >= 20


def test_parse_motor_command_by_name():
    names = ('a_thigh', 'a_pulley')
    np.testing.assert_array_equal(
        parse_motor_command(['a_pulley', 'a_thigh'], [2.0, 1.0], [], [], names), [1.0, 2.0])
    with pytest.raises(CommandError, match='velocity'):
        parse_motor_command(list(names), [1.0, 2.0], [0.0], [], names)


def test_invalid_startup_parameters(ros):
    make_bridge, *_ = ros
    with pytest.raises(ValueError, match=r"control_period.*\[0\.0001, 0\.01\]"):
        make_bridge(control_period=0.5)
    with pytest.raises(ValueError, match="robot.*'hopper'"):
        make_bridge(robot='biped')
    with pytest.raises(ValueError, match='robot_config'):
        make_bridge(robot_config='/nonexistent.yaml')
    with pytest.raises(ValueError, match="start_when: '/motor_commands' is not published"):
        make_bridge(start_when='/motor_commands:1')
    bridge = make_bridge(robot='hopper')
    result = bridge.set_parameters([Parameter('command_timeout', value=100.0)])[0]
    assert not result.successful                     # runtime change refused, with reason
    result = bridge.set_parameters([Parameter('lockstep', value=False)])[0]
    assert not result.successful and 'read-only' in result.reason


def test_executable_exits_nonzero_naming_the_parameter():
    env = dict(os.environ, ROS_DOMAIN_ID=str(_domain_id()),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.run(
        [sys.executable, '-m', 'sim_bridge.bridge_node', '--ros-args', '-p',
         'drop_height:=-1.0'], env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert 'drop_height' in proc.stderr and '[0.0, 1.0]' in proc.stderr


@pytest.mark.fuzz
def test_fuzz_malformed_commands_never_reach_the_motors(ros, fuzz_count):
    """``fuzz_count`` random (mostly malformed) commands straight into the subscription
    callback.
    """
    make_bridge, *_ = ros
    bridge = make_bridge(robot='hopper', lockstep=True)
    rng = np.random.default_rng(7)
    names = list(bridge.names)
    pool = names + ['leg_knee', 'leg_hip', '', 'fore_thigh']
    values = [0.1, -0.3, math.nan, math.inf, -math.inf, 1e300, -50.0, 0.0]
    lower, upper = bridge.sim.theta_lower, bridge.sim.theta_upper
    n_msgs = fuzz_count
    for _ in range(n_msgs):
        n = int(rng.integers(0, 4))
        msg = JointState(name=[str(x) for x in rng.choice(pool, n)] if rng.random() < 0.5
                         else list(rng.permutation(names)))
        m = len(msg.name) + int(rng.integers(-1, 2)) * (rng.random() < 0.2)
        msg.position = [float(rng.choice(values)) if rng.random() < 0.3
                        else float(rng.uniform(-4, 4)) for _ in range(max(m, 0))]
        if rng.random() < 0.1:
            msg.velocity = [0.0] * int(rng.integers(0, 4))
        stamp = bridge.stamp_ns + int(rng.choice([-DT_NS, 0, 0, 0, DT_NS]))
        msg.header.stamp = ns_to_stamp(max(stamp, 0))
        bridge._on_command(msg)
        theta_des = bridge.sim.state.theta_des
        assert np.all(np.isfinite(theta_des))
        assert np.all(theta_des >= lower) and np.all(theta_des <= upper)
    c = bridge.counters
    assert c['commands_accepted'] + c['commands_rejected'] == n_msgs
    assert sum(bridge.rejections.values()) == c['commands_rejected']
    assert c['steps'] == c['commands_accepted'] > 0          # lockstep: one step per good one
    assert not bridge.failed


@pytest.mark.fuzz
def test_fuzz_malformed_command_bytes(ros, fuzz_count):
    """/motor_commands is subscribed raw: ``fuzz_count`` random byte strings (valid, truncated,
    corrupted, garbage) — rejected with a reason or accepted, never a bad motor command.
    """
    from rclpy.serialization import serialize_message
    from modal_jump.nodes import wire
    make_bridge, *_ = ros
    bridge = make_bridge(robot='hopper', lockstep=True)
    rng = np.random.default_rng(8)
    enc = wire.JointStateEncoder(list(bridge.names))
    lower, upper = bridge.sim.theta_lower, bridge.sim.theta_upper
    n_msgs = fuzz_count
    for _ in range(n_msgs):
        theta = rng.uniform(-4, 4, len(bridge.names)).tolist()
        b = enc.encode(bridge.stamp_ns, theta) if rng.random() < 0.5 else serialize_message(
            JointState(name=list(bridge.names), position=theta,
                       header=ns_to_stamp_header(bridge.stamp_ns)))
        r = rng.random()
        if r < 0.3:
            b = b[:int(rng.integers(0, len(b)))]
        elif r < 0.6:
            a = bytearray(b)
            a[int(rng.integers(0, len(a)))] = int(rng.integers(0, 256))
            b = bytes(a)
        elif r < 0.7:
            b = bytes(rng.integers(0, 256, int(rng.integers(0, 80)), dtype=np.uint8))
        bridge._on_command(b)
        theta_des = bridge.sim.state.theta_des
        assert np.all(np.isfinite(theta_des))
        assert np.all(theta_des >= lower) and np.all(theta_des <= upper)
    c = bridge.counters
    assert c['commands_accepted'] + c['commands_rejected'] == n_msgs
    assert bridge.rejections.get('malformed', 0) > 0 and c['commands_accepted'] > 0
    assert c['steps'] == c['commands_accepted']
    assert not bridge.failed


def ns_to_stamp_header(ns):
    from std_msgs.msg import Header
    return Header(stamp=ns_to_stamp(ns))
