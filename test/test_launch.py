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


NS_ARGS = ['-r', '__ns:=/robot1', '-r', '/clock:=/robot1/clock']


def test_namespace_plan_is_the_root_plan_moved_into_the_namespace():
    """``namespace``: every node gets ``-r __ns:=`` and its system's ``/clock`` remapped into
    the namespace, first, and otherwise the root plan's arguments; spellings of one namespace
    give one plan; the root namespace adds nothing.
    """
    root = recipe.planned_nodes(params='P')
    for ns in ('/robot1', 'robot1', '/robot1/'):
        plan = recipe.planned_nodes(params='P', namespace=ns)
        assert [n for n, _ in plan] == [n for n, _ in root]
        for (_, args), (_, base) in zip(plan, root):
            assert args == NS_ARGS + base
    assert recipe.planned_nodes(params='P', namespace='/') == root
    assert system.namespace_arguments('/a/b_2') == ('-r', '__ns:=/a/b_2', '-r',
                                                    '/clock:=/a/b_2/clock')
    for bad in ('/2robot', '/robot 1', '/a//b', '/a-b'):
        with pytest.raises(ValueError, match='namespace'):
            recipe.planned_nodes(namespace=bad)


def test_readme_namespace_example_is_the_generated_line():
    text = (ROOT / 'README.md').read_text(encoding='utf-8')
    m = re.search(r'<!-- recipe-namespace:begin -->\n`(.*?)`\n<!-- recipe-namespace:end -->', text)
    assert m, 'README.md has no namespaced recipe line'
    assert m.group(1) == recipe.ros2_run_lines(namespace='/robot1')[-1]
    assert m.group(1).split()[4:9] == ['--ros-args'] + NS_ARGS


@pytest.mark.parametrize('composed', [False, True])
def test_run_and_demo_start_the_namespaced_plan(tmp_path, monkeypatch, composed):
    """``demo_system.start_processes(namespace=)`` (``modal-jump run --namespace``) starts each
    node with the namespaced plan's arguments, or the composed process with ``--namespace``,
    whose nodes get the same arguments (``run_composed`` -> ``system.ros_arguments``).
    """
    from modal_jump.cli import demo_system, run
    started = []

    class FakePopen:
        def __init__(self, cmd, **kwargs):
            started.append(cmd)

    monkeypatch.setattr(demo_system.subprocess, 'Popen', FakePopen)
    procs = demo_system.start_processes(tmp_path, {}, tmp_path / 'bag', 'P', composed=composed,
                                        namespace='/robot1')
    for _, _, log in procs:
        log.close()
    if composed:
        (cmd,) = started
        assert cmd[cmd.index('--namespace') + 1] == '/robot1'
        return
    plan = dict(recipe.planned_nodes(params='P', namespace='/robot1'))
    assert len(started) == len(plan)
    for cmd, name in zip(started, system.node_names()):
        args = cmd[cmd.index('--ros-args') + 1:]
        if name == 'recorder_node':          # the demo appends the bag directory
            assert args[-2:] == ['-p', f'output:={tmp_path / "bag"}']
            args = args[:-2]
        assert args == plan[name], name
    assert run.main(['--namespace', '/2x', '--composed']) == 2


def test_launch_file_structure_without_launch():
    """The launch file's code, read without ``launch`` installed: it declares the five launch
    arguments and builds its nodes from ``recipe.planned_nodes``.
    """
    tree = ast.parse(LAUNCH_FILE.read_text(encoding='utf-8'))
    funcs = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in funcs
    declared = [c.args[0].value for c in ast.walk(tree) if isinstance(c, ast.Call)
                and getattr(c.func, 'id', '') == 'DeclareLaunchArgument']
    assert declared == ['robot', 'lockstep', 'recorder', 'params_file', 'namespace']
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
    ctx.launch_configurations['namespace'] = '/robot1'
    nodes = opaque[0].execute(ctx)
    assert [n.node_executable for n in nodes] == system.node_names(recorder=False)
