"""The recorder resolves only known message types and skips the others, still recording.

:func:`modal_jump.nodes.recorder_node.message_class` never imports a module named after a
type advertised on the graph unless its package is a known interface package (or the module
is imported already); a topic whose type it refuses, or whose ``.msg`` definition is not on
disk, is skipped with a warning and counted on ``/diagnostics`` while the other topics are
recorded and the process ends with status 0.
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

import ros_domains

#: the recorder subprocess and this test's publishers
(DOMAIN_ID,) = ros_domains.block(__name__)


@pytest.mark.parametrize('name', [
    'os/msg/System',              # an importable module, not an interface package
    'evil_pkg/msg/Payload',       # an unknown package (a module on sys.path below)
    '../x/msg/Y',                 # a path, not a package name
    'std_msgs/msg/../../x',
    'std_msgs/srv/Empty',         # services and actions are not recorded
    'std_msgs/msg/string',        # type names are CamelCase
    'std_msgs/String',
    'std_msgs/msg/String/x',
    'std_msgs/msg/NoSuchType',    # a known package without that type
    'not_installed_msgs/msg/X',
    '',
])
def test_message_class_refuses(name, tmp_path, monkeypatch):
    from modal_jump.nodes.recorder_node import UnknownTypeError, message_class
    marker = tmp_path / 'imported'
    pkg = tmp_path / 'evil_pkg'
    (pkg / 'msg').mkdir(parents=True)
    (pkg / '__init__.py').write_text(f'open({str(marker)!r}, "w").close()\n')
    (pkg / 'msg' / '__init__.py').write_text('class Payload:\n    pass\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    before = set(sys.modules)
    with pytest.raises(UnknownTypeError):
        message_class(name)
    assert not marker.exists()
    assert not {m for m in set(sys.modules) - before if m.split('.')[0] in ('evil_pkg', 'os')}


def test_message_class_known_and_already_imported():
    from rmw_dds_common.msg import Gid   # not a known package, but imported already
    from std_msgs.msg import String

    from modal_jump.nodes.recorder_node import message_class
    assert message_class('std_msgs/msg/String') is String
    assert message_class('rmw_dds_common/msg/Gid') is Gid


def _share_without_geometry(tmp_path):
    """A share directory holding std_msgs' definitions only (no geometry_msgs .msg)."""
    from modal_jump.nodes.recording import _share_dirs
    src = next(os.path.join(d, 'std_msgs', 'msg') for d in _share_dirs()
               if os.path.isdir(os.path.join(d, 'std_msgs', 'msg')))
    shutil.copytree(src, tmp_path / 'share' / 'std_msgs' / 'msg')
    return tmp_path / 'share'


#: the recorder as ``recorder_node``'s main, with the .msg search limited to one share
#: directory: geometry_msgs' Python module is installed, its definitions "are not on disk"
_RECORDER = ('import sys\n'
             'import modal_jump.nodes.recording as recording\n'
             'share = sys.argv.pop(1)\n'
             'recording._share_dirs = lambda: [share]\n'
             'from modal_jump.nodes.recorder_node import main\n'
             'main()\n')


@pytest.mark.ros
def test_recorder_skips_unrecordable_topics_and_records_the_rest(tmp_path):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from geometry_msgs.msg import Point
    from rclpy.executors import SingleThreadedExecutor
    from rmw_dds_common.msg import Gid
    from std_msgs.msg import String

    from modal_jump.nodes.recording import bag_summary

    share = _share_without_geometry(tmp_path)
    bag = tmp_path / 'bag'
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.Popen(
        [sys.executable, '-c', _RECORDER, str(share), '--ros-args',
         '-p', "topics:=['/ok','/no_definition','/unknown_package']", '-p', f'output:={bag}',
         '-p', 'diagnostics_period:=0.2', '-p', 'discovery_period:=0.05'],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    node = rclpy.create_node('type_probe', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    status = {}

    def on_diagnostics(msg):
        for st in msg.status:
            if st.name == 'recorder_node':
                status.update(level=st.level, message=st.message,
                              values={kv.key: kv.value for kv in st.values})
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    ok = node.create_publisher(String, '/ok', 10)
    no_def = node.create_publisher(Point, '/no_definition', 10)
    unknown = node.create_publisher(Gid, '/unknown_package', 10)
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and proc.poll() is None:
            ok.publish(String(data='x'))
            no_def.publish(Point())
            unknown.publish(Gid())
            ex.spin_once(timeout_sec=0.02)
            v = status.get('values', {})
            if v.get('skipped_topics') == '2' and int(v.get('/ok.received', '0')) >= 5:
                break
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err[-3000:]
    assert 'Traceback' not in err
    v = status['values']
    assert v['skipped_topics'] == '2' and status['level'] == DiagnosticStatus.WARN, status
    assert 'no Point.msg' in v['/no_definition.skipped']
    assert 'not an interface package' in v['/unknown_package.skipped']
    assert v['/no_definition.skips'] == '1' and v['/unknown_package.skips'] == '1'
    for topic in ('/no_definition', '/unknown_package'):
        warnings = [ln for ln in err.splitlines() if f'{topic}: skipped' in ln]
        assert len(warnings) == 1, err[-3000:]       # one per topic, not one per graph check
    s = bag_summary(str(bag))
    assert s.complete and s.counts.get('/ok', 0) >= 5
    assert set(s.counts) == {'/ok'}


def test_default_output_dirs_of_recorders_started_in_one_second_differ(tmp_path):
    """Each call claims its own run directory (``-2``, ``-3`` for a second in use), so a
    second recorder started within the same second does not find a bag there already.
    """
    from modal_jump.nodes.recorder_node import default_output_dir
    root = tmp_path / 'runs'
    paths = [default_output_dir(str(root)) for _ in range(3)]
    assert len(set(paths)) == 3
    for p in paths:
        assert os.path.basename(p) == 'bag' and not os.path.exists(p)
        assert os.path.isdir(os.path.dirname(p)) and os.path.dirname(os.path.dirname(p)) == str(root)
    names = sorted(os.listdir(root))
    assert len(names) == 3 and all(n.startswith(names[0][:8]) for n in names)
