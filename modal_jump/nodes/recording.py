"""MCAP bags that rosbag2 reads: writing serialized messages and reading them back.

Layout (as ``ros2 bag record -s mcap``)::

    <bag_dir>/<name>_0.mcap     profile "ros2", schema encoding "ros2msg", message encoding "cdr"
    <bag_dir>/metadata.yaml     written on a clean close (rosbag2 bag information, version 8)

Schemas are the *complete* message definitions (rosbag2's ``ros2msg`` encoding): the type's
``.msg`` text first, then every dependency preceded by a line of 80 ``=`` and
``MSG: pkg/msg/Type``; custom types (``modal_jump_msgs``) are embedded the same way, so
a reader needs no installed packages.

Writing uses :class:`mcap.writer.Writer` with the profile, schema and message encodings that
:class:`mcap_ros2.writer.Writer` sets, but takes the CDR bytes the subscription received
(``raw=True``) instead of re-encoding a Python object: what is recorded is byte-for-byte
what was on the wire, and the recorder does no per-message Python encoding at 1 kHz.

Crash safety: :meth:`BagWriter.flush` closes the open chunk and flushes the file, so after
a SIGKILL only data since the last flush is lost; :func:`read_messages` reads such a
truncated file up to its last complete record.

Reading needs no rclpy (``mcap`` + ``mcap_ros2`` decoders).
"""
from __future__ import annotations

import io
import os
import re
import sys
import time
from dataclasses import dataclass, field
from typing import Iterable, Iterator

from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer as McapWriter

__all__ = [
    'message_definition', 'BagWriter', 'BagMessage', 'ReadStats', 'read_messages', 'bag_summary',
    'find_bag_file', 'recover_bag', 'RecoveredBag', 'DEFAULT_TOPICS',
]

#: topic -> type of the ROS graph (docs/ARCHITECTURE.md, TOPICS table); recorded by default
DEFAULT_TOPICS = {
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/motor_states': 'sensor_msgs/msg/JointState',
    '/odom': 'nav_msgs/msg/Odometry',
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/ground_truth/contacts': 'modal_jump_msgs/msg/ContactState',
    '/motor_commands': 'sensor_msgs/msg/JointState',
    '/stance_control/commands': 'std_msgs/msg/Float64MultiArray',
    '/phase_events': 'modal_jump_msgs/msg/PhaseEvent',
    '/touchdown_target': 'modal_jump_msgs/msg/TouchdownTarget',
    '/mode_state': 'modal_jump_msgs/msg/ModeState',
    '/efficiency': 'modal_jump_msgs/msg/Efficiency',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}

_PRIMITIVES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'))
_DELIM = '=' * 80


def _share_dirs() -> list[str]:
    dirs = []
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            dirs.append(os.path.join(prefix, 'share'))
    dirs.append(os.path.join(sys.prefix, 'share'))
    seen, out = set(), []
    for d in dirs:
        if d not in seen:
            seen.add(d)
            out.append(d)
    return out


def _normalise(type_name: str, context_pkg: str | None = None) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` (or bare ``Type`` inside ``context_pkg``) -> ``pkg/msg/Type``."""
    parts = type_name.split('/')
    if len(parts) == 3:
        return type_name
    if len(parts) == 2:
        return f'{parts[0]}/msg/{parts[1]}'
    if len(parts) == 1 and context_pkg:
        if type_name == 'Header':  # ROS 1 habit that rosidl also accepts
            return 'std_msgs/msg/Header'
        return f'{context_pkg}/msg/{type_name}'
    raise ValueError(f'invalid message type name {type_name!r}')


def _msg_text(type_name: str, share_dirs: list[str]) -> str:
    pkg, _, name = type_name.split('/')
    for d in share_dirs:
        path = os.path.join(d, pkg, 'msg', name + '.msg')
        if os.path.isfile(path):
            with open(path, encoding='utf-8') as fh:
                return fh.read()
    raise FileNotFoundError(f'{type_name}: no {name}.msg under share/{pkg}/msg in '
                            f'{", ".join(share_dirs)}')


_FIELD_TYPE = re.compile(r'^\s*([A-Za-z_][\w/]*)(?:<=\d+)?(?:\[[^\]]*\])?\s+\w')


def _dependencies(text: str, pkg: str) -> list[str]:
    deps = []
    for line in text.splitlines():
        line = line.split('#', 1)[0]
        m = _FIELD_TYPE.match(line)
        if not m:
            continue
        base = m.group(1)
        if base in _PRIMITIVES:
            continue
        # "uint8 FLIGHT=0" is a constant of a primitive: filtered above.
        deps.append(_normalise(base, pkg))
    return deps


def message_definition(type_name: str, share_dirs: list[str] | None = None) -> str:
    """Complete ``ros2msg`` definition of ``type_name`` (``pkg/msg/Type``), rosbag2 style.

    Raises
    ------
    FileNotFoundError
        A ``.msg`` file of the type or of a dependency is not installed.
    """
    share_dirs = share_dirs or _share_dirs()
    root = _normalise(type_name)
    text = _msg_text(root, share_dirs)
    parts = [text.rstrip('\n')]
    seen = {root}
    queue = _dependencies(text, root.split('/')[0])
    while queue:
        dep = queue.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        dtext = _msg_text(dep, share_dirs)
        parts.append(f'{_DELIM}\nMSG: {dep}\n{dtext.rstrip(chr(10))}')
        queue.extend(_dependencies(dtext, dep.split('/')[0]))
    return '\n'.join(parts) + '\n'


# --------------------------------------------------------------------------- writing
class BagWriter:
    """Write serialized (CDR) messages to ``<bag_dir>/<name>_0.mcap``.

    Parameters
    ----------
    bag_dir : str
        Directory of the bag (created; must not contain a bag already).
    chunk_size : int
        Chunk size [bytes] at which a chunk is closed even between flushes.
    compression : str
        ``'zstd'``, ``'lz4'`` or ``'none'``.
    file_name : str, optional
        Name of the ``.mcap`` file inside ``bag_dir`` (default ``<name>_0.mcap``, ``name`` the
        directory's base name, as rosbag2 names it).
    """

    def __init__(self, bag_dir: str, chunk_size: int = 1 << 20, compression: str = 'zstd',
                 file_name: str | None = None):
        os.makedirs(bag_dir, exist_ok=True)
        name = os.path.basename(os.path.normpath(bag_dir)) or 'bag'
        self.bag_dir = bag_dir
        self.path = os.path.join(bag_dir, file_name or f'{name}_0.mcap')
        if os.path.exists(self.path):
            raise FileExistsError(f'{self.path}: bag exists already')
        comp = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                'none': CompressionType.NONE}.get(compression)
        if comp is None:
            raise ValueError(f'compression: must be zstd, lz4 or none (got {compression!r})')
        self._fh = open(self.path, 'wb')
        self._w = McapWriter(self._fh, chunk_size=chunk_size, compression=comp)
        # Same profile and library tag as mcap_ros2.writer.Writer (and rosbag2's plugin).
        self._w.start(profile='ros2', library='modal_jump recorder (mcap python)')
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.types: dict[str, str] = {}
        self.counts: dict[str, int] = {}
        self.first_ns: int | None = None
        self.last_ns: int | None = None
        self.closed = False

    def add_topic(self, topic: str, type_name: str, definition: str | None = None) -> int:
        """Register ``topic`` of ``type_name`` (schema embedded once per type); channel id."""
        type_name = _normalise(type_name)
        if topic in self._channels:
            return self._channels[topic]
        sid = self._schemas.get(type_name)
        if sid is None:
            text = definition if definition is not None else message_definition(type_name)
            sid = self._w.register_schema(type_name, SchemaEncoding.ROS2, text.encode())
            self._schemas[type_name] = sid
        cid = self._w.register_channel(topic=topic, message_encoding=MessageEncoding.CDR,
                                       schema_id=sid)
        self._channels[topic] = cid
        self.types[topic] = type_name
        self.counts[topic] = 0
        return cid

    def write(self, topic: str, data: bytes, log_time_ns: int | None = None,
              publish_time_ns: int | None = None) -> None:
        """Append one CDR-serialized message of a registered ``topic``."""
        if self.closed:
            raise ValueError(f'{self.path}: bag is closed')
        cid = self._channels[topic]
        t = time.time_ns() if log_time_ns is None else int(log_time_ns)
        seq = self.counts[topic]
        self._w.add_message(channel_id=cid, log_time=t,
                            publish_time=t if publish_time_ns is None else int(publish_time_ns),
                            sequence=seq & 0xFFFFFFFF, data=bytes(data))
        self.counts[topic] = seq + 1
        if self.first_ns is None:
            self.first_ns = t
        self.last_ns = t

    def flush(self) -> None:
        """Close the open chunk and flush to the OS (bounds what a SIGKILL can lose)."""
        if self.closed:
            return
        # mcap 1.x offers no public "end chunk now"; the pinned version's private method
        # is the one finish() calls.  test_recording checks the SIGKILL behaviour it gives.
        finalize = getattr(self._w, '_Writer__finalize_chunk', None)
        if finalize is not None:
            finalize()
        self._fh.flush()

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def close(self, write_metadata: bool = True) -> None:
        """Write the summary and footer (complete file) and ``metadata.yaml``."""
        if self.closed:
            return
        self._w.finish()
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._fh.close()
        self.closed = True
        if write_metadata:
            self._write_metadata()

    def _write_metadata(self) -> None:
        start = self.first_ns or 0
        dur = (self.last_ns - self.first_ns) if self.first_ns is not None else 0
        lines = [
            'rosbag2_bagfile_information:',
            '  version: 8',
            '  storage_identifier: mcap',
            f'  duration:\n    nanoseconds: {dur}',
            f'  starting_time:\n    nanoseconds_since_epoch: {start}',
            f'  message_count: {self.message_count}',
            '  topics_with_message_count:',
        ]
        for topic, type_name in self.types.items():
            lines += [
                '    - topic_metadata:',
                f'        name: {topic}',
                f'        type: {type_name}',
                '        serialization_format: cdr',
                '        offered_qos_profiles: ""',
                '        type_description_hash: ""',
                f'      message_count: {self.counts[topic]}',
            ]
        fname = os.path.basename(self.path)
        lines += [
            '  compression_format: ""',
            '  compression_mode: ""',
            '  relative_file_paths:',
            f'    - {fname}',
            '  files:',
            f'    - path: {fname}',
            f'      starting_time:\n        nanoseconds_since_epoch: {start}',
            f'      duration:\n        nanoseconds: {dur}',
            f'      message_count: {self.message_count}',
            '  custom_data: ~',
            '  ros_distro: jazzy',
        ]
        with open(os.path.join(self.bag_dir, 'metadata.yaml'), 'w', encoding='utf-8') as fh:
            fh.write('\n'.join(lines) + '\n')


# --------------------------------------------------------------------------- reading
@dataclass
class BagMessage:
    topic: str
    type_name: str
    log_time_ns: int
    data: bytes
    message: object = None   # decoded (mcap_ros2 dynamic object) if requested


@dataclass
class BagSummary:
    path: str
    complete: bool                      # summary/footer present (clean close)
    counts: dict = field(default_factory=dict)
    types: dict = field(default_factory=dict)
    schemas: dict = field(default_factory=dict)   # type -> (encoding, definition text)
    message_encodings: dict = field(default_factory=dict)

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())


def find_bag_file(path: str) -> str:
    """A ``.mcap`` path, or the first ``*.mcap`` in a bag directory."""
    if os.path.isdir(path):
        files = sorted(f for f in os.listdir(path) if f.endswith('.mcap'))
        if not files:
            raise FileNotFoundError(f'{path}: no .mcap file in bag directory')
        return os.path.join(path, files[0])
    return path


def _records(path: str):
    """Records up to the last complete one; sets ``state['complete']`` if the footer was read."""
    with open(path, 'rb') as fh:
        data = fh.read()
    reader = StreamReader(io.BytesIO(data), validate_crcs=False)
    state = {'complete': False}

    def gen():
        try:
            for rec in reader.records:
                yield rec
            state['complete'] = True
        except Exception as exc:  # noqa: BLE001 - any parse error of the tail
            # A truncated tail (SIGKILL) ends the data; everything before it is valid.  The
            # reader raises various types (EndOfFile, struct.error, zstd errors) there.
            state['error'] = repr(exc)
    return gen(), state


@dataclass
class ReadStats:
    """What a read of a bag skipped.

    Attributes
    ----------
    undecodable : dict
        topic -> number of messages whose CDR bytes (or whose schema) could not be decoded.
    orphans : int
        Messages of a channel that no record before them declared.
    complete : bool
        The file ended with its summary and footer (closed cleanly).
    error : str
        Why reading stopped early ('' if it did not): the truncated tail of a killed recorder.
    """

    undecodable: dict = field(default_factory=dict)
    orphans: int = 0
    complete: bool = False
    error: str = ''

    @property
    def skipped(self) -> int:
        return self.orphans + sum(self.undecodable.values())


def read_messages(path: str, topics: Iterable[str] | None = None,
                  decode: bool = True, stats: ReadStats | None = None) -> Iterator[BagMessage]:
    """Iterate the messages of a bag (file or directory).

    A truncated tail ends the iteration; a message that cannot be decoded (corrupt bytes, a
    schema the decoder rejects) is skipped and counted in ``stats.undecodable`` instead of
    ending the read, so one bad recorded message never hides the rest of the bag.
    """
    from mcap_ros2.decoder import DecoderFactory
    path = find_bag_file(path)
    stats = stats if stats is not None else ReadStats()
    wanted = set(topics) if topics is not None else None
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    factory = DecoderFactory()
    decoders = {}
    recs, state = _records(path)
    for rec in recs:
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, Message):
            ch = channels.get(rec.channel_id)
            if ch is None:
                stats.orphans += 1
                continue
            if wanted is not None and ch.topic not in wanted:
                continue
            sc = schemas.get(ch.schema_id)
            msg = None
            if decode:
                try:
                    dec = decoders.get(ch.id)
                    if dec is None:
                        dec = factory.decoder_for(ch.message_encoding, sc)
                        decoders[ch.id] = dec
                    msg = dec(rec.data)
                except Exception:  # noqa: BLE001 - any decoder failure is one bad message
                    stats.undecodable[ch.topic] = stats.undecodable.get(ch.topic, 0) + 1
                    continue
            yield BagMessage(ch.topic, sc.name if sc else '', rec.log_time, rec.data, msg)
    stats.complete = state['complete']
    stats.error = state.get('error', '')


def bag_summary(path: str) -> BagSummary:
    """Counts per topic, types, embedded schemas and whether the file is complete."""
    path = find_bag_file(path)
    out = BagSummary(path=path, complete=False)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    recs, state = _records(path)
    for rec in recs:
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
            out.schemas[rec.name] = (rec.encoding, rec.data.decode('utf-8', 'replace'))
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
            sc = schemas.get(rec.schema_id)
            out.types[rec.topic] = sc.name if sc else ''
            out.message_encodings[rec.topic] = rec.message_encoding
            out.counts.setdefault(rec.topic, 0)
        elif isinstance(rec, Message):
            ch = channels.get(rec.channel_id)
            if ch is not None:
                out.counts[ch.topic] = out.counts.get(ch.topic, 0) + 1
    out.complete = state['complete']
    return out


# --------------------------------------------------------------------------- recovery
@dataclass
class RecoveredBag:
    """Result of :func:`recover_bag`."""

    path: str                 # the complete .mcap (unchanged if it was complete already)
    recovered: bool           # a new file was written
    original: str             # where the original bytes are kept ('' if nothing was moved)
    counts: dict = field(default_factory=dict)
    error: str = ''           # why the streaming read of the original stopped


def recover_bag(path: str) -> RecoveredBag:
    """Rewrite a bag cut short (e.g. a recorder killed by SIGKILL) as a complete one.

    A streaming read keeps every record up to the last complete one; the messages are written
    into a new file of the same name with a summary, footer and ``metadata.yaml``, so that
    indexed readers (``mcap.reader.make_reader``, ``ros2 bag info``) see them.  The original
    bytes are kept beside it as ``<file>.truncated``; nothing recorded is deleted.  A bag that
    is complete already is left as it is.

    Raises
    ------
    FileNotFoundError
        No ``.mcap`` file at ``path``.
    FileExistsError
        ``<file>.truncated`` exists already (an earlier recovery): nothing is changed.
    """
    f = find_bag_file(path)
    if not os.path.isfile(f):
        raise FileNotFoundError(f'{f}: no such bag file')
    if bag_summary(f).complete:
        return RecoveredBag(path=f, recovered=False, original='',
                            counts=dict(bag_summary(f).counts))
    kept = f + '.truncated'
    if os.path.exists(kept):
        raise FileExistsError(f'{kept}: exists already (recovered before?); move it away first')
    os.replace(f, kept)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    writer = BagWriter(os.path.dirname(f) or '.', file_name=os.path.basename(f))
    recs, state = _records(kept)
    try:
        for rec in recs:
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
            elif isinstance(rec, Message):
                ch = channels.get(rec.channel_id)
                sc = schemas.get(ch.schema_id) if ch is not None else None
                if sc is None:
                    continue   # no declared channel or schema: nothing to name it by
                if ch.topic not in writer.types:
                    writer.add_topic(ch.topic, sc.name, sc.data.decode('utf-8', 'replace'))
                writer.write(ch.topic, rec.data, rec.log_time, rec.publish_time)
    finally:
        writer.close()
    return RecoveredBag(path=f, recovered=True, original=kept, counts=dict(writer.counts),
                        error=state.get('error', ''))
