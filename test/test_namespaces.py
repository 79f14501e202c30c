"""Two systems in one ROS domain, under ``/robot1`` and ``/robot2``: each hops on its own topics
and nothing crosses.

``/robot1`` runs composed (``python -m modal_jump.cli.run --composed --namespace /robot1``),
``/robot2`` one process per node (``-r __ns:=/robot2 -r /clock:=/robot2/clock`` on each); both
started by ``demo_system.start_processes`` as ``modal-jump run --namespace`` starts them.  The
two robots are told apart by their drop height (0.05 m and 0.08 m), so a state of one robot on
the other's topic would show up as a second state for one stamp.
"""
import time

import numpy as np
import pytest

import ros_domains

pytestmark = [pytest.mark.ros, pytest.mark.sim, pytest.mark.slow]

DOMAIN, DOMAIN_PROBE = ros_domains.block(__name__)
ROBOTS = {'/robot1': {'composed': True, 'drop': 0.05},
          '/robot2': {'composed': False, 'drop': 0.08}}
SIM_TIME = 2.5          # [s] simulated, each system
WALL_LIMIT = 120.0      # [s] for both to get there


class Observer:
    """One node of the root namespace in its own context: the phase events and the clock of
    each namespace, the un-namespaced state and command topics, ``/diagnostics``.
    """

    def __init__(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from modal_jump_msgs.msg import PhaseEvent
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState

        from modal_jump.nodes.qos import (DIAGNOSTICS_QOS, PHASE_EVENTS_QOS, STATE_SUB_QOS)
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=DOMAIN)
        self.node = rclpy.create_node('namespace_observer', context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.sim_time = {ns: 0.0 for ns in ROBOTS}
        self.events = {ns: [] for ns in ROBOTS}
        self.root = {'/joint_states': 0, '/motor_commands': 0, '/clock': 0}
        self.diag_names = set()
        for ns in ROBOTS:
            self.node.create_subscription(Clock, f'{ns}/clock',
                                          lambda m, ns=ns: self._clock(ns, m), STATE_SUB_QOS)
            self.node.create_subscription(PhaseEvent, f'{ns}/phase_events',
                                          self.events[ns].append, PHASE_EVENTS_QOS)
        for topic, msg_type in (('/joint_states', JointState), ('/motor_commands', JointState),
                                ('/clock', Clock)):
            self.node.create_subscription(msg_type, topic, lambda m, t=topic: self._root(t),
                                          STATE_SUB_QOS)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._diag,
                                      DIAGNOSTICS_QOS)

    def _clock(self, ns, msg):
        self.sim_time[ns] = msg.clock.sec + 1e-9 * msg.clock.nanosec

    def _root(self, topic):
        self.root[topic] += 1

    def _diag(self, msg):
        self.diag_names.update(st.name for st in msg.status)

    def publishers(self, topic):
        """``[(node namespace, node name)]`` of the publishers of ``topic``."""
        return sorted((i.node_namespace, i.node_name)
                      for i in self.node.get_publishers_info_by_topic(topic))

    @staticmethod
    def named(pubs):
        """Publishers found and each with its node's name: the graph knows an endpoint
        before the participant's node names arrive (``_NODE_NAME_UNKNOWN_`` until then).
        """
        return bool(pubs) and all(not name.startswith('_NODE_NAME_UNKNOWN') for _, name in pubs)

    def close(self):
        import rclpy
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def _states(bag, topic):
    """``{stamp [ns]: {payload}}`` of the JointState messages of ``topic`` in ``bag``."""
    from modal_jump.nodes.recording import read_messages
    out = {}
    for m in read_messages(bag, [topic]):
        h = m.message.header.stamp
        out.setdefault(h.sec * 1_000_000_000 + h.nanosec, set()).add(
            (tuple(m.message.name), tuple(m.message.position)))
    return out


def test_two_namespaced_systems_hop_side_by_side_without_cross_talk(tmp_path):
    from modal_jump.cli import demo_system
    from modal_jump.nodes import system
    from modal_jump.nodes.recording import DEFAULT_TOPICS, bag_summary, in_namespace

    env = demo_system.demo_env(DOMAIN)
    obs = Observer()
    procs = {}
    t0 = time.monotonic()
    try:
        for ns, robot in ROBOTS.items():
            run_dir = tmp_path / ns.strip('/')
            run_dir.mkdir()
            procs[ns] = demo_system.start_processes(
                run_dir, env, run_dir / 'bag', composed=robot['composed'], namespace=ns,
                extra={'sim_bridge_node': ('-p', f'drop_height:={robot["drop"]}')},
                extra_subscriptions=system.MONITOR_SUBSCRIPTIONS)
        graph = {}
        table = [in_namespace(t, ns) for ns in ROBOTS for t in DEFAULT_TOPICS
                 if t != '/diagnostics']
        while min(obs.sim_time.values()) < SIM_TIME:
            assert time.monotonic() - t0 < WALL_LIMIT, (obs.sim_time, 'wall-clock limit')
            dead = [(ns, name) for ns, ps in procs.items() for name, p, _ in ps
                    if p.poll() is not None]
            assert not dead, f'process ended early: {dead}'
            obs.ex.spin_once(timeout_sec=0.1)
            if (min(obs.sim_time.values()) > 0.5
                    and not all(obs.named(graph.get(t)) for t in table)):
                # every topic of the table in each namespace: its publishers are that
                # system's nodes; the root names have none.  Read again until the observer
                # has discovered a publisher of every topic (discovery lags on a loaded
                # machine) and named; the last reading is checked.
                graph = {t: obs.publishers(t) for t in table}
                graph.update({t: obs.publishers(t) for t in obs.root})
        sim_wall = time.monotonic() - t0
        for _ in range(10):                  # the last events and diagnostics in flight
            obs.ex.spin_once(timeout_sec=0.05)
    finally:
        codes = {ns: demo_system.stop_processes(ps) for ns, ps in procs.items()}
        obs.close()
    assert all(c == 0 for cs in codes.values() for c in cs.values()), codes

    # the graph: one publisher per topic (the stance node's private topic included), in its
    # own namespace; nothing on /joint_states, /motor_commands, /clock
    owner = {'joint_states': 'sim_bridge_node', 'motor_states': 'sim_bridge_node',
             'odom': 'sim_bridge_node', '/clock': 'sim_bridge_node',
             'ground_truth/contacts': 'sim_bridge_node', 'motor_commands': 'stance_control_node',
             'stance_control_node/commands': 'stance_control_node',
             'phase_events': 'stance_control_node', 'touchdown_target': 'mode_matching_node',
             'mode_state': 'mode_matching_node', 'efficiency': 'efficiency_node'}
    assert set(owner) == set(DEFAULT_TOPICS) - {'/diagnostics'}
    for ns in ROBOTS:
        for t, node in owner.items():
            assert graph[in_namespace(t, ns)] == [(ns, node)], (ns, t)
    for t in obs.root:
        assert graph[t] == [] and obs.root[t] == 0, (t, graph[t], obs.root[t])
    # /diagnostics is shared; each status names its node with the namespace
    for ns in ROBOTS:
        for name in system.node_names():
            assert f'{ns.strip("/")}/{name}' in obs.diag_names, (ns, name)

    figures = {}
    z0 = {}
    for ns, robot in ROBOTS.items():
        # hopping, seen live: touchdowns and takeoffs of each leg
        ev = obs.events[ns]
        takeoffs = {(e.leg, e.hop_index) for e in ev if e.event == 'takeoff'}
        touchdowns = {(e.leg, e.hop_index) for e in ev if e.event == 'touchdown'}
        hops = {leg: len({h for lg, h in takeoffs if lg == leg}) for leg in ('fore', 'hind')}
        assert min(hops.values()) >= 3, (ns, hops)
        assert len({h for lg, h in touchdowns if lg == 'fore'}) >= 3, ns
        assert not any(e.event == 'safe_hold' for e in ev), ns
        # the bag: the names resolved in the recorder's namespace, /diagnostics shared
        bag = str(tmp_path / ns.strip('/') / 'bag')
        info = bag_summary(bag)
        assert info.complete
        recorded = set(info.types)
        assert {f'{ns}/joint_states', f'{ns}/motor_commands', f'{ns}/phase_events',
                f'{ns}/clock', f'{ns}/touchdown_target'} <= recorded, recorded
        assert all(t.startswith(ns + '/') or t == '/diagnostics' for t in recorded), recorded
        # one state per stamp (a re-published state carries the same values), every
        # command answers a state of this robot, the state stream has no gap
        states = _states(bag, f'{ns}/joint_states')
        commands = _states(bag, f'{ns}/motor_commands')
        assert all(len(v) == 1 for v in states.values()), ns
        assert all(len(v) == 1 for v in commands.values()), ns
        stamps = sorted(states)
        assert stamps == list(range(0, stamps[-1] + 1, 1_000_000)), ns
        assert set(commands) <= set(states) and len(states) - len(commands) <= 1, ns
        assert len(states) >= 1000 * SIM_TIME * 0.9, (ns, len(states))
        (names, position), = states[0]
        z0[ns] = position[names.index('base_z')]
        s = demo_system.summarize_bag(bag)   # the report's reading, in the bag's namespace
        assert s['hops'] >= 3 and s['safe_holds'] == 0, (ns, s['hops'])
        # the live events are the bag's first ones (the system ran on until it was stopped)
        assert s['hops'] >= hops['fore'], (ns, s['hops'], hops)
        figures[ns] = {'hops': hops, 'states': len(states), 'commands': len(commands),
                       'events': len(ev), 'bag_hops': s['hops']}
    # the two robots really differ: the drop heights, at stamp 0
    np.testing.assert_allclose(z0['/robot2'] - z0['/robot1'],
                               ROBOTS['/robot2']['drop'] - ROBOTS['/robot1']['drop'],
                               rtol=0, atol=1e-9)
    print(f'\nnamespaces: {figures}, {sim_wall:.1f} s wall to {SIM_TIME} s simulated; '
          f'z0 {z0}')


def test_params_file_sections_apply_in_every_namespace():
    """``config/nodes.yaml`` names its sections ``/**/<node>``: a node of that name gets every
    parameter of its section in the root namespace, and the same values in ``/robot1`` and
    ``/a/b`` (rcl's wildcard).
    """
    import rclpy
    import yaml

    from modal_jump.nodes import system
    with open(system.params_file(), encoding='utf-8') as fh:
        data = yaml.safe_load(fh)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_PROBE)
    try:
        for name in ('stance_control_node', 'mode_matching_node', 'efficiency_node'):
            keys = sorted(system.params_section(data, name))
            assert keys, name
            values = {}
            for ns in ('', '/robot1', '/a/b'):
                node = rclpy.create_node(
                    name, context=ctx, automatically_declare_parameters_from_overrides=True,
                    cli_args=['--ros-args', *system.namespace_arguments(ns),
                              '--params-file', system.params_file()])
                try:
                    assert all(node.has_parameter(k) for k in keys), (name, ns)
                    values[ns] = [node.get_parameter(k).value for k in keys]
                finally:
                    node.destroy_node()
            assert values['/robot1'] == values['/a/b'] == values[''], name
    finally:
        rclpy.try_shutdown(context=ctx)
