"""The CDR codec of the 1 kHz messages (modal_jump.nodes.wire) against rclpy's serializer.

rclpy.serialization is the reference: it is the rmw/Fast CDR code every other ROS 2 node
uses.  Encoders must produce bytes that deserialize to the same message; decoders must read
rclpy's bytes to the same values; malformed bytes must raise WireError and nothing else.
Values are compared exactly (the codec copies IEEE doubles, no arithmetic).
"""
import math
import random
import string

import pytest

pytest.importorskip('rclpy')
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension  # noqa: E402

from modal_jump.nodes import wire  # noqa: E402

msgs = pytest.importorskip('modal_jump_msgs.msg')


def _name(rng, max_len=12):
    alphabet = string.ascii_letters + string.digits + '_/äé'
    return ''.join(rng.choice(alphabet) for _ in range(rng.randrange(0, max_len)))


def _doubles(rng, n):
    special = [0.0, -0.0, math.inf, -math.inf, math.nan, 1e-310, 1.7e308]
    return [rng.choice(special) if rng.random() < 0.1 else rng.uniform(-1e3, 1e3)
            for _ in range(n)]


def _random_joint_state(rng):
    m = JointState()
    m.header.stamp.sec = rng.randrange(0, 2 ** 31)
    m.header.stamp.nanosec = rng.randrange(0, 10 ** 9)
    m.header.frame_id = _name(rng)
    n = rng.randrange(0, 7)
    m.name = [_name(rng) for _ in range(n)]
    m.position = _doubles(rng, rng.choice([0, n, rng.randrange(0, 9)]))
    m.velocity = _doubles(rng, rng.choice([0, n, rng.randrange(0, 9)]))
    m.effort = _doubles(rng, rng.choice([0, n, rng.randrange(0, 9)]))
    return m


def _same_floats(a, b):
    a, b = list(a), list(b)
    return len(a) == len(b) and all(
        (math.isnan(x) and math.isnan(y)) or (x == y and math.copysign(1, x) == math.copysign(1, y))
        for x, y in zip(a, b))


def _stamp_ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_joint_state_decode_matches_rclpy_on_random_messages():
    rng = random.Random(1)
    for _ in range(500):
        m = _random_joint_state(rng)
        f = wire.decode_joint_state(serialize_message(m))
        assert f.stamp_ns == _stamp_ns(m.header.stamp)
        assert f.frame_id == m.header.frame_id
        assert list(f.name) == list(m.name)
        for key in ('position', 'velocity', 'effort'):
            assert _same_floats(getattr(f, key), getattr(m, key)), key


def test_joint_state_encoder_round_trips_through_rclpy():
    rng = random.Random(2)
    for _ in range(300):
        m = _random_joint_state(rng)
        enc = wire.JointStateEncoder(m.name, m.header.frame_id)
        b = enc.encode(_stamp_ns(m.header.stamp), m.position, m.velocity, m.effort)
        back = deserialize_message(b, JointState)
        assert back.header == m.header and list(back.name) == list(m.name)
        for key in ('position', 'velocity', 'effort'):
            assert _same_floats(getattr(back, key), getattr(m, key)), key
        # no byte comparison with rclpy's buffer: its alignment bytes are uninitialised and
        # its tail is padded; the payload is never longer than rclpy's
        assert len(b) <= len(serialize_message(m))


def test_odometry_codec_matches_rclpy():
    rng = random.Random(3)
    for _ in range(200):
        m = Odometry()
        m.header.stamp.sec, m.header.stamp.nanosec = rng.randrange(2 ** 31), rng.randrange(10 ** 9)
        m.header.frame_id, m.child_frame_id = _name(rng), _name(rng)
        p, o = m.pose.pose.position, m.pose.pose.orientation
        p.x, p.y, p.z = _doubles(rng, 3)
        o.x, o.y, o.z, o.w = _doubles(rng, 4)
        v, w = m.twist.twist.linear, m.twist.twist.angular
        v.x, v.y, v.z = _doubles(rng, 3)
        w.x, w.y, w.z = _doubles(rng, 3)
        m.pose.covariance = _doubles(rng, 36)
        m.twist.covariance = _doubles(rng, 36)
        f = wire.decode_odometry(serialize_message(m))
        assert f.stamp_ns == _stamp_ns(m.header.stamp)
        assert (f.frame_id, f.child_frame_id) == (m.header.frame_id, m.child_frame_id)
        assert _same_floats(f.position, (p.x, p.y, p.z))
        assert _same_floats(f.orientation, (o.x, o.y, o.z, o.w))
        assert _same_floats(f.linear, (v.x, v.y, v.z))
        assert _same_floats(f.angular, (w.x, w.y, w.z))
        enc = wire.OdometryEncoder(m.header.frame_id, m.child_frame_id)
        back = deserialize_message(
            enc.encode(f.stamp_ns, f.position, f.orientation, f.linear, f.angular), Odometry)
        assert back.header == m.header and back.child_frame_id == m.child_frame_id
        assert _same_floats([back.pose.pose.position.x, back.twist.twist.angular.y],
                            [p.x, w.y])
        # unknown covariance (nav_msgs convention): element 0 is -1, the rest 0
        assert list(back.pose.covariance) == [-1.0] + [0.0] * 35
        assert list(back.twist.covariance) == [-1.0] + [0.0] * 35
        assert _same_floats(wire.decode_odometry(serialize_message(back)).orientation,
                            f.orientation)


def test_contact_state_clock_and_float64_array_encoders():
    rng = random.Random(4)
    for n in range(0, 5):
        feet = [_name(rng) for _ in range(n)]
        contact = [rng.random() < 0.5 for _ in range(n)]
        force = _doubles(rng, n)
        b = wire.ContactStateEncoder(feet, 'base').encode(123_456_789_012, contact, force)
        m = deserialize_message(b, msgs.ContactState)
        assert list(m.foot_names) == feet and list(m.in_contact) == contact
        assert _same_floats(m.normal_force, force) and m.header.frame_id == 'base'
        assert _stamp_ns(m.header.stamp) == 123_456_789_012
        data = _doubles(rng, n)
        a = deserialize_message(wire.Float64ArrayEncoder('joints', n).encode(data),
                                Float64MultiArray)
        assert _same_floats(a.data, data)
        assert a.layout.dim == [MultiArrayDimension(label='joints', size=n, stride=n)]
    c = deserialize_message(wire.encode_time(5_000_000_007), Clock)
    assert (c.clock.sec, c.clock.nanosec) == (5, 7)


def test_big_endian_payload_is_read():
    # A big-endian writer (00 00 header) of JointState: stamp, frame_id '', name ['a'],
    # position [1.5], no velocity/effort.
    import struct
    body = struct.pack('>iI', 3, 4) + struct.pack('>I', 1) + b'\x00' + b'\x00' * 3
    body += struct.pack('>I', 1) + struct.pack('>I', 2) + b'a\x00' + b'\x00' * 2
    body += struct.pack('>I', 1) + b'\x00' * ((-(len(body) + 4)) % 8) + struct.pack('>d', 1.5)
    body += struct.pack('>II', 0, 0)
    f = wire.decode_joint_state(b'\x00\x00\x00\x00' + body)
    assert f.stamp_ns == 3_000_000_004 and f.name == ('a',) and f.position == (1.5,)


def test_malformed_bytes_raise_wire_error_only():
    """Every truncation of valid messages, random bytes, and bit flips: the decoders return
    or raise WireError — never another exception (the nodes count WireError as malformed).
    """
    rng = random.Random(5)
    good = [serialize_message(_random_joint_state(rng)) for _ in range(20)]
    odom = serialize_message(Odometry())
    for b in good:
        end = len(wire.JointStateEncoder(['x']).encode(0))   # shortest possible, a bound
        for cut in range(0, min(len(b), 200)):
            try:
                wire.decode_joint_state(b[:cut])
            except wire.WireError:
                pass
        assert end > 0
    for cut in range(len(odom) - 8):           # every cut that loses payload fails
        with pytest.raises(wire.WireError):
            wire.decode_odometry(odom[:cut])
    n_err = 0
    for _ in range(5000):
        src = rng.choice(good + [odom])
        b = bytearray(src)
        for _ in range(rng.randrange(1, 6)):
            b[rng.randrange(len(b))] = rng.randrange(256)
        if rng.random() < 0.3:
            b = bytearray(rng.randbytes(rng.randrange(0, 80)))
        for dec in (wire.decode_joint_state, wire.decode_odometry):
            try:
                dec(bytes(b))
            except wire.WireError:
                n_err += 1
    assert n_err > 1000            # the fuzz does reach the error paths


def test_truncated_joint_state_names_the_field():
    m = JointState(name=['a', 'b'], position=[1.0, 2.0])
    b = serialize_message(m)
    f = wire.decode_joint_state(b)
    assert f.position == (1.0, 2.0)
    with pytest.raises(wire.WireError, match='position'):
        wire.decode_joint_state(b[:len(b) - 30])
    with pytest.raises(wire.WireError, match='encapsulation'):
        wire.decode_joint_state(b'\x00\x07' + b[2:])


def test_encoders_reject_what_the_message_cannot_hold():
    with pytest.raises(wire.WireError):
        wire.JointStateEncoder(['a']).encode(2 ** 31 * 1_000_000_000, [0.0])
    with pytest.raises(wire.WireError):
        wire.ContactStateEncoder(['a', 'b']).encode(0, [True], [1.0, 2.0])
    with pytest.raises(wire.WireError):
        wire.Float64ArrayEncoder('joints', 4).encode([1.0])


def test_names_cache_never_mixes_streams():
    """The decoder caches the parsed names of the last stream; interleaved streams with
    other names, frame ids or a truncated copy must still decode exactly.
    """
    a = wire.JointStateEncoder(['fore_thigh', 'fore_pulley'])
    b = wire.JointStateEncoder(['fore_thigh', 'fore_pulleyX'], 'f')
    c = wire.JointStateEncoder(['fore_thigh'])
    ba, bb, bc = a.encode(1, [1.0, 2.0]), b.encode(2, [3.0], [4.0]), c.encode(3, [], [], [5.0])
    for _ in range(3):
        assert wire.decode_joint_state(ba) == (1, '', ('fore_thigh', 'fore_pulley'),
                                               (1.0, 2.0), (), ())
        assert wire.decode_joint_state(bb) == (2, 'f', ('fore_thigh', 'fore_pulleyX'),
                                               (3.0,), (4.0,), ())
        assert wire.decode_joint_state(bc) == (3, '', ('fore_thigh',), (), (), (5.0,))
        wire.decode_joint_state(ba)
        with pytest.raises(wire.WireError, match='position'):
            wire.decode_joint_state(ba[:-12])


def test_layout_cache_checks_the_counts():
    """Messages of one stream with the same length but other field counts must not be read
    with the cached layout of another.
    """
    enc = wire.JointStateEncoder(['a', 'b'])
    variants = [([1.0, 2.0], [], []), ([], [1.0, 2.0], []), ([], [], [1.0, 2.0]),
                ([1.0], [2.0], []), ([1.0], [], [2.0]), ([], [1.0], [2.0])]
    msgs = [(enc.encode(7, *v), v) for v in variants]
    for _ in range(3):
        for b, v in msgs:
            f = wire.decode_joint_state(b)
            assert (f.position, f.velocity, f.effort) == tuple(tuple(x) for x in v)
            ref = deserialize_message(b, JointState)
            assert list(ref.position) == v[0] and list(ref.effort) == v[2]
