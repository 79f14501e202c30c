"""MCAP bags: written, read back, counts match, schemas embedded, robust to signals."""
import os
import signal
import subprocess
import sys
import time
import zlib

import numpy as np
import pytest

from modal_jump.nodes.recording import BagWriter, bag_summary, message_definition, read_messages


def _domain(request) -> int:
    # Own domain per test (190..199), stable across runs.
    return 190 + zlib.crc32(request.node.nodeid.encode()) % 10


def test_message_definition_is_complete_rosbag2_style():
    text = message_definition('modal_jump_msgs/msg/PhaseEvent')
    assert text.startswith('# A transition')
    sep = '=' * 80
    assert f'{sep}\nMSG: std_msgs/msg/Header\n' in text
    assert f'{sep}\nMSG: builtin_interfaces/msg/Time\n' in text
    # Each dependency once.
    assert text.count('MSG: ') == 2
    odom = message_definition('nav_msgs/msg/Odometry')
    for dep in ('geometry_msgs/msg/PoseWithCovariance', 'geometry_msgs/msg/Point',
                'geometry_msgs/msg/Quaternion', 'geometry_msgs/msg/Vector3'):
        assert odom.count(f'MSG: {dep}\n') == 1


def test_bag_written_and_read_back(tmp_path):
    from rclpy.serialization import serialize_message
    from modal_jump_msgs.msg import PhaseEvent
    from sensor_msgs.msg import JointState

    bag = BagWriter(str(tmp_path / 'bag'), chunk_size=4096)
    bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    bag.add_topic('/phase_events', 'modal_jump_msgs/msg/PhaseEvent')
    rng = np.random.default_rng(1)
    sent = []
    for i in range(300):
        m = JointState(name=['a', 'b'], position=rng.normal(size=2).tolist())
        m.header.stamp.sec, m.header.stamp.nanosec = i, 7
        bag.write('/joint_states', serialize_message(m), log_time_ns=i)
        sent.append(list(m.position))
        if i % 50 == 0:
            bag.write('/phase_events', serialize_message(PhaseEvent(hop_index=i, event='takeoff')),
                      log_time_ns=i)
            bag.flush()
    bag.close()
    s = bag_summary(str(tmp_path / 'bag'))
    assert s.complete
    assert s.counts == {'/joint_states': 300, '/phase_events': 6}
    assert s.types['/phase_events'] == 'modal_jump_msgs/msg/PhaseEvent'
    assert s.message_encodings['/joint_states'] == 'cdr'
    enc, text = s.schemas['modal_jump_msgs/msg/PhaseEvent']
    assert enc == 'ros2msg' and 'MSG: std_msgs/msg/Header' in text
    got = [list(m.message.position) for m in read_messages(bag.path, ['/joint_states'])]
    np.testing.assert_array_equal(got, sent)
    ev = [m.message for m in read_messages(bag.path, ['/phase_events'])]
    assert [e.hop_index for e in ev] == [0, 50, 100, 150, 200, 250]
    assert ev[0].event == 'takeoff'
    meta = (tmp_path / 'bag' / 'metadata.yaml').read_text()
    assert 'message_count: 306' in meta and 'storage_identifier: mcap' in meta


def _spawn_recorder(tmp_path, domain, extra=()):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    out = str(tmp_path / 'bag')
    cmd = [sys.executable, '-m', 'modal_jump.nodes.recorder_node', '--ros-args',
           '-p', 'topics:=[/test_chatter]', '-p', f'output:={out}',
           '-p', 'flush_period:=0.05', '-p', 'diagnostics_period:=0.05', *extra]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    return proc, out


class _Publisher:
    """A test-side node that publishes JointState on /test_chatter and reads /diagnostics."""

    def __init__(self, domain):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from modal_jump.nodes.qos import DIAGNOSTICS_QOS
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node('test_publisher', context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.pub = self.node.create_publisher(
            JointState, '/test_chatter',
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        self.recorded = -1
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._diag, DIAGNOSTICS_QOS)
        self.JointState = JointState

    def _diag(self, msg):
        for st in msg.status:
            if st.name == 'recorder_node':
                self.recorded = int({kv.key: kv.value for kv in st.values}['messages'])

    def wait(self, cond, timeout=30.0):
        deadline = time.monotonic() + timeout
        while not cond():
            assert time.monotonic() < deadline, f'condition not met in time (recorded={self.recorded})'
            self.ex.spin_once(timeout_sec=0.05)

    def publish(self, n, start=0):
        for i in range(start, start + n):
            m = self.JointState(name=['j'], position=[float(i)])
            m.header.stamp.sec = i
            self.pub.publish(m)

    def close(self):
        import rclpy
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.mark.ros
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signal_leaves_complete_bag_with_all_received(tmp_path, request, sig):
    domain = _domain(request)
    proc, out = _spawn_recorder(tmp_path, domain)
    pub = _Publisher(domain)
    try:
        pub.wait(lambda: pub.pub.get_subscription_count() > 0 and pub.recorded >= 0)
        pub.publish(400)
        pub.wait(lambda: pub.recorded == 400)
        proc.send_signal(sig)
        assert proc.wait(timeout=30) == 0
    finally:
        pub.close()
        if proc.poll() is None:
            proc.kill()
    s = bag_summary(out)
    assert s.complete, 'summary/footer missing after a clean signal'
    assert s.counts['/test_chatter'] == 400
    got = [m.message.position[0] for m in read_messages(out, ['/test_chatter'])]
    np.testing.assert_array_equal(got, np.arange(400.0))


@pytest.mark.ros
def test_sigkill_keeps_everything_flushed(tmp_path, request):
    domain = _domain(request)
    proc, out = _spawn_recorder(tmp_path, domain)
    pub = _Publisher(domain)
    try:
        pub.wait(lambda: pub.pub.get_subscription_count() > 0 and pub.recorded >= 0)
        pub.publish(250)
        pub.wait(lambda: pub.recorded == 250)
        path = os.path.join(out, 'bag_0.mcap')
        # Flushed within flush_period (0.05 s): wait until the file on disk holds all 250.
        pub.wait(lambda: bag_summary(path).counts.get('/test_chatter', 0) == 250)
        proc.kill()
        proc.wait(timeout=30)
    finally:
        pub.close()
        if proc.poll() is None:
            proc.kill()
    s = bag_summary(out)
    assert not s.complete
    assert s.counts['/test_chatter'] == 250
    got = [m.message.position[0] for m in read_messages(out, ['/test_chatter'])]
    np.testing.assert_array_equal(got, np.arange(250.0))


@pytest.mark.ros
def test_cli_record_duration(tmp_path, request):
    domain = _domain(request)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    out = str(tmp_path / 'clibag')
    r = subprocess.run([sys.executable, '-m', 'modal_jump.cli', 'record', '--topics',
                        '/phase_events', '--output', out, '--duration', '0.5', '--json'],
                       env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    import json
    payload = json.loads(r.stdout.strip().splitlines()[-1])
    # No publisher of /phase_events in this domain: as rosbag2, the topic (its QoS, its type
    # hash) is only added to the bag once a publisher offers it.
    assert payload['complete'] and payload['counts'] == {}
