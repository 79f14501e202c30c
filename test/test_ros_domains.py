"""The test modules' ROS domain ids (ros_domains.py): disjoint blocks, valid for Fast DDS's
default port mapping, apart from the command-line tools' domains, and no module with a literal
domain id of its own.
"""
import itertools
import re
from pathlib import Path

import ros_domains

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
#: modules that start rclpy but are not test modules (helpers run by a test, the fixtures)
NOT_TESTS = {'conftest', 'dds_queue_memory', 'ros_domains', 'test_ros_domains'}
USES_ROS = re.compile(r'domain_id|ROS_DOMAIN_ID|demo_env\(|run_demo\(')
#: a domain id written as a number where a node, a process or a Context gets it
LITERAL = re.compile(r"domain_id\s*=\s*\d|ROS_DOMAIN_ID\s*=\s*['\"]?\d|demo_env\(\s*\d")


def _tool_domains() -> dict:
    from modal_jump.cli import bench_system, demo_system, soak
    make = re.search(r'^export ROS_DOMAIN_ID \?= (\d+)$', (ROOT / 'Makefile').read_text(), re.M)
    return {'make (default)': int(make.group(1)), 'demo': demo_system.DEMO_DOMAIN_ID,
            'bench': bench_system.BENCH_DOMAIN_ID, 'bench (second loop)': bench_system.BENCH_DOMAIN_ID + 1,
            'bench (efficiency)': bench_system.EFFICIENCY_DOMAIN_ID, 'soak': soak.SOAK_DOMAIN_ID}


def test_blocks_are_disjoint_and_valid_domain_ids():
    for (a, ra), (b, rb) in itertools.combinations(ros_domains.BLOCKS.items(), 2):
        assert not set(ra) & set(rb), (a, b, sorted(set(ra) & set(rb)))
    for name, ids in ros_domains.BLOCKS.items():
        # 0 is every ROS user's default domain; 7400 + 250 d + 11 < 65536 needs d <= 232
        assert len(ids) > 0 and 1 <= ids[0] and ids[-1] <= 232, (name, ids)


def test_blocks_leave_the_tools_domains_free():
    for tool, d in _tool_domains().items():
        for name, ids in ros_domains.BLOCKS.items():
            assert d not in ids, (tool, d, name)


def test_every_ros_test_module_has_a_block_and_no_literal_domain_id():
    modules = {p.stem: p.read_text() for p in HERE.glob('*.py')}
    using = {n for n, text in modules.items() if USES_ROS.search(text)} - NOT_TESTS
    assert using == set(ros_domains.BLOCKS), (using ^ set(ros_domains.BLOCKS))
    for name in using:
        assert not LITERAL.search(modules[name]), (name, LITERAL.search(modules[name]).group())
    assert ros_domains.pick('test_recording', 'a') in ros_domains.BLOCKS['test_recording']
