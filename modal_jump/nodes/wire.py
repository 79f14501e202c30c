"""CDR (XCDR1) encoding and decoding of the 1 kHz messages, without rclpy's conversion.

At 1 kHz the conversion between a serialized message and a Python message object costs
more than the control law: rclpy deserialises ``nav_msgs/Odometry`` in ~36 µs (two 36-double
covariances become Python arrays) and ``sensor_msgs/JointState`` in ~11 µs, per reader.  The
nodes therefore subscribe the hot topics with ``raw=True`` and publish pre-encoded bytes; this
module is the one place that knows the wire layout.

Layout (OMG CDR as used by Fast DDS / rmw for ROS 2 messages, "XCDR1"): a 4-byte
encapsulation header (``00 01 00 00`` little endian, ``00 00 00 00`` big endian), then the
fields in declaration order; every primitive is aligned to its size *relative to the first
byte after the header*; a string is ``uint32 length`` (including the terminating NUL), the
bytes, NUL; a sequence is ``uint32 count`` and the elements (no alignment when empty); fixed
arrays have no count.  Trailing bytes after the last field are ignored (rmw pads buffers).

Every decoder raises :class:`WireError` (a ``ValueError``) on anything it cannot parse
(truncated buffer, unknown encapsulation, counts beyond the buffer, string without NUL,
invalid UTF-8) and nothing else; the values are *not* range-checked here (that is the
readers' job, :class:`modal_jump.nodes.inputs.JointStateReader`).  Checked in
``test/test_wire.py`` against ``rclpy.serialization`` on random messages, and by fuzzing.
"""
from __future__ import annotations

import struct
from typing import NamedTuple, Sequence

__all__ = [
    'WireError', 'JointStateFields', 'OdometryFields', 'decode_joint_state', 'decode_odometry',
    'JointStateEncoder', 'OdometryEncoder', 'ContactStateEncoder', 'Float64ArrayEncoder',
    'encode_time', 'split_stamp',
]

_LE = b'\x00\x01\x00\x00'
_BE = b'\x00\x00\x00\x00'
#: [ns] builtin_interfaces/Time: int32 sec, uint32 nanosec
_SEC_MAX = 2 ** 31 - 1


class WireError(ValueError):
    """A serialized message could not be decoded (or a value cannot be encoded)."""


class JointStateFields(NamedTuple):
    """``sensor_msgs/JointState`` as plain values (tuples in message order)."""

    stamp_ns: int
    frame_id: str
    name: tuple
    position: tuple
    velocity: tuple
    effort: tuple


class OdometryFields(NamedTuple):
    """``nav_msgs/Odometry`` without the covariances."""

    stamp_ns: int
    frame_id: str
    child_frame_id: str
    position: tuple       # (x, y, z) [m]
    orientation: tuple    # (x, y, z, w)
    linear: tuple         # body-frame linear velocity (x, y, z) [m/s]
    angular: tuple        # body-frame angular velocity (x, y, z) [rad/s]


# --------------------------------------------------------------------------- decoding
_STRUCTS: dict = {}


def _struct(fmt: str) -> struct.Struct:
    s = _STRUCTS.get(fmt)
    if s is None:
        s = _STRUCTS[fmt] = struct.Struct(fmt)
    return s


def _endian(buf) -> str:
    if len(buf) < 4:
        raise WireError(f'truncated message: {len(buf)} bytes, no encapsulation header')
    head = bytes(buf[:2])
    if head == b'\x00\x01':
        return '<'
    if head == b'\x00\x00':
        return '>'
    raise WireError(f'unsupported CDR encapsulation 0x{head.hex()} (plain CDR expected)')


class _Reader:
    """Cursor over one payload; offsets are relative to the byte after the header."""

    __slots__ = ('buf', 'e', 'pos', 'end')

    def __init__(self, buf):
        self.e = _endian(buf)
        self.buf = buf
        self.pos = 4
        self.end = len(buf)

    def _align(self, n: int) -> None:
        self.pos += (-(self.pos - 4)) % n

    def _need(self, n: int, what: str) -> None:
        if self.pos + n > self.end:
            raise WireError(f'truncated message: {what} needs {n} bytes at offset '
                            f'{self.pos - 4}, {self.end - self.pos} left')

    def u32(self, what: str) -> int:
        self._align(4)
        self._need(4, what)
        (v,) = _struct(self.e + 'I').unpack_from(self.buf, self.pos)
        self.pos += 4
        return v

    def stamp_ns(self) -> int:
        self._align(4)
        self._need(8, 'header.stamp')
        sec, nsec = _struct(self.e + 'iI').unpack_from(self.buf, self.pos)
        self.pos += 8
        return sec * 1_000_000_000 + nsec

    def string(self, what: str) -> str:
        n = self.u32(what)
        if n == 0:
            return ''
        self._need(n, what)
        p = self.pos
        if self.buf[p + n - 1] != 0:
            raise WireError(f'{what}: string without terminating NUL')
        try:
            s = bytes(self.buf[p:p + n - 1]).decode('utf-8')
        except UnicodeDecodeError as exc:
            raise WireError(f'{what}: invalid UTF-8 ({exc.reason})') from None
        self.pos = p + n
        return s

    def strings(self, what: str) -> tuple:
        n = self.u32(what)
        # each string takes >= 4 bytes (its length): a count beyond that is corrupt
        if 4 * n > self.end - self.pos:
            raise WireError(f'truncated message: {what} has {n} entries, '
                            f'{self.end - self.pos} bytes left')
        return tuple(self.string(what) for _ in range(n))

    def doubles(self, what: str, n: int | None = None) -> tuple:
        if n is None:
            n = self.u32(what)
        if n == 0:
            return ()
        self._align(8)
        self._need(8 * n, what)
        v = _struct(f'{self.e}{n}d').unpack_from(self.buf, self.pos)
        self.pos += 8 * n
        return v


#: the last names seen: [frame_id + names bytes, frame_id, names,
#: {message length: (whole-message struct, counts)}].  The names of a state stream never change, so
#: the strings are parsed once and then only compared; the fields of a message of the same
#: length and counts come out of one struct unpack.
_names_cache: list = [b'', '', (), {}]


def _fields_struct(end: int, counts) -> struct.Struct:
    """Struct for stamp + (count, doubles) x 3 of a JointState whose names end at ``end``
    (buffer offset), skipping the frame_id/names bytes.
    """
    lay = _Layout(0)
    lay.fmt.append('iI')
    lay.off = 8
    lay.fmt.append(f'{end - 4 - 8}x')
    lay.off = end - 4
    for n in counts:
        lay.u32()
        lay.doubles(n)
    return lay.struct()


def decode_joint_state(buf) -> JointStateFields:
    """Decode a serialized ``sensor_msgs/JointState`` (or a motor command of that type).

    Raises
    ------
    WireError
        The bytes are not a JointState this decoder can read.
    """
    c = _names_cache
    region = c[0]
    if region and buf[:2] == b'\x00\x01' and buf.startswith(region, 12):
        full = c[3].get(len(buf))
        if full is not None:
            # A layout seen before (same names and length): one unpack, counts checked.
            v = full[0].unpack_from(buf, 4)
            n_p, n_v, n_e = full[1]
            i = 2
            if v[i] == n_p:
                pos = v[i + 1:i + 1 + n_p]
                i += 1 + n_p
                if v[i] == n_v:
                    vel = v[i + 1:i + 1 + n_v]
                    i += 1 + n_v
                    if v[i] == n_e:
                        return JointStateFields(v[0] * 1_000_000_000 + v[1], c[1], c[2], pos,
                                                vel, v[i + 1:i + 1 + n_e])
    r = _Reader(buf)
    stamp = r.stamp_ns()
    frame = r.string('header.frame_id')
    name = r.strings('name')
    end = r.pos
    f = JointStateFields(stamp, frame, name, r.doubles('position'), r.doubles('velocity'),
                         r.doubles('effort'))
    if r.e == '<':
        # remember the names, and this message's layout for one-unpack decoding
        region = bytes(buf[12:end])
        if region != c[0]:
            c[0], c[1], c[2], c[3] = region, frame, name, {}
        if len(c[3]) < 8:
            counts = (len(f.position), len(f.velocity), len(f.effort))
            c[3][len(buf)] = (_fields_struct(end, counts), counts)
    return f


def decode_odometry(buf) -> OdometryFields:
    """Decode a serialized ``nav_msgs/Odometry`` (covariances skipped, but must be present).

    Raises
    ------
    WireError
        The bytes are not an Odometry this decoder can read.
    """
    r = _Reader(buf)
    stamp = r.stamp_ns()
    frame = r.string('header.frame_id')
    child = r.string('child_frame_id')
    # pose.pose (3 + 4), pose.covariance (36), twist.twist (3 + 3), twist.covariance (36):
    # 85 contiguous doubles
    v = r.doubles('pose/twist', 85)
    return OdometryFields(stamp, frame, child, v[0:3], v[3:7], v[43:46], v[46:49])


# --------------------------------------------------------------------------- encoding
def split_stamp(stamp_ns: int) -> tuple[int, int]:
    """Nanoseconds -> (sec, nanosec) of ``builtin_interfaces/Time``."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    if not -2 ** 31 <= sec <= _SEC_MAX:
        raise WireError(f'stamp {stamp_ns} ns outside the int32 seconds of builtin Time')
    return sec, nsec


def _string_bytes(s: str, offset: int) -> tuple[bytes, int]:
    """CDR bytes of string ``s`` starting at payload ``offset`` (alignment padding first)."""
    pad = (-offset) % 4
    data = s.encode('utf-8') + b'\x00'
    out = b'\x00' * pad + struct.pack('<I', len(data)) + data
    return out, offset + len(out)


class _Layout:
    """Builds a ``struct`` format for a payload whose variable part is known."""

    def __init__(self, offset: int):
        self.fmt = ['<']
        self.off = offset

    def raw(self, data: bytes) -> None:
        self.fmt.append(f'{len(data)}s')
        self.off += len(data)

    def pad(self, n: int) -> None:
        p = (-self.off) % n
        if p:
            self.fmt.append(f'{p}x')
            self.off += p

    def u32(self) -> None:
        self.pad(4)
        self.fmt.append('I')
        self.off += 4

    def doubles(self, n: int) -> None:
        if n:
            self.pad(8)
            self.fmt.append(f'{n}d')
            self.off += 8 * n

    def bools(self, n: int) -> None:
        if n:
            self.fmt.append(f'{n}?')
            self.off += n

    def struct(self) -> struct.Struct:
        return struct.Struct(''.join(self.fmt))


def _prefix(frame_id: str, strings: Sequence[Sequence[str]] = (), plain: Sequence[str] = ()):
    """Bytes after the stamp: frame_id, then each string sequence (count + strings), then
    each plain string; returns (bytes, payload offset after them).
    """
    out, off = _string_bytes(frame_id, 8)
    for seq in strings:
        pad = (-off) % 4
        out += b'\x00' * pad + struct.pack('<I', len(seq))
        off += pad + 4
        for s in seq:
            b, off2 = _string_bytes(s, off)
            out += b
            off = off2
    for s in plain:
        b, off2 = _string_bytes(s, off)
        out += b
        off = off2
    return out, off


def encode_time(stamp_ns: int) -> bytes:
    """``rosgraph_msgs/Clock`` (one ``builtin_interfaces/Time``)."""
    return _LE + struct.pack('<iI', *split_stamp(stamp_ns))


class JointStateEncoder:
    """Serialized ``sensor_msgs/JointState`` for fixed joint ``names`` and ``frame_id``.

    ``encode(stamp_ns, position, velocity=(), effort=())`` returns the bytes rmw would
    produce (little endian); the struct for each combination of field lengths is built once.
    """

    def __init__(self, names: Sequence[str], frame_id: str = ''):
        self.names = tuple(str(n) for n in names)
        self._prefix, self._off = _prefix(frame_id, (self.names,))
        self._structs: dict = {}

    def _layout(self, n_p: int, n_v: int, n_e: int) -> struct.Struct:
        lay = _Layout(0)
        lay.fmt.append('iI')
        lay.off = 8
        lay.raw(self._prefix)
        for n in (n_p, n_v, n_e):
            lay.u32()
            lay.doubles(n)
        s = self._structs[(n_p, n_v, n_e)] = lay.struct()
        return s

    def encode(self, stamp_ns: int, position=(), velocity=(), effort=()) -> bytes:
        key = (len(position), len(velocity), len(effort))
        s = self._structs.get(key) or self._layout(*key)
        sec, nsec = split_stamp(stamp_ns)
        return _LE + s.pack(sec, nsec, self._prefix, key[0], *position, key[1], *velocity,
                            key[2], *effort)


#: first element of an unknown covariance (nav_msgs / sensor_msgs convention); the rest 0
UNKNOWN_COVARIANCE = -1.0


class OdometryEncoder:
    """Serialized ``nav_msgs/Odometry`` with fixed frame ids and unknown covariances.

    Pose and twist covariance are "unknown" in the nav_msgs / sensor_msgs convention: element
    0 is :data:`UNKNOWN_COVARIANCE` (-1), the other 35 are 0.  The bridge's odometry is the
    simulator's ground truth; it has no uncertainty model, and an all-zero matrix would
    claim an exact measurement in every coordinate, the unsimulated ones included.
    """

    def __init__(self, frame_id: str = 'odom', child_frame_id: str = 'trunk'):
        prefix, off = _prefix(frame_id, plain=(child_frame_id,))
        lay = _Layout(0)
        lay.fmt.append('iI')
        lay.off = 8
        lay.raw(prefix)
        lay.pad(8)
        self._prefix = prefix
        head = lay.struct()
        self._head_fmt = head.format
        # pose (7), covariance[0], 35 zeros; twist (6), covariance[0], 35 zeros
        self._s = struct.Struct(head.format + '7dd280x6dd280x')

    def encode(self, stamp_ns: int, position, orientation, linear, angular) -> bytes:
        sec, nsec = split_stamp(stamp_ns)
        return _LE + self._s.pack(sec, nsec, self._prefix, *position, *orientation,
                                  UNKNOWN_COVARIANCE, *linear, *angular, UNKNOWN_COVARIANCE)


class ContactStateEncoder:
    """Serialized ``modal_jump_msgs/ContactState`` for fixed ``foot_names``."""

    def __init__(self, foot_names: Sequence[str], frame_id: str = ''):
        self.foot_names = tuple(foot_names)
        prefix, _ = _prefix(frame_id, (self.foot_names,))
        n = len(self.foot_names)
        lay = _Layout(0)
        lay.fmt.append('iI')
        lay.off = 8
        lay.raw(prefix)
        lay.u32()
        lay.bools(n)
        lay.u32()
        lay.doubles(n)
        self._prefix = prefix
        self._n = n
        self._s = lay.struct()

    def encode(self, stamp_ns: int, in_contact, normal_force) -> bytes:
        n = self._n
        if len(in_contact) != n or len(normal_force) != n:
            raise WireError(f'contact state: {len(in_contact)} / {len(normal_force)} values '
                            f'for {n} feet')
        sec, nsec = split_stamp(stamp_ns)
        return _LE + self._s.pack(sec, nsec, self._prefix, n, *map(bool, in_contact), n,
                                  *normal_force)


class Float64ArrayEncoder:
    """Serialized ``std_msgs/Float64MultiArray`` with one dimension ``label`` of ``size``."""

    def __init__(self, label: str, size: int):
        out = struct.pack('<I', 1)                    # layout.dim: one MultiArrayDimension
        b, off = _string_bytes(label, 4)
        out += b
        pad = (-off) % 4
        out += b'\x00' * pad + struct.pack('<III', size, size, 0)   # size, stride, data_offset
        off += pad + 12
        lay = _Layout(0)
        lay.raw(out)
        lay.off = off
        lay.u32()
        lay.doubles(size)
        self._prefix = out
        self._n = int(size)
        self._s = lay.struct()

    def encode(self, data) -> bytes:
        if len(data) != self._n:
            raise WireError(f'Float64MultiArray: {len(data)} values for size {self._n}')
        return _LE + self._s.pack(self._prefix, self._n, *data)
