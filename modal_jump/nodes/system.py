"""The one description of the ROS system: which nodes, with which parameters, subscriptions
and start gates.

Used by ``modal-jump run`` (separate processes or ``--composed``: every node in one process
on one executor), the demo (``cli/demo_system.py``), the soak run and the benchmarks, so a
launch file can be generated from the same table.

* :data:`SYSTEM`: one :class:`NodeSpec` per node, in start order (stopped in reverse: the
  bridge first, the recorder last, so the bag is complete).
* :func:`start_gates`: the ``start_when`` / ``start_delay`` arguments that make the bridge
  publish its first state, and the stance node answer it, only when every started node
  subscribes (lockstep determinism must not depend on DDS discovery, docs/notes/ros_loop.md).
* :func:`ros_arguments`: the complete ``--ros-args`` list of one node, the same for a
  process and for a composed node (``Node(cli_args=...)``).
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass

__all__ = ['NodeSpec', 'SYSTEM', 'PROCESSES', 'SUBSCRIPTIONS', 'GATED', 'START_DELAY',
           'MONITOR_SUBSCRIPTIONS', 'FREE_RUNNING_ARGS', 'node_names', 'spec', 'start_gates', 'ros_arguments',
           'node_factory', 'params_file']


@dataclass(frozen=True)
class NodeSpec:
    """One node of the system.

    Attributes
    ----------
    name : str
        Node name (and process name, log file ``<name>.log``).
    module : str
        ``python -m <module>`` starts it as a process.
    factory : str
        Class of the node in ``module`` (composition).
    arguments : tuple of str
        ROS arguments of this node beyond the params file (``'-p', 'name:=value'``).
    params_file : bool
        Reads ``config/nodes.yaml`` (its section named after the node).
    subscriptions : tuple of str
        Topics it subscribes (counted by the start gates).
    gated : tuple of str
        Own publishers whose subscribers it waits for before it starts (``start_when``).
    """

    name: str
    module: str
    factory: str
    arguments: tuple = ()
    params_file: bool = True
    subscriptions: tuple = ()
    gated: tuple = ()


#: the nodes, in start order.  Only the stance node runs on sim time (its stale-input
#: watchdog must not trip while the lockstep loop waits); the others work from message stamps.
#: The bridge publishes /motor_states and /odom for tools at 100 Hz (tools_rate); the
#: controller reads the one state message per step on /joint_states.
SYSTEM = (
    NodeSpec('recorder_node', 'modal_jump.nodes.recorder_node', 'RecorderNode',
             subscriptions=('/joint_states', '/motor_states', '/odom', '/phase_events',
                            '/motor_commands', '/clock', '/ground_truth/contacts',
                            '/mode_state', '/touchdown_target')),
    NodeSpec('efficiency_node', 'modal_jump.nodes.efficiency_node', 'EfficiencyNode',
             subscriptions=('/joint_states', '/phase_events')),
    NodeSpec('mode_matching_node', 'modal_jump.nodes.mode_matching_node', 'ModeMatchingNode',
             subscriptions=('/joint_states', '/phase_events'),
             gated=('/mode_state', '/touchdown_target')),
    NodeSpec('stance_control_node', 'modal_jump.nodes.stance_control_node',
             'StanceControlNode', ('-p', 'use_sim_time:=true'),
             subscriptions=('/joint_states', '/clock', '/touchdown_target'),
             gated=('/phase_events', '/motor_commands')),
    NodeSpec('sim_bridge_node', 'sim_bridge.bridge_node', 'SimBridgeNode',
             ('-p', 'robot:=quadruped', '-p', 'lockstep:=true', '-p', 'tools_rate:=100.0'),
             params_file=False, subscriptions=('/motor_commands',),
             gated=('/joint_states', '/clock')),
)

#: (name, module, extra ROS arguments) of :data:`SYSTEM`
PROCESSES = tuple((s.name, s.module, s.arguments) for s in SYSTEM)
#: who subscribes to what (for the start gates)
SUBSCRIPTIONS = {s.name: s.subscriptions for s in SYSTEM}
#: node -> its publishers that must be matched before it starts (``start_when``)
GATED = {s.name: s.gated for s in SYSTEM if s.gated}
#: free-running (a hardware driver's timing): the bridge steps on the wall clock, the stance
#: node answers every state at once (no lockstep-only wait for each hop's target)
FREE_RUNNING_ARGS = {'sim_bridge_node': ('-p', 'lockstep:=false'),
                     'stance_control_node': ('-p', 'target_timeout:=0.0')}
#: [s] wall: the stance node's extra wait after its start gate (reader-side matching)
START_DELAY = 0.3
#: the demo's own monitor subscribes these too; it counts for the gates
MONITOR_SUBSCRIPTIONS = ('/clock', '/phase_events')


def node_names(recorder: bool = True) -> list:
    """Names of :data:`SYSTEM` in start order (without the recorder if ``recorder`` is False)."""
    return [s.name for s in SYSTEM if recorder or s.name != 'recorder_node']


def spec(name: str) -> NodeSpec:
    """The :class:`NodeSpec` called ``name`` (``KeyError`` naming the known ones)."""
    for s in SYSTEM:
        if s.name == name:
            return s
    raise KeyError(f'unknown node {name!r} (known: {node_names()})')


def start_gates(names, extra_subscriptions=()) -> dict:
    """``{node: ('-p', 'start_when:=/topic:N,...'[, '-p', 'start_delay:=...'])}`` for the
    nodes ``names`` started together.  ``extra_subscriptions``: topics subscribed once more by
    a non-node (a monitor) — without them that subscriber could stand in for a node that has
    not started yet.
    """
    out = {}
    for gated, topics in GATED.items():
        if gated not in names:
            continue
        counts = {t: sum(1 for n in names if t in SUBSCRIPTIONS.get(n, ()))
                  + list(extra_subscriptions).count(t) for t in topics}
        out[gated] = ('-p', 'start_when:=' + ','.join(f'{t}:{n}' for t, n in counts.items()))
        if gated == 'stance_control_node':
            out[gated] += ('-p', f'start_delay:={START_DELAY}')
    return out


def params_file() -> str:
    """The packaged ``config/nodes.yaml``."""
    from modal_jump.core.package_data import config_path
    return str(config_path('nodes.yaml'))


def ros_arguments(name: str, names, params: str | None = None, extra=(),
                  extra_subscriptions=()) -> list:
    """The ``--ros-args`` list of node ``name`` started with the nodes ``names``: params
    file, the node's own arguments, its start gate, then ``extra`` (they win).
    """
    s = spec(name)
    args = ['--ros-args']
    if s.params_file:
        args += ['--params-file', params or params_file()]
    args += list(s.arguments)
    args += list(start_gates(list(names), extra_subscriptions).get(name, ()))
    args += list(extra)
    return args


def node_factory(name: str):
    """The node class of ``name`` (imported on demand)."""
    s = spec(name)
    return getattr(importlib.import_module(s.module), s.factory)
