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
* :func:`namespace_arguments`: what puts the system into a namespace.

Topic names are relative (``joint_states``, ``~/commands``): they resolve in the node's
namespace, so ``-r __ns:=/robot1`` moves a node with its topics, and two systems in two
namespaces share one graph.  Absolute by ROS convention: ``/clock`` (the time source every
``use_sim_time`` node subscribes) and ``/diagnostics`` (read by diagnostic_aggregator).  Each
system has a simulator of its own, so in a namespace its ``/clock`` is remapped into it
(``-r /clock:=/robot1/clock`` for every node, the bridge and the stance node's time source
alike); ``/diagnostics`` stays shared, each status named after the node's fully qualified name.
"""
from __future__ import annotations

import importlib
import re
from dataclasses import dataclass

__all__ = ['NodeSpec', 'SYSTEM', 'PROCESSES', 'SUBSCRIPTIONS', 'GATED', 'START_DELAY',
           'MONITOR_SUBSCRIPTIONS', 'FREE_RUNNING_ARGS', 'node_names', 'spec', 'start_gates', 'ros_arguments',
           'node_factory', 'params_file', 'params_section', 'normalize_namespace', 'namespace_arguments']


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
        Topics it subscribes (counted by the start gates), as the node names them (relative,
        or absolute for ``/clock``).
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
#: The bridge publishes motor_states and odom for tools at 100 Hz (tools_rate); the
#: controller reads the one state message per step on joint_states.
SYSTEM = (
    NodeSpec('recorder_node', 'modal_jump.nodes.recorder_node', 'RecorderNode',
             subscriptions=('joint_states', 'motor_states', 'odom', 'phase_events',
                            'motor_commands', '/clock', 'ground_truth/contacts',
                            'mode_state', 'touchdown_target')),
    NodeSpec('efficiency_node', 'modal_jump.nodes.efficiency_node', 'EfficiencyNode',
             subscriptions=('joint_states', 'phase_events')),
    NodeSpec('mode_matching_node', 'modal_jump.nodes.mode_matching_node', 'ModeMatchingNode',
             subscriptions=('joint_states', 'phase_events'),
             gated=('mode_state', 'touchdown_target')),
    NodeSpec('stance_control_node', 'modal_jump.nodes.stance_control_node',
             'StanceControlNode', ('-p', 'use_sim_time:=true'),
             subscriptions=('joint_states', '/clock', 'touchdown_target'),
             gated=('phase_events', 'motor_commands')),
    NodeSpec('sim_bridge_node', 'sim_bridge.bridge_node', 'SimBridgeNode',
             ('-p', 'robot:=quadruped', '-p', 'lockstep:=true', '-p', 'tools_rate:=100.0'),
             params_file=False, subscriptions=('motor_commands',),
             gated=('joint_states', '/clock')),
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
MONITOR_SUBSCRIPTIONS = ('/clock', 'phase_events')

_NAMESPACE = re.compile(r'^(/[A-Za-z_][A-Za-z0-9_]*)+$')


def normalize_namespace(namespace: str | None) -> str:
    """``'robot1'``, ``'/robot1/'`` -> ``'/robot1'``; ``''``, ``'/'``, None -> ``''`` (the
    default namespace).

    Raises
    ------
    ValueError
        Not a valid ROS namespace (tokens of letters, digits and ``_``, not starting with a
        digit).
    """
    text = (namespace or '').strip().strip('/')
    if not text:
        return ''
    ns = '/' + text
    if not _NAMESPACE.match(ns):
        raise ValueError(f'namespace: {namespace!r} is not a valid ROS namespace (tokens of '
                         "letters, digits and '_' separated by '/', none starting with a digit)")
    return ns


def namespace_arguments(namespace: str | None) -> tuple:
    """ROS arguments that put a node into ``namespace``: ``-r __ns:=/robot1`` and this
    system's own ``/clock`` inside it (``-r /clock:=/robot1/clock``; module notes); ``()``
    for the default namespace.
    """
    ns = normalize_namespace(namespace)
    if not ns:
        return ()
    return ('-r', f'__ns:={ns}', '-r', f'/clock:={ns}/clock')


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


def params_section(data: dict, name: str) -> dict:
    """The ``ros__parameters`` of node ``name`` in a loaded params file: its section
    ``/**/name`` (any namespace, as ``config/nodes.yaml`` writes it), ``name`` or ``/name``;
    ``{}`` if the file has none.
    """
    for key in (f'/**/{name}', name, f'/{name}'):
        if key in (data or {}):
            return dict((data[key] or {}).get('ros__parameters') or {})
    return {}


def ros_arguments(name: str, names, params: str | None = None, extra=(),
                  extra_subscriptions=(), namespace: str | None = '') -> list:
    """The ``--ros-args`` list of node ``name`` started with the nodes ``names``: the
    namespace (:func:`namespace_arguments`), params file, the node's own arguments, its start
    gate, then ``extra`` (they win).
    """
    s = spec(name)
    args = ['--ros-args', *namespace_arguments(namespace)]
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
