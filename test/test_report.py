"""``modal-jump report``: figures and summary numbers from a bag with known content."""
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from modal_jump.cli.report import make_report, read_run
from modal_jump.nodes.recording import BagWriter

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HOP_PERIOD = 0.4       # [s]
APEX = 0.30            # [m]
ETA = 2.5


class _InNamespace:
    """A :class:`BagWriter` whose topic names are put into ``namespace`` (``'/robot1'``)."""

    def __init__(self, bag, namespace):
        self.bag, self.ns, self.path = bag, namespace, bag.path

    def add_topic(self, topic, type_name):
        self.bag.add_topic(self.ns + topic, type_name)

    def write(self, topic, *args, **kwargs):
        self.bag.write(self.ns + topic, *args, **kwargs)

    def close(self):
        self.bag.close()


def _write_run(bag_dir, n_hops=6, with_efficiency=True, one_message=False, namespace='',
               bag=None):
    """A hopper run: parabolic flights, touchdown/push-off/takeoff events, targets, eta.

    ``one_message``: the robot state as one ``/joint_states`` per step (links, motors as
    ``<joint>_motor``, trunk as ``base_x``, ``base_z``, ``base_pitch``), no ``/odom`` and
    ``/motor_states``; else the separate streams.  ``namespace``: the topics of a system in
    it (``/robot1/odom``, ...).  ``bag``: an open writer to add to (left open).
    """
    from rclpy.serialization import serialize_message
    from modal_jump_msgs.msg import Efficiency, PhaseEvent, TouchdownTarget
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState

    keep_open = bag is not None
    bag = _InNamespace(bag or BagWriter(str(bag_dir), chunk_size=1 << 14), namespace)
    for topic, typ in (('/odom', 'nav_msgs/msg/Odometry'),
                       ('/phase_events', 'modal_jump_msgs/msg/PhaseEvent'),
                       ('/touchdown_target', 'modal_jump_msgs/msg/TouchdownTarget'),
                       ('/efficiency', 'modal_jump_msgs/msg/Efficiency'),
                       ('/joint_states', 'sensor_msgs/msg/JointState'),
                       ('/motor_states', 'sensor_msgs/msg/JointState')):
        if not (one_message and topic in ('/odom', '/motor_states')):
            bag.add_topic(topic, typ)

    def stamp(msg, t):
        msg.header.stamp.sec = int(t)
        msg.header.stamp.nanosec = int(round((t - int(t)) * 1e9))

    dt = 0.002
    for k in range(int(n_hops * HOP_PERIOD / dt)):
        t = k * dt
        ph = (t % HOP_PERIOD) / HOP_PERIOD          # takeoff at ph = 0, flight until ph = 0.5
        z = APEX - (APEX - 0.2) * ((ph - 0.25) / 0.25) ** 2 if ph < 0.5 else 0.2
        if one_message:
            js = JointState(name=['q1', 'q2', 'q1_motor', 'q2_motor', 'base_x', 'base_z',
                                  'base_pitch'])
            stamp(js, t)
            js.position = [0.0, 0.0, 0.0, 0.0, 0.1 * t, z, 0.0]
            js.velocity = [0.5, -0.5, 0.25, 0.0, 0.1, 0.0, 0.0]
            js.effort = [1.0, 2.0, 1.0, 2.0, 0.0, 0.0, 0.0]
            bag.write('/joint_states', serialize_message(js), log_time_ns=int(t * 1e9))
            continue
        o = Odometry()
        stamp(o, t)
        o.pose.pose.position.x = 0.1 * t
        o.pose.pose.position.z = z
        o.pose.pose.orientation.w = 1.0
        o.twist.twist.linear.x = 0.1
        bag.write('/odom', serialize_message(o), log_time_ns=int(t * 1e9))
        js, ms = JointState(name=['q1', 'q2']), JointState(name=['q1', 'q2'])
        stamp(js, t)
        stamp(ms, t)
        js.effort, js.velocity, ms.velocity = [1.0, 2.0], [0.5, -0.5], [0.25, 0.0]
        bag.write('/joint_states', serialize_message(js), log_time_ns=int(t * 1e9))
        bag.write('/motor_states', serialize_message(ms), log_time_ns=int(t * 1e9))
    for h in range(n_hops):
        t0 = h * HOP_PERIOD
        for t, ev, prev, ph in ((t0, 'takeoff', 2, 0), (t0 + 0.5 * HOP_PERIOD, 'touchdown', 0, 1),
                                (t0 + 0.75 * HOP_PERIOD, 'push_off', 1, 2)):
            e = PhaseEvent(leg='leg', hop_index=h + 1, previous_phase=prev, phase=ph, event=ev)
            stamp(e, t)
            bag.write('/phase_events', serialize_message(e), log_time_ns=int(t * 1e9))
        tt = TouchdownTarget(hop_index=h + 1, takeoff_velocity_angle=math.radians(10.0 + h))
        stamp(tt, t0)
        bag.write('/touchdown_target', serialize_message(tt), log_time_ns=int(t0 * 1e9))
        if with_efficiency and h > 0:
            ef = Efficiency(cycle_index=h, cycle_start=t0 - HOP_PERIOD, cycle_duration=HOP_PERIOD,
                            eta_cycle=ETA)
            stamp(ef, t0)
            bag.write('/efficiency', serialize_message(ef), log_time_ns=int(t0 * 1e9))
    if not keep_open:
        bag.close()
    return bag.path


def test_report_numbers_and_figures(tmp_path):
    _write_run(tmp_path / 'bag')
    r = make_report(str(tmp_path / 'bag'), str(tmp_path / 'out'))
    assert r['complete'] and r['hops'] == 6 and r['legs'] == ['leg']
    # apex sampled every 2 ms on a parabola: within the sampling error of the peak
    assert r['apex_median'] == pytest.approx(APEX, abs=1e-4)
    assert r['takeoff_angle_last5_deg'] == pytest.approx(np.mean([11, 12, 13, 14, 15]), abs=1e-9)
    assert r['eta_median'] == pytest.approx(ETA)
    assert r['forward_speed'] == pytest.approx(0.1, rel=1e-9)
    assert r['missing'] == {}
    for f in ('phases.png', 'takeoff_angle.png', 'apex.png', 'eta.png', 'power.png', 'pitch.png'):
        assert os.path.getsize(tmp_path / 'out' / f) > 5000
    page = (tmp_path / 'out' / 'index.html').read_text()
    assert page.count('<img ') == 6


@pytest.mark.parametrize('one_message', [False, True], ids=['separate_streams', 'one_message'])
def test_report_reads_both_state_layouts(tmp_path, one_message):
    """The same run in both layouts gives the same trunk, power and summary numbers."""
    _write_run(tmp_path / 'bag', one_message=one_message)
    s = read_run(str(tmp_path / 'bag'))
    n = int(6 * HOP_PERIOD / 0.002)
    assert s.odom.shape == (n, 5) and s.power.shape == (n, 2)
    t = np.arange(n) * 0.002
    np.testing.assert_allclose(s.odom_t, t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(s.odom[:, 0], 0.1 * s.odom_t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s.odom[:, 3], 0.1, rtol=0, atol=1e-15)
    # P_j = 1 * 0.5 + 2 * (-0.5), P_m = 1 * 0.25 + 2 * 0 [W]
    np.testing.assert_allclose(s.power, np.tile([-0.5, 0.25], (n, 1)), rtol=0, atol=1e-15)
    r = make_report(str(tmp_path / 'bag'), str(tmp_path / 'out'))
    assert r['missing'] == {} and len(r['figures']) == 6
    assert r['hops'] == 6 and r['apex_median'] == pytest.approx(APEX, abs=1e-4)
    assert r['forward_speed'] == pytest.approx(0.1, rel=1e-9)
    assert ('/odom' in r['counts']) is not one_message


def test_report_reads_a_namespaced_system(tmp_path):
    """A bag of a system in ``/robot1`` gives the numbers of the same run in the root
    namespace; a bag of two systems needs the namespace named, and then reads that one.
    """
    from modal_jump.nodes.recording import bag_namespace, topic_names
    _write_run(tmp_path / 'root')
    _write_run(tmp_path / 'ns', namespace='/robot1')
    assert bag_namespace(topic_names(str(tmp_path / 'ns'))) == '/robot1'
    assert bag_namespace(topic_names(str(tmp_path / 'root'))) == ''
    a = make_report(str(tmp_path / 'root'), str(tmp_path / 'out_root'))
    b = make_report(str(tmp_path / 'ns'), str(tmp_path / 'out_ns'))
    for key in ('hops', 'apex_median', 'forward_speed', 'eta_median', 'takeoff_angle_last5_deg',
                'counts', 'missing', 'figures'):
        assert a[key] == b[key], key
    assert a['hops'] == 6 and b['counts']['/odom'] == a['counts']['/odom'] > 0
    both = BagWriter(str(tmp_path / 'both'), chunk_size=1 << 14)
    _write_run(None, namespace='/robot1', bag=both)
    _write_run(None, n_hops=4, namespace='/robot2', bag=both)
    both.close()
    with pytest.raises(ValueError, match=r"several namespaces: \['/robot1', '/robot2'\]"):
        make_report(str(tmp_path / 'both'), str(tmp_path / 'out_both'))
    assert make_report(str(tmp_path / 'both'), str(tmp_path / 'o1'), '/robot1')['hops'] == 6
    assert make_report(str(tmp_path / 'both'), str(tmp_path / 'o2'), '/robot2')['hops'] == 4
    env = dict(os.environ, PYTHONPATH=ROOT)

    def cli(*extra):
        return subprocess.run([sys.executable, '-m', 'modal_jump.cli', 'report',
                               str(tmp_path / 'both'), '--out', str(tmp_path / 'o3'), '--json',
                               *extra], cwd=str(tmp_path), env=env, capture_output=True,
                              text=True, timeout=120)
    r = cli('--namespace', 'robot2')
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)['hops'] == 4
    r = cli()
    assert r.returncode == 2 and 'name it with --namespace' in r.stderr
    r = cli('--namespace', '/robot9')
    assert r.returncode == 2 and "its namespaces: ['/robot1', '/robot2']" in r.stderr
    r = cli('--namespace', '9robot')
    assert r.returncode == 2 and 'not a valid ROS namespace' in r.stderr


def test_report_names_missing_topic_and_reads_truncated_bag(tmp_path):
    path = _write_run(tmp_path / 'bag', with_efficiency=False)
    cut = tmp_path / 'cut'
    cut.mkdir()
    data = open(path, 'rb').read()
    (cut / 'cut_0.mcap').write_bytes(data[:len(data) // 2])   # a killed recorder's file
    env = dict(os.environ, PYTHONPATH=ROOT)
    r = subprocess.run([sys.executable, '-m', 'modal_jump.cli', 'report', str(cut), '--out',
                        str(tmp_path / 'out'), '--json'], cwd=str(tmp_path), env=env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out['complete'] is False
    assert out['missing']['eta.png'] == ['/efficiency']
    assert 'eta.png' not in out['figures'] and 'pitch.png' in out['figures']
    assert 0 < out['counts']['/odom'] < 1200
    human = subprocess.run([sys.executable, '-m', 'modal_jump.cli', 'report', str(cut), '--out',
                            str(tmp_path / 'out2')], cwd=str(tmp_path), env=env,
                           capture_output=True, text=True, timeout=120).stdout
    assert 'not drawn: eta.png (missing /efficiency)' in human


def test_foxglove_layout_panels_and_topics():
    """config/foxglove_layout.json: every panel of the tree is configured, every path names a
    topic of the graph and a field of its message type.
    """
    import re

    from modal_jump.core.package_data import config_path
    from modal_jump.nodes.recording import DEFAULT_TOPICS, in_namespace, message_definition

    doc = json.loads(open(config_path('foxglove_layout.json'), encoding='utf-8').read())

    def leaves(node):
        if isinstance(node, str):
            return [node]
        return leaves(node['first']) + leaves(node['second'])

    types = {in_namespace(t, ''): ty for t, ty in DEFAULT_TOPICS.items()}  # root namespace
    panels = leaves(doc['layout'])
    assert sorted(panels) == sorted(doc['configById'])
    n_paths = 0
    for cfg in doc['configById'].values():
        for p in cfg['paths']:
            m = re.fullmatch(r'(/[a-z_/]+?)(\{[^}]*\})?\.([a-z_.]+)(\[\d+\])?', p['value'])
            assert m, p['value']
            topic, field_path = m.group(1), m.group(3)
            assert topic in types, topic
            text = message_definition(types[topic])
            for name in field_path.split('.'):
                assert re.search(rf'^\S+ {name}\b', text, re.M), (topic, name)
            n_paths += 1
    assert n_paths >= 12
