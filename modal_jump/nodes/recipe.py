"""The system of :mod:`modal_jump.nodes.system` as command lines: the launch file's nodes and
the README's hand-typed ``ros2 run`` recipe come from here, so they start the same processes
with the same parameters as ``modal-jump run`` and ``make demo``.

* :func:`planned_nodes`: ``[(node name, ros arguments)]`` in start order for a robot, lockstep
  or free-running, with or without the recorder, in a namespace or not
  (``launch/modal_jump.launch.py`` turns each into a ``launch_ros.actions.Node``).
* :func:`ros2_run_lines`: the same as ``ros2 run modal_jump <exe> --ros-args ...`` lines, one
  terminal each, in start order (the README's recipe is tested to equal them).
"""
from __future__ import annotations

import shlex

from modal_jump.nodes import system

__all__ = ['ROBOT_ARGS', 'ROBOTS', 'planned_nodes', 'ros2_run_lines', 'PARAMS_FILE_SHELL']

#: what changes for another robot than the quadruped of ``config/nodes.yaml``
ROBOT_ARGS = {
    'quadruped': {},
    'hopper': {
        'sim_bridge_node': ('-p', 'robot:=hopper'),
        'mode_matching_node': ('-p', 'robot:=hopper'),
        'stance_control_node': ('-p', 'robot:=hopper', '-p', 'coordination:=independent'),
        'efficiency_node': ('-p', "joint_names:=['leg_thigh','leg_pulley']", '-p', 'cycle_leg:=leg'),
    },
}
ROBOTS = tuple(ROBOT_ARGS)
#: the params file as a shell expression on a ROS 2 install (colcon workspace or apt)
PARAMS_FILE_SHELL = '"$(ros2 pkg prefix modal_jump)/share/modal_jump/config/nodes.yaml"'


def planned_nodes(robot: str = 'quadruped', lockstep: bool = True, recorder: bool = True,
                  params: str | None = None, namespace: str = '') -> list:
    """``[(name, ros_args)]`` of the system in start order (``ros_args`` without the leading
    ``--ros-args``); ``namespace`` as :func:`modal_jump.nodes.system.namespace_arguments`.

    Raises
    ------
    ValueError
        Unknown ``robot``, invalid ``namespace``.
    """
    if robot not in ROBOT_ARGS:
        raise ValueError(f'robot: must be one of {", ".join(ROBOTS)} (got {robot!r})')
    names = system.node_names(recorder=recorder)
    out = []
    for name in names:
        extra = list(ROBOT_ARGS[robot].get(name, ()))
        if not lockstep:
            extra += list(system.FREE_RUNNING_ARGS.get(name, ()))
        args = system.ros_arguments(name, names, params or system.params_file(), extra,
                                    namespace=namespace)
        out.append((name, args[1:]))
    return out


def ros2_run_lines(robot: str = 'quadruped', lockstep: bool = True,
                   recorder: bool = True, namespace: str = '') -> list:
    """The ``ros2 run`` command of each node, in start order, params file as
    :data:`PARAMS_FILE_SHELL`.
    """
    marker = '\0params\0'
    lines = []
    for name, args in planned_nodes(robot, lockstep, recorder, params=marker,
                                    namespace=namespace):
        words = ['ros2', 'run', 'modal_jump', name, '--ros-args']
        words += [PARAMS_FILE_SHELL if a == marker else shlex.quote(a) for a in args]
        lines.append(' '.join(words))
    return lines
