"""Runtime parameters of the five nodes: each one settable at runtime takes effect, or the
set is refused with the reason; parameter types at start-up and at runtime.

Each test has its own rclpy Context and domain id; the nodes are not spun (set_parameters
runs the same callbacks as the parameter service).
"""
import math
import os
import subprocess
import sys

import pytest

import ros_domains

pytestmark = pytest.mark.ros

#: the parameters settable at runtime (not read-only), per node; every other one is
#: read-only (a start-up setting); each of these is checked to take effect below
RUNTIME = {
    'mode_matching_node': {'mode_rate', 'takeoff_angle_des', 'takeoff_set_point',
                           'forward_speed_des'},
    'stance_control_node': {'stale_timeout', 'target_timeout'},
    'efficiency_node': {'window', 'publish_rate', 'min_motor_work', 'max_gap', 'cycle_leg'},
    'recorder_node': set(),
    'sim_bridge_node': {'command_timeout'},
}


#: domain ids of the ``ros_context`` fixture (conftest); the last id of the block is the
#: subprocess test's
ROS_CONTEXT_DOMAINS = ros_domains.block(__name__)[:-1]


@pytest.fixture
def ctx(ros_context):
    return ros_context


def _make(ctx, cls, **overrides):
    return ctx.make(cls, **overrides)


def _set(node, **values):
    from rclpy.parameter import Parameter
    return node.set_parameters_atomically([Parameter(k, value=v) for k, v in values.items()])


def test_the_runtime_parameters_of_each_node_are_the_audited_ones():
    from modal_jump.nodes import (efficiency_node, mode_matching_node, recorder_node,
                                  stance_control_node)
    pytest.importorskip('pybullet')
    from sim_bridge import bridge_node
    tables = {'mode_matching_node': mode_matching_node.PARAMS,
              'stance_control_node': stance_control_node.PARAMS,
              'efficiency_node': efficiency_node.PARAMS,
              'recorder_node': recorder_node.PARAMS, 'sim_bridge_node': bridge_node.PARAMS}
    for node, params in tables.items():
        assert {p.name for p in params if not p.read_only} == RUNTIME[node], node


def test_mode_matching_set_points_take_effect_or_are_refused(ctx):
    from modal_jump.nodes.mode_matching_node import ModeMatchingNode
    node = _make(ctx, ModeMatchingNode)
    v = (0.0, 1.5)                                 # a takeoff velocity (vx, vz) [m/s]
    assert _set(node, mode_rate=50.0).successful and node.config.mode_rate == 50.0
    r = _set(node, forward_speed_des=0.5)          # 'angle' is the set point: not used
    assert not r.successful and r.reason.startswith('forward_speed_des: not used while '
                                                    "takeoff_set_point is 'angle'")
    assert node.config.forward_speed_des == 0.0
    # both at once: the speed set point, alpha = atan2(V, vz_TO) (exact: one atan2)
    assert _set(node, takeoff_set_point='speed', forward_speed_des=0.5).successful
    assert {p.desired_takeoff_angle(v) for p in node.planners.values()} == {math.atan2(0.5, 1.5)}
    r = _set(node, takeoff_angle_des=0.1)
    assert not r.successful and "takeoff_set_point is 'speed'" in r.reason
    assert _set(node, forward_speed_des=-0.25).successful
    assert {p.desired_takeoff_angle(v) for p in node.planners.values()} == {math.atan2(-0.25, 1.5)}
    # back to the angle: the quadruped's ramp until takeoff_angle_des is set, then it
    assert _set(node, takeoff_set_point='angle').successful and node._ramped(node.config)
    assert _set(node, takeoff_angle_des=0.1).successful and not node._ramped(node.config)
    assert {p.desired_takeoff_angle(v) for p in node.planners.values()} == {0.1}


def test_mode_rate_takes_effect_at_once(ctx):
    """/mode_state at 100 Hz, then mode_rate 50 Hz: one mode state per 20 ms slot from the
    next state on (slots by stamp; the old slot index must not hold back the new ones).
    """
    import numpy as np
    from sensor_msgs.msg import JointState
    from modal_jump.nodes.mode_matching_node import ModeMatchingNode
    node = _make(ctx, ModeMatchingNode, robot='hopper', event_delay=0.0)
    out = []
    node.pub_mode.publish = lambda m: out.append(m.header.stamp.nanosec // 1_000_000)
    layout = node.setup.layout

    def state(k_ms):
        pos, vel, eff = layout.message_fields(np.array([0.3, -0.3]), np.zeros(2), np.zeros(2),
                                              np.array([0.3, -0.3]), np.zeros(2),
                                              (0.0, 0.3), (0.0, 0.0))
        m = JointState(name=list(layout.names), position=pos, velocity=vel, effort=eff)
        m.header.stamp.nanosec = k_ms * 1_000_000
        node.on_state(m)
    for k in range(1, 201):
        state(k)
    assert out == [1] + list(range(10, 201, 10))       # slot 0 from its first state
    assert _set(node, mode_rate=50.0).successful
    del out[:]
    for k in range(201, 401):
        state(k)
    assert out == [201] + list(range(220, 401, 20))


def test_stance_and_efficiency_runtime_parameters_take_effect(ctx):
    from modal_jump.nodes.efficiency_node import EfficiencyNode
    from modal_jump.nodes.stance_control_node import StanceControlNode
    sc = _make(ctx, StanceControlNode)
    assert _set(sc, stale_timeout=0.3, target_timeout=2.0).successful
    assert sc.watchdog.timeout_ns == 300_000_000 and sc.config.target_timeout == 2.0
    r = _set(sc, drop_plan_timeout=1.0)            # only waited for before the first state
    assert not r.successful and 'read-only' in r.reason
    eff = _make(ctx, EfficiencyNode)
    assert _set(eff, window=0.5, publish_rate=20.0, min_motor_work=1e-3, max_gap=0.05,
                cycle_leg='hind').successful
    m = eff.meter
    assert (m.window, m.min_motor_work, m.max_gap) == (0.5, 1e-3, 0.05)
    assert eff.timer.timer_period_ns == 50_000_000 and eff.config.cycle_leg == 'hind'
    r = _set(eff, cycle_leg='elbow')               # no event would ever bound a cycle
    assert not r.successful and r.reason == ("cycle_leg: must be '' or a leg of joint_names "
                                             "['fore', 'hind'] (got 'elbow')")
    assert eff.config.cycle_leg == 'hind'


def test_bridge_command_timeout_takes_effect_in_lockstep_only(ctx):
    pytest.importorskip('pybullet')
    from sim_bridge.bridge_node import SimBridgeNode
    lock = _make(ctx, SimBridgeNode, robot='hopper')
    assert lock._timer.timer_period_ns == 5_000_000          # min(0.1, 0.01) / 2
    assert _set(lock, command_timeout=0.004).successful
    assert lock.config.command_timeout == 0.004 and lock._timer.timer_period_ns == 2_000_000
    free = _make(ctx, SimBridgeNode, robot='hopper', lockstep=False)
    r = _set(free, command_timeout=0.2)
    assert not r.successful and r.reason == ('command_timeout: not used without lockstep '
                                             '(lockstep is false)')


def test_an_integer_for_a_double_is_that_double_at_start_up_and_at_runtime(ctx):
    from rclpy.parameter import Parameter
    from modal_jump.nodes.efficiency_node import EfficiencyNode
    from modal_jump.nodes.params import ParameterError
    node = _make(ctx, EfficiencyNode, window=1)                # as -p window:=1
    p = node.get_parameter('window')
    assert p.type_ == Parameter.Type.DOUBLE and p.value == 1.0 and node.meter.window == 1.0
    assert node.set_parameters([Parameter('window', value=3)])[0].successful
    p = node.get_parameter('window')
    assert p.type_ == Parameter.Type.DOUBLE and p.value == 3.0 and node.meter.window == 3.0
    r = node.set_parameters([Parameter('window', value=700)])[0]   # then the range applies
    assert not r.successful and node.meter.window == 3.0
    with pytest.raises(ParameterError, match=r'^window: must be in \[0\.01, 600\.0\] '
                                             r'\(got 1000\)$'):
        _make(ctx, EfficiencyNode, window=1000)
    with pytest.raises(ParameterError, match=r'^max_gap: expected a double '
                                             r"\(got string 'x'\)$"):
        _make(ctx, EfficiencyNode, max_gap='x')


@pytest.mark.parametrize('arg, line', [
    ('resync_count:=3.0', 'resync_count: expected an integer (got double 3.0)'),
    ('window:=abc', "window: expected a double (got string 'abc')"),
    ('cycle_leg:=1', 'cycle_leg: expected a string (got integer 1)'),
    ('joint_names:=[1,2]', 'joint_names: expected a string array (got [1, 2])'),
])
def test_a_wrong_type_at_start_up_exits_2_with_one_line(arg, line):
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domains.block(__name__)[-1]))
    r = subprocess.run([sys.executable, '-m', 'modal_jump.nodes.efficiency_node', '--ros-args',
                        '-p', arg], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.splitlines() == [f'invalid parameter: {line}']
