"""The install layout a real ROS 2 workspace gets from ``colcon build``.

colcon builds an ament_python package with ``setup.py install`` under the package's prefix,
honouring ``setup.cfg`` (``install_scripts = $base/lib/modal_jump``).  ``ros2 run modal_jump
<exe>`` looks for executables in ``<prefix>/lib/modal_jump``, ``ros2 pkg`` for the marker in
``share/ament_index/resource_index/packages`` and launch/param files in ``share/modal_jump``.
This test runs the same setuptools install into a temporary prefix and checks that layout.
"""
import configparser
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXECUTABLES = ('mode_matching_node', 'stance_control_node', 'efficiency_node',
               'recorder_node', 'sim_bridge_node', 'modal-jump')


@pytest.fixture(scope='module')
def prefix(tmp_path_factory):
    pre = tmp_path_factory.mktemp('install')
    build = tmp_path_factory.mktemp('build')
    cmd = [sys.executable, 'setup.py', '-q', 'build', '--build-base', str(build / 'b'),
           'egg_info', '--egg-base', str(build),
           'install', '--prefix', str(pre), '--single-version-externally-managed',
           '--record', str(build / 'record.txt')]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return pre


def test_executables_land_in_lib_package_dir(prefix):
    libdir = prefix / 'lib' / 'modal_jump'
    for exe in EXECUTABLES:
        path = libdir / exe
        assert path.is_file(), f'{exe} missing from lib/modal_jump'
        assert os.access(path, os.X_OK), f'{exe} is not executable'


def test_ament_index_marker_and_share_files(prefix):
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'modal_jump'
    assert marker.is_file()
    share = prefix / 'share' / 'modal_jump'
    assert (share / 'package.xml').is_file()
    configs = sorted(p.name for p in (share / 'config').glob('*.yaml'))
    repo_configs = sorted(p for p in os.listdir(os.path.join(ROOT, 'config')) if p.endswith('.yaml'))
    assert configs == repo_configs and configs
    repo_urdf = sorted(p for p in os.listdir(os.path.join(ROOT, 'modal_jump', 'urdf'))
                       if p.endswith('.urdf'))
    assert sorted(p.name for p in (share / 'urdf').glob('*.urdf')) == repo_urdf
    assert (share / 'config' / 'foxglove_layout.json').is_file()
    assert (share / 'launch' / 'modal_jump.launch.py').is_file()   # ros2 launch modal_jump ...


def test_share_layout_is_what_the_locator_searches(prefix):
    """Each kind of ``package_data.KINDS`` installs its source directory's files into
    ``share/modal_jump/<kind>``, and nowhere else (no second copy inside the package).
    """
    from modal_jump.core.package_data import KINDS
    share = prefix / 'share' / 'modal_jump'
    for kind, (share_sub, source_sub) in KINDS.items():
        source = sorted(p.name for p in Path(ROOT, source_sub).iterdir()
                        if p.is_file() and not p.name.startswith('.'))
        assert source, kind
        assert sorted(p.name for p in (share / share_sub).iterdir()) == source, kind
    packages = list(prefix.glob('lib/python*/site-packages/modal_jump'))
    assert len(packages) == 1
    assert not (packages[0] / 'urdf').exists()


def test_setup_cfg_routes_scripts_for_ros2_run():
    cfg = configparser.ConfigParser()
    cfg.read(os.path.join(ROOT, 'setup.cfg'))
    assert cfg['install']['install_scripts'] == '$base/lib/modal_jump'
    assert cfg['develop']['script_dir'] == '$base/lib/modal_jump'


def test_package_xml_is_format3_ament_python_with_run_deps():
    root = ET.parse(os.path.join(ROOT, 'package.xml')).getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == 'modal_jump'
    assert root.find('export').findtext('build_type') == 'ament_python'
    deps = {e.text for e in root if e.tag in ('depend', 'exec_depend')}
    for dep in ('rclpy', 'sensor_msgs', 'nav_msgs', 'rosgraph_msgs', 'diagnostic_msgs',
                'std_msgs', 'modal_jump_msgs'):
        assert dep in deps, dep


def test_msg_package_is_an_interface_package():
    root = ET.parse(os.path.join(ROOT, 'msg_defs', 'package.xml')).getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == 'modal_jump_msgs'
    assert root.findtext('member_of_group') == 'rosidl_interface_packages'
    assert root.find('export').findtext('build_type') == 'ament_cmake'
