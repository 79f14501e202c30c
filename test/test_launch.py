"""The launch file, the README's ``ros2 run`` recipe and ``make demo`` start the same nodes with
the same parameters: all three come from :mod:`modal_jump.nodes.system` via
:mod:`modal_jump.nodes.recipe`.
"""
import ast
import importlib.util
import re
import shlex
from pathlib import Path

import pytest

from modal_jump.nodes import recipe, system

ROOT = Path(__file__).resolve().parents[1]
LAUNCH_FILE = ROOT / 'launch' / 'modal_jump.launch.py'


def _readme_recipe() -> list:
    text = (ROOT / 'README.md').read_text(encoding='utf-8')
    m = re.search(r'<!-- recipe:begin -->\n```sh\n(.*?)\n```\n<!-- recipe:end -->', text, re.S)
    assert m, 'README.md has no recipe block'
    return m.group(1).splitlines()


def test_readme_recipe_is_the_generated_one():
    assert _readme_recipe() == recipe.ros2_run_lines()


def test_recipe_lines_parse_to_the_planned_arguments():
    """Each README line, split as a shell splits it, is ``ros2 run modal_jump <node>`` with the
    node's planned arguments (params file = the shell expression) in start order.
    """
    planned = recipe.planned_nodes(params='PARAMS')
    assert [n for n, _ in planned] == system.node_names()
    for line, (name, args) in zip(_readme_recipe(), planned):
        words = shlex.split(line.replace(recipe.PARAMS_FILE_SHELL, 'PARAMS'))
        assert words[:5] == ['ros2', 'run', 'modal_jump', name, '--ros-args']
        assert words[5:] == args


def test_planned_nodes_are_what_the_demo_starts():
    """``make demo`` (``demo_system.start_processes``) passes ``system.ros_arguments`` of the
    same names; the plan is that list without the leading ``--ros-args``.
    """
    names = system.node_names()
    for name, args in recipe.planned_nodes(params='P'):
        assert ['--ros-args'] + args == system.ros_arguments(name, names, 'P')
    gates = dict(recipe.planned_nodes(params='P'))
    assert any(a.startswith('start_when:=') for a in gates['sim_bridge_node'])
    assert 'use_sim_time:=true' in gates['stance_control_node']


def test_variants_robot_free_running_no_recorder():
    plan = dict(recipe.planned_nodes('hopper', lockstep=False, recorder=False, params='P'))
    assert 'recorder_node' not in plan
    bridge = plan['sim_bridge_node']
    # later arguments win in ROS: the variant's values come after the defaults
    assert bridge[bridge.index('robot:=hopper') - 1] == '-p'
    assert bridge.index('lockstep:=false') > bridge.index('lockstep:=true')
    assert 'target_timeout:=0.0' in plan['stance_control_node']
    with pytest.raises(ValueError, match='robot: must be one of'):
        recipe.planned_nodes('biped')


def test_launch_file_structure_without_launch():
    """The launch file's code, read without ``launch`` installed: it declares the four launch
    arguments and builds its nodes from ``recipe.planned_nodes``.
    """
    tree = ast.parse(LAUNCH_FILE.read_text(encoding='utf-8'))
    funcs = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in funcs
    declared = [c.args[0].value for c in ast.walk(tree) if isinstance(c, ast.Call)
                and getattr(c.func, 'id', '') == 'DeclareLaunchArgument']
    assert declared == ['robot', 'lockstep', 'recorder', 'params_file']
    calls = [ast.unparse(c.func) for c in ast.walk(tree) if isinstance(c, ast.Call)]
    assert 'recipe.planned_nodes' in calls


def test_launch_file_nodes_with_launch_ros():
    """With ``launch_ros`` importable (a ROS 2 install), the description's nodes are the planned
    ones with their arguments.
    """
    if importlib.util.find_spec('launch_ros') is None or importlib.util.find_spec('launch') is None:
        pytest.skip('launch / launch_ros are not installed (no PyPI wheel); the structure is '
                    'checked by test_launch_file_structure_without_launch')
    from launch import LaunchContext
    from launch.actions import OpaqueFunction

    spec = importlib.util.spec_from_file_location('modal_jump_launch', LAUNCH_FILE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    ld = mod.generate_launch_description()
    ctx = LaunchContext()
    for e in ld.entities:
        if not isinstance(e, OpaqueFunction):
            e.visit(ctx)
    opaque = [e for e in ld.entities if isinstance(e, OpaqueFunction)]
    nodes = opaque[0].execute(ctx)
    assert [n.node_executable for n in nodes] == system.node_names()
    ctx.launch_configurations['recorder'] = 'false'
    ctx.launch_configurations['robot'] = 'hopper'
    nodes = opaque[0].execute(ctx)
    assert [n.node_executable for n in nodes] == system.node_names(recorder=False)
