"""MCAP bags that rosbag2 reads: writing serialized messages and reading them back.

Layout (as ``ros2 bag record -s mcap``)::

    <bag_dir>/<name>_0.mcap     profile "ros2", schema encoding "ros2msg", message encoding "cdr"
    <bag_dir>/metadata.yaml     written on a clean close (rosbag2 bag information, version 9)

Schemas are the *complete* message definitions (rosbag2's ``ros2msg`` encoding): the type's
``.msg`` text first, then every dependency preceded by a line of 80 ``=`` and
``MSG: pkg/msg/Type``; custom types (``modal_jump_msgs``) are embedded the same way, so
a reader needs no installed packages.

Writing uses :class:`mcap.writer.Writer` with the profile, schema and message encodings that
:class:`mcap_ros2.writer.Writer` sets, but takes the CDR bytes the subscription received
(``raw=True``) instead of re-encoding a Python object: what is recorded is byte-for-byte
what was on the wire, and the recorder does no per-message Python encoding at 1 kHz.

Per topic, as rosbag2 (Jazzy) records it: the QoS profiles its publishers offered (metadata
``offered_qos_profiles``: a YAML sequence with policy names, ``history: keep_last``,
``reliability: reliable``, durations as ``sec``/``nsec``; :func:`qos_profiles_yaml`) and the
RIHS01 type hash (``type_description_hash``).  The MCAP channel carries both in its metadata
(keys ``offered_qos_profiles``, the YAML text, and ``topic_type_hash``), so ``ros2 bag play``
can offer the recorded QoS again and readers can check the type.

Crash safety: :meth:`BagWriter.flush` closes the open chunk and flushes the file, so after
a SIGKILL only data since the last flush is lost; :func:`read_messages` reads such a
truncated file up to its last complete record.

Reading needs no rclpy (``mcap`` + ``mcap_ros2`` decoders).
"""
from __future__ import annotations

import io
import json
import os
import re
import sys
import time
from dataclasses import dataclass, field
from typing import Iterable, Iterator

import yaml
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer as McapWriter

__all__ = [
    'message_definition', 'type_hash', 'qos_profiles_yaml', 'parse_qos_profiles',
    'METADATA_VERSION', 'BagWriter', 'BagMessage', 'ReadStats', 'read_messages', 'bag_summary',
    'find_bag_file', 'recover_bag', 'RecoveredBag', 'DEFAULT_TOPICS', 'in_namespace',
    'bag_namespace', 'topic_names',
]

#: topic -> type of the ROS graph (docs/ARCHITECTURE.md, TOPICS table); recorded by default.
#: Relative names resolve in the recorder's namespace (the stance node's private ``~/commands``
#: as ``stance_control_node/commands``); ``/clock`` and ``/diagnostics`` are absolute.
DEFAULT_TOPICS = {
    'joint_states': 'sensor_msgs/msg/JointState',
    'motor_states': 'sensor_msgs/msg/JointState',
    'odom': 'nav_msgs/msg/Odometry',
    '/clock': 'rosgraph_msgs/msg/Clock',
    'ground_truth/contacts': 'modal_jump_msgs/msg/ContactState',
    'motor_commands': 'sensor_msgs/msg/JointState',
    'stance_control_node/commands': 'std_msgs/msg/Float64MultiArray',
    'phase_events': 'modal_jump_msgs/msg/PhaseEvent',
    'touchdown_target': 'modal_jump_msgs/msg/TouchdownTarget',
    'mode_state': 'modal_jump_msgs/msg/ModeState',
    'efficiency': 'modal_jump_msgs/msg/Efficiency',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}


def in_namespace(topic: str, namespace: str) -> str:
    """The recorded name of ``topic`` of a system in ``namespace`` (``'/robot1'``, ``''`` =
    root): a relative name or one with a leading ``/`` goes into it (``'odom'`` and
    ``'/odom'`` -> ``'/robot1/odom'``), except ``/diagnostics``, which stays (shared by
    convention).  ``/clock`` goes in too: a namespaced system remaps it there
    (:func:`modal_jump.nodes.system.namespace_arguments`).  For reading bags; no rclpy.
    """
    name = topic.lstrip('/')
    if topic == '/diagnostics' or not namespace:
        return '/' + name
    return namespace.rstrip('/') + '/' + name


def bag_namespaces(topics: Iterable[str]) -> list:
    """The namespaces of the systems whose topics (a bag's topic names) appear in ``topics``,
    sorted: ``''`` for un-namespaced ones (``/joint_states``), ``'/robot1'`` for
    ``/robot1/joint_states``, ...; a topic counts when it ends in one of the recorder's
    topics (``/diagnostics`` aside, shared by every system).
    """
    tails = ['/' + t.lstrip('/') for t in DEFAULT_TOPICS if t != '/diagnostics']
    return sorted({t[:-len(tail)] for t in set(topics) for tail in tails if t.endswith(tail)})


def bag_namespace(topics: Iterable[str]) -> str:
    """The namespace of the system whose ``topics`` (a bag's topic names) a recorder wrote:
    ``''`` when the table's topics appear un-namespaced (``/joint_states``, or none of them at
    all), ``'/robot1'`` when they appear as ``/robot1/joint_states``, ...
    (:func:`bag_namespaces`).

    Raises
    ------
    ValueError
        Topics of several namespaces (named): the caller must say which one.
    """
    found = bag_namespaces(topics)
    if len(found) > 1:
        raise ValueError(f'topics of several namespaces: {found} (choose one)')
    return found[0] if found else ''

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


def type_hash(type_name: str, share_dirs: list[str] | None = None) -> str:
    """RIHS01 hash of ``type_name`` (``pkg/msg/Type``) from its installed type description
    (``share/<pkg>/msg/<Type>.json``, written by rosidl next to the ``.msg``); the same
    string rmw reports for the type's endpoints (``TopicEndpointInfo.topic_type_hash``).

    Raises
    ------
    FileNotFoundError
        No type description of the type is installed.
    """
    pkg, _, name = _normalise(type_name).split('/')
    for d in share_dirs or _share_dirs():
        path = os.path.join(d, pkg, 'msg', name + '.json')
        if os.path.isfile(path):
            with open(path, encoding='utf-8') as fh:
                hashes = json.load(fh).get('type_hashes', [])
            for entry in hashes:
                if entry.get('type_name') == f'{pkg}/msg/{name}':
                    return str(entry['hash_string'])
    raise FileNotFoundError(f'{type_name}: no {name}.json with its type hash under '
                            f'share/{pkg}/msg')


#: rosbag2 bag information version written (Jazzy: 9, QoS policies by name)
METADATA_VERSION = 9


class _Dumper(yaml.SafeDumper):
    """Block YAML as yaml-cpp writes it: sequences indented under their key, null as ``~``,
    every value written out (no anchors and aliases for equal durations).
    """

    def increase_indent(self, flow=False, indentless=False):
        return super().increase_indent(flow, False)

    def ignore_aliases(self, data) -> bool:
        return True


_Dumper.add_representer(type(None), lambda d, _: d.represent_scalar('tag:yaml.org,2002:null', '~'))


def _dump(data) -> str:
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=False,
                     allow_unicode=True, width=1 << 16)


def qos_profiles_yaml(profiles: list) -> str:
    """rosbag2's text of an ``offered_qos_profiles`` list (MCAP channel metadata).

    Parameters
    ----------
    profiles : list of dict
        One dict per publisher, keys in rosbag2's order: ``history``, ``depth``,
        ``reliability``, ``durability``, ``deadline``, ``lifespan``, ``liveliness``,
        ``liveliness_lease_duration`` (durations ``{'sec': int, 'nsec': int}``),
        ``avoid_ros_namespace_conventions``; policies by name (``keep_last``,
        ``reliable``, ``transient_local``, ``automatic``; ``unknown`` where rmw does not
        tell, e.g. a remote publisher's history).

    Returns
    -------
    str
        Block YAML, ``[]`` for no profiles.
    """
    return _dump(list(profiles)) if profiles else '[]'


def parse_qos_profiles(text: str) -> list:
    """Inverse of :func:`qos_profiles_yaml` (``''`` -> ``[]``)."""
    data = yaml.safe_load(text) if text and text.strip() else []
    return list(data or [])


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
        #: topic -> offered QoS profiles (dicts, :func:`qos_profiles_yaml`)
        self.offered_qos: dict[str, list] = {}
        #: topic -> RIHS01 type hash ('' if unknown)
        self.type_hashes: dict[str, str] = {}
        self.counts: dict[str, int] = {}
        self.first_ns: int | None = None
        self.last_ns: int | None = None
        self.closed = False

    def add_topic(self, topic: str, type_name: str, definition: str | None = None,
                  offered_qos: list | None = None, type_hash_str: str | None = None) -> int:
        """Register ``topic`` of ``type_name`` (schema embedded once per type); channel id.

        Parameters
        ----------
        topic, type_name : str
            ``type_name`` as ``pkg/msg/Type`` (or ``pkg/Type``).
        definition : str, optional
            Complete ``ros2msg`` definition (default: :func:`message_definition`).
        offered_qos : list of dict, optional
            The publishers' QoS profiles (:func:`qos_profiles_yaml`), in the channel metadata
            and ``metadata.yaml``; :meth:`set_offered_qos` updates the latter.
        type_hash_str : str, optional
            RIHS01 hash; default :func:`type_hash` of the installed type ('' if none).
        """
        type_name = _normalise(type_name)
        if topic in self._channels:
            return self._channels[topic]
        sid = self._schemas.get(type_name)
        if sid is None:
            text = definition if definition is not None else message_definition(type_name)
            sid = self._w.register_schema(type_name, SchemaEncoding.ROS2, text.encode())
            self._schemas[type_name] = sid
        if type_hash_str is None:
            try:
                type_hash_str = type_hash(type_name)
            except FileNotFoundError:
                type_hash_str = ''
        profiles = list(offered_qos or [])
        cid = self._w.register_channel(
            topic=topic, message_encoding=MessageEncoding.CDR, schema_id=sid,
            metadata={'offered_qos_profiles': qos_profiles_yaml(profiles),
                      'topic_type_hash': type_hash_str})
        self._channels[topic] = cid
        self.types[topic] = type_name
        self.counts[topic] = 0
        self.offered_qos[topic] = profiles
        self.type_hashes[topic] = type_hash_str
        return cid

    def set_offered_qos(self, topic: str, profiles: list) -> None:
        """The offered profiles of ``topic`` for ``metadata.yaml`` (e.g. after another
        publisher appeared; the channel metadata keeps those given to :meth:`add_topic`).
        """
        self.offered_qos[topic] = list(profiles)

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
        """``metadata.yaml`` as rosbag2 (Jazzy) writes it, bag information version 9."""
        start = self.first_ns or 0
        dur = (self.last_ns - self.first_ns) if self.first_ns is not None else 0
        fname = os.path.basename(self.path)
        topics = [{'topic_metadata': {
                       'name': topic, 'type': type_name, 'serialization_format': 'cdr',
                       'offered_qos_profiles': list(self.offered_qos.get(topic, [])),
                       'type_description_hash': self.type_hashes.get(topic, '')},
                   'message_count': self.counts[topic]}
                  for topic, type_name in self.types.items()]
        info = {
            'version': METADATA_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': dur},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self.message_count,
            'topics_with_message_count': topics,
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [fname],
            'files': [{'path': fname, 'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': dur}, 'message_count': self.message_count}],
            'custom_data': None,
            'ros_distro': 'jazzy',
        }
        with open(os.path.join(self.bag_dir, 'metadata.yaml'), 'w', encoding='utf-8') as fh:
            fh.write(_dump({'rosbag2_bagfile_information': info}))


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
    channel_metadata: dict = field(default_factory=dict)  # topic -> MCAP channel metadata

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


def topic_names(path: str) -> list:
    """The topics of a bag (file or directory): from the summary section of a complete
    file, else (a recorder killed before it closed the bag) from a streaming read.
    """
    from mcap.reader import make_reader
    f = find_bag_file(path)
    try:
        with open(f, 'rb') as fh:
            summary = make_reader(fh).get_summary()
    except Exception:  # noqa: BLE001 - no readable summary: the streaming read below
        summary = None
    if summary is not None and summary.channels:
        return sorted({ch.topic for ch in summary.channels.values()})
    return sorted(bag_summary(f).types)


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
            out.channel_metadata[rec.topic] = dict(rec.metadata or {})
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
                    meta = ch.metadata or {}
                    writer.add_topic(ch.topic, sc.name, sc.data.decode('utf-8', 'replace'),
                                     parse_qos_profiles(meta.get('offered_qos_profiles', '')),
                                     meta.get('topic_type_hash'))
                writer.write(ch.topic, rec.data, rec.log_time, rec.publish_time)
    finally:
        writer.close()
    return RecoveredBag(path=f, recovered=True, original=kept, counts=dict(writer.counts),
                        error=state.get('error', ''))
