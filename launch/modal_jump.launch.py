"""Launch the modal_jump system: the pybullet bridge, mode matching, stance control,
efficiency and (optionally) the recorder, with the parameters and start gates of ``make demo``.

    ros2 launch modal_jump modal_jump.launch.py [robot:=quadruped|hopper] [lockstep:=true|false]
                                                [recorder:=true|false] [params_file:=FILE]
                                                [namespace:=/robot1]

The nodes and their arguments come from :func:`modal_jump.nodes.recipe.planned_nodes` (the one
description of the system in :mod:`modal_jump.nodes.system`), the same as the README's
``ros2 run`` recipe and ``modal-jump run``.  ``namespace`` puts every node and topic into it,
``/clock`` included (:func:`modal_jump.nodes.system.namespace_arguments`), as
``modal-jump run --namespace``.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch_ros.actions import Node

from modal_jump.nodes import recipe


def _true(text: str) -> bool:
    value = text.strip().lower()
    if value not in ('true', 'false'):
        raise ValueError(f'expected true or false (got {text!r})')
    return value == 'true'


def _nodes(context):
    cfg = context.launch_configurations
    planned = recipe.planned_nodes(robot=cfg['robot'], lockstep=_true(cfg['lockstep']),
                                   recorder=_true(cfg['recorder']),
                                   params=cfg['params_file'] or None,
                                   namespace=cfg['namespace'])
    return [Node(package='modal_jump', executable=name, name=name, output='screen',
                 ros_arguments=args) for name, args in planned]


def generate_launch_description():
    """Launch arguments ``robot``, ``lockstep``, ``recorder``, ``params_file``, ``namespace``;
    the nodes.
    """
    return LaunchDescription([
        DeclareLaunchArgument('robot', default_value='quadruped', choices=list(recipe.ROBOTS),
                              description='robot of the bridge and the controllers'),
        DeclareLaunchArgument('lockstep', default_value='true', choices=['true', 'false'],
                              description='true: physics waits for each command; false: '
                                          'the bridge steps on the wall clock (a driver)'),
        DeclareLaunchArgument('recorder', default_value='true', choices=['true', 'false'],
                              description='record an MCAP bag (runs/<stamp>/bag)'),
        DeclareLaunchArgument('params_file', default_value='',
                              description='node parameters (default: share/modal_jump/config/'
                                          'nodes.yaml)'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='ROS namespace of the nodes and their topics, '
                                          '/clock remapped into it (default: root)'),
        OpaqueFunction(function=_nodes),
    ])
