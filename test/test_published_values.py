"""What the composed system publishes, checked against its meaning over a short hopping run.

The four nodes and the bridge (lockstep, quadruped) in one process on one executor, as the
system runs them (only the stance node on sim time), 3 s of simulated hopping:

* ``/phase_events``: ``normal_force_estimate`` finite and >= 0 (the ground only pushes);
  ``modal_force`` of a touchdown is ``tau_n`` (001 eq. 20) of the stance law with
  ``theta0 := q(TD)`` at the sample of the event, bounded by the spring torque of the last
  sample interval (``theta0`` is ``q`` interpolated inside it);
* ``/odom``: covariance unknown in the nav_msgs convention (element 0 = -1, the rest 0);
* ``/diagnostics``: every node's stamp on one time base, the wall clock.
"""
import math
import time

import numpy as np
import pytest

import ros_domains

pytestmark = [pytest.mark.ros, pytest.mark.sim]

SIM_SECONDS = 3.0
WALL_DEADLINE = 240.0   # [s] bound of the wait; never reached when things work
NODES = ('recorder_node', 'efficiency_node', 'mode_matching_node', 'stance_control_node',
         'sim_bridge_node')


@pytest.fixture
def run(request, tmp_path):
    """Run the system for SIM_SECONDS; returns what a probe received and the nodes."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from modal_jump_msgs.msg import PhaseEvent
    from nav_msgs.msg import Odometry
    from rclpy.parameter import Parameter
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState
    from modal_jump.nodes.efficiency_node import EfficiencyNode
    from modal_jump.nodes.mode_matching_node import ModeMatchingNode
    from modal_jump.nodes.qos import DIAGNOSTICS_QOS, PHASE_EVENTS_QOS
    from modal_jump.nodes.recorder_node import RecorderNode
    from modal_jump.nodes.stance_control_node import StanceControlNode
    from modal_jump.nodes.startup import make_executor
    from sim_bridge.bridge_node import SimBridgeNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domains.pick(__name__, request.node.nodeid))
    ex = make_executor(context=ctx)
    nodes = []

    def make(cls, **params):
        node = cls(context=ctx, parameter_overrides=[Parameter(k, value=v)
                                                     for k, v in params.items()])
        nodes.append(node)
        ex.add_node(node)
        return node

    try:
        make(RecorderNode, output=str(tmp_path / 'bag'), topics=['/phase_events'],
             diagnostics_period=0.2)
        make(EfficiencyNode, diagnostics_period=0.2)
        make(ModeMatchingNode, diagnostics_period=0.2)
        sc = make(StanceControlNode, use_sim_time=True, stale_timeout=1.0, target_timeout=5.0,
                  diagnostics_period=0.2)
        bridge = make(SimBridgeNode, robot='quadruped', lockstep=True, tools_rate=100.0,
                      diagnostics_period=0.2)
        probe = rclpy.create_node('probe', context=ctx)
        nodes.append(probe)
        ex.add_node(probe)
        got = {'events': [], 'odom': [], 'diag': [], 'states': {}, 'touchdowns': []}
        probe.create_subscription(PhaseEvent, '/phase_events', got['events'].append,
                                  PHASE_EVENTS_QOS)
        probe.create_subscription(Odometry, '/odom', got['odom'].append, 10)
        probe.create_subscription(DiagnosticArray, '/diagnostics', got['diag'].append,
                                  DIAGNOSTICS_QOS)
        # the stance node's touchdown samples: (leg, theta0 = q(TD), q of the sample)
        control = sc.control
        original = control.event_modal_force

        def spy(leg, ev, meas):
            out = original(leg, ev, meas)
            if ev.event == 'touchdown':
                c = control.leg_controllers[leg]
                got['touchdowns'].append((leg, np.array(c._theta0), np.array(meas.q),
                                          float(meas.t), out))
            return out
        control.event_modal_force = spy
        estimate = control.event_normal_force

        def spy_force(leg, ev, meas):
            out = estimate(leg, ev, meas)
            # the machine's own value where it has one (not a forced push-off)
            assert out == ev.normal_force or ev.normal_force == 0.0
            got['normal_forces'].append(out)
            return out
        control.event_normal_force = spy_force
        got['normal_forces'] = []
        # the link positions of every state, by stamp (the sample before a touchdown)
        prev = {}

        def on_state(msg):
            names = list(msg.name)
            prev[msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec] = {
                n: p for n, p in zip(names, msg.position)}
        probe.create_subscription(JointState, '/joint_states', on_state,
                                  qos_profile_sensor_data)
        got['states'] = prev
        wall0 = time.time()
        deadline = time.monotonic() + WALL_DEADLINE
        while bridge._state.t < SIM_SECONDS:
            assert time.monotonic() < deadline, f'sim time {bridge._state.t} s at wall deadline'
            assert not bridge.failed, bridge.failed
            ex.spin_once(timeout_sec=0.05)
        for n in nodes[:-1]:
            n.diagnostics.publish()
        for _ in range(200):
            ex.spin_once(timeout_sec=0.0)
        got['wall'] = (wall0, time.time())
        got['sc'] = sc
        yield got
    finally:
        ex.shutdown()
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_phase_events_odom_and_diagnostics_mean_what_they_say(run):
    from modal_jump.nodes.stamps import stamp_to_ns
    events = [e for e in run['events'] if e.event in ('touchdown', 'push_off', 'takeoff')]
    kinds = {e.event for e in events}
    assert kinds == {'touchdown', 'push_off', 'takeoff'}, kinds
    assert sum(e.event == 'takeoff' for e in events) >= 4          # >= 2 hops per leg
    # normal force: finite, never negative (the ground only pushes)
    fn = np.array([e.normal_force_estimate for e in events])
    assert np.all(np.isfinite(fn)) and np.all(fn >= 0.0)
    raw = np.array(run['normal_forces'])                # the estimates, before the clip
    np.testing.assert_array_equal(fn, np.maximum(raw, 0.0))
    assert np.any(raw < 0.0)                            # the clip is needed
    # takeoff fires when the estimate drops to takeoff_force (0.5 N) or the foot is clear
    fn_to = np.array([e.normal_force_estimate for e in events if e.event == 'takeoff'])
    assert np.all(fn_to <= 0.5 + 1e-12)

    # modal force at touchdown: the published value is the stance law's at the event sample,
    # |tau_n| = |Z tau_j(theta0, q_k)| <= |tau_j(q_{k-1}, q_k)| with |Z| = 1 and theta0 on
    # the segment from q_{k-1} to q_k (the springs' torque grows with the deflection)
    sc = run['sc']
    tds = [e for e in events if e.event == 'touchdown']
    assert len(tds) == len(run['touchdowns']) >= 2
    for msg, (leg, theta0, q, t, tau_n) in zip(tds, run['touchdowns']):
        assert msg.leg == leg and math.isclose(stamp_to_ns(msg.header.stamp) * 1e-9, t,
                                               rel_tol=0, abs_tol=1e-9)
        assert msg.modal_force == tau_n                     # the value computed, unchanged
        law = sc.control.leg_controllers[leg].law
        k = stamp_to_ns(msg.header.stamp)
        before = run['states'].get(k - 1_000_000)
        if before is None:
            continue                                        # best-effort probe missed it
        q_prev = np.array([before[f'{leg}_thigh'], before[f'{leg}_pulley']])
        bound = float(np.linalg.norm(law.spring.spring_torque(q_prev, q)))
        assert abs(msg.modal_force) <= bound * (1 + 1e-9) + 1e-12
    assert any(e.modal_force != 0.0 for e in tds)           # not a placeholder

    # /odom: unknown covariance (nav_msgs convention)
    assert run['odom']
    for m in run['odom'][:20]:
        assert list(m.pose.covariance) == [-1.0] + [0.0] * 35
        assert list(m.twist.covariance) == [-1.0] + [0.0] * 35

    # /diagnostics: every node, every stamp on the wall clock during the run (the stance node
    # runs on sim time, the bridge is the sim clock: both near 0-3 s if they used it); 1 s
    # of slack for the clock read before/after the loop
    lo, hi = run['wall']
    by_node = {}
    for arr in run['diag']:
        for st in arr.status:
            by_node.setdefault(st.name, []).append(stamp_to_ns(arr.header.stamp) * 1e-9)
    assert set(NODES) <= set(by_node), sorted(by_node)
    for name in NODES:
        stamps = np.array(by_node[name])
        assert np.all(stamps >= lo - 1.0) and np.all(stamps <= hi + 1.0), (name, stamps[:3], lo)
