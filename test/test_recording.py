"""MCAP bags: written, read back, counts match, schemas embedded, robust to signals."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import ros_domains
from modal_jump.nodes.recording import BagWriter, bag_summary, message_definition, read_messages


DOMAINS = ros_domains.block(__name__)


def _domain(request) -> int:
    # Own domain per test, stable across runs (the block's last ids: the two peer tests).
    return ros_domains.pick(__name__, request.node.nodeid, DOMAINS[:5])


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
    # No publisher of /phase_events in this domain: the bag is written, and exit status 1
    # says that a topic asked for recorded nothing.
    assert r.returncode == 1, r.stderr
    assert r.stderr.splitlines()[-1] == ('modal-jump record: recorded nothing on '
                                         '/phase_events (no publisher)')
    import json
    payload = json.loads(r.stdout.strip().splitlines()[-1])
    # As rosbag2, the topic (its QoS, its type hash) is only added to the bag once a
    # publisher offers it.
    assert payload['complete'] and payload['counts'] == {}


# --------------------------------------------------------------------------- QoS and losses
class _Peer:
    """Test-side node: publishers of any QoS, and the recorder's /diagnostics values."""

    def __init__(self, domain):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from modal_jump.nodes.qos import DIAGNOSTICS_QOS
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node('test_peer', context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.status = {}
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._diag,
                                      DIAGNOSTICS_QOS)

    def _diag(self, msg):
        for st in msg.status:
            if st.name == 'recorder_node':
                self.status = {kv.key: kv.value for kv in st.values}
                self.status['level'] = int.from_bytes(st.level, 'little') \
                    if isinstance(st.level, bytes) else int(st.level)

    def wait(self, cond, timeout=60.0, what=''):
        deadline = time.monotonic() + timeout
        while not cond():
            assert time.monotonic() < deadline, f'{what} not met in time: {self.status}'
            self.ex.spin_once(timeout_sec=0.02)

    def close(self):
        import rclpy
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def _recorder(tmp_path, domain, topics):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    out = str(tmp_path / 'bag')
    cmd = [sys.executable, '-m', 'modal_jump.nodes.recorder_node', '--ros-args',
           '-p', f'topics:=[{",".join(topics)}]', '-p', f'output:={out}',
           '-p', 'diagnostics_period:=0.1', '-p', 'discovery_period:=0.05']
    log = open(tmp_path / 'recorder.log', 'wb')
    return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT), out, log


def _qos(reliable, latched=False, depth=10):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=depth, reliability=(ReliabilityPolicy.RELIABLE if reliable
                                                else ReliabilityPolicy.BEST_EFFORT),
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


def _metadata_topics(bag_dir):
    import yaml
    with open(os.path.join(bag_dir, 'metadata.yaml'), encoding='utf-8') as fh:
        info = yaml.safe_load(fh)['rosbag2_bagfile_information']
    assert info['version'] == 9
    return {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}


def test_topic_record_counts_publication_sequence_gaps():
    from modal_jump.nodes.recorder_node import TopicRecord
    rec = TopicRecord('/t')
    for seq in (1, 2, 3, 6, 7, 9, None, 10):
        rec.sequence(seq)
    assert rec.lost == 3            # 4, 5 and 8
    rec.sequence(1)                 # a restarted publisher starts again: no loss
    rec.sequence(2)
    assert rec.lost == 3
    rec.lost_known = False          # several publishers: sequences interleave, not counted
    rec.sequence(50)
    assert rec.lost == 3


@pytest.mark.ros
@pytest.mark.slow
def test_reliable_topic_loses_nothing_under_cpu_load(tmp_path, request):
    """N numbered states at 1 kHz on ``/joint_states`` from a publisher with the bridge's
    profile (reliable keep-last 10) while two busy processes load the CPU: the bag holds all
    N in order and the recorder reports 0 lost.  The QoS it recorded is each publisher's: a
    transient-local sample published before the recorder started is in the bag, a
    best-effort topic is recorded (a reliable request would not match it); type hashes are
    RIHS01 and equal to the types'.
    """
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String, UInt32
    from modal_jump.nodes.qos import STATE_PUB_QOS
    from modal_jump.nodes.recording import bag_summary, parse_qos_profiles, type_hash
    n_msgs = 2000
    domain = DOMAINS[5]
    burners = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(2)]
    peer = _Peer(domain)
    latched = peer.node.create_publisher(String, '/latched', _qos(True, latched=True, depth=1))
    latched.publish(String(data='published before the recorder started'))
    states = peer.node.create_publisher(JointState, '/joint_states', STATE_PUB_QOS)
    sampled = peer.node.create_publisher(UInt32, '/sampled', _qos(False))
    proc, out, log = _recorder(tmp_path, domain, ['/joint_states', '/latched', '/sampled'])
    try:
        peer.wait(lambda: peer.status.get('topics') == '3', what='3 topics subscribed')
        assert peer.status['/joint_states.qos'] == 'reliable/volatile'
        assert peer.status['/latched.qos'] == 'reliable/transient_local'
        assert peer.status['/sampled.qos'] == 'best_effort/volatile'
        peer.wait(lambda: states.get_subscription_count() == 1, what='matched')
        msg = JointState(name=['j'], position=[0.0])
        t0 = time.monotonic()
        for i in range(n_msgs):
            time.sleep(max(0.0, t0 + 1e-3 * i - time.monotonic()))   # the publisher's 1 kHz
            msg.header.stamp.nanosec = i
            msg.position[0] = float(i)
            states.publish(msg)
            if i % 10 == 0:
                sampled.publish(UInt32(data=i))
        peer.wait(lambda: peer.status.get('/joint_states.received') == str(n_msgs),
                  what=f'{n_msgs} received')
        assert peer.status['/joint_states.lost'] == '0'
        assert peer.status['/joint_states.written'] == str(n_msgs)
        assert peer.status['level'] == 0
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0
    finally:
        for b in burners:
            b.kill()
            b.wait()
        peer.close()
        if proc.poll() is None:
            proc.kill()
        log.close()
    got = [m.message.position[0] for m in read_messages(out, ['/joint_states'])]
    np.testing.assert_array_equal(got, np.arange(n_msgs, dtype=float))
    latched_msgs = [m.message.data for m in read_messages(out, ['/latched'])]
    assert latched_msgs == ['published before the recorder started']
    s = bag_summary(out)
    assert s.complete and s.counts['/sampled'] > 0
    meta = _metadata_topics(out)
    expect = {'/joint_states': ('reliable', 'volatile', 'sensor_msgs/msg/JointState'),
              '/latched': ('reliable', 'transient_local', 'std_msgs/msg/String'),
              '/sampled': ('best_effort', 'volatile', 'std_msgs/msg/UInt32')}
    for topic, (rel, dur, typ) in expect.items():
        tm = meta[topic]['topic_metadata']
        assert tm['type'] == typ
        for profiles in (tm['offered_qos_profiles'],
                         parse_qos_profiles(s.channel_metadata[topic]['offered_qos_profiles'])):
            assert len(profiles) == 1
            assert (profiles[0]['reliability'], profiles[0]['durability']) == (rel, dur)
            assert profiles[0]['deadline'] == {'sec': 9223372036, 'nsec': 854775807}
        h = tm['type_description_hash']
        assert len(h) == 7 + 64 and h.startswith('RIHS01_') and int(h[7:], 16) >= 0
        assert h == type_hash(typ) == s.channel_metadata[topic]['topic_type_hash']
    assert meta['/joint_states']['message_count'] == n_msgs


@pytest.mark.ros
def test_late_best_effort_publisher_resubscribes_and_both_are_recorded(tmp_path, request):
    """A reliable publisher first, then a best-effort one on the same topic: the recorder
    subscribes again best effort (else it would never match the second), records both,
    and the metadata lists both offered profiles; loss is ``unknown`` with two publishers.
    """
    from std_msgs.msg import UInt32
    from modal_jump.nodes.recording import bag_summary, parse_qos_profiles
    domain = DOMAINS[6]
    peer = _Peer(domain)
    first = peer.node.create_publisher(UInt32, '/mixed', _qos(True))
    proc, out, log = _recorder(tmp_path, domain, ['/mixed'])
    try:
        peer.wait(lambda: peer.status.get('/mixed.qos') == 'reliable/volatile'
                  and first.get_subscription_count() == 1, what='reliable subscription')
        for i in range(20):
            first.publish(UInt32(data=i))
        peer.wait(lambda: peer.status.get('/mixed.received') == '20', what='20 received')
        second = peer.node.create_publisher(UInt32, '/mixed', _qos(False))
        peer.wait(lambda: peer.status.get('/mixed.qos') == 'best_effort/volatile'
                  and second.get_subscription_count() == 1
                  and first.get_subscription_count() == 1, what='best-effort subscription')
        assert peer.status['/mixed.resubscribed'] == '1'
        assert peer.status['/mixed.lost'] == 'unknown'
        for i in range(100, 110):
            second.publish(UInt32(data=i))
        peer.wait(lambda: peer.status.get('/mixed.received') == '30', what='30 received')
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0
    finally:
        peer.close()
        if proc.poll() is None:
            proc.kill()
        log.close()
    assert [m.message.data for m in read_messages(out, ['/mixed'])] == \
        list(range(20)) + list(range(100, 110))
    tm = _metadata_topics(out)['/mixed']['topic_metadata']
    assert sorted(p['reliability'] for p in tm['offered_qos_profiles']) == \
        ['best_effort', 'reliable']
    # The channel was written when the first publisher was seen.
    channel = parse_qos_profiles(bag_summary(out).channel_metadata['/mixed']
                                 ['offered_qos_profiles'])
    assert [p['reliability'] for p in channel] == ['reliable']
