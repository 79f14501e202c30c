"""``recorder_node``: record topics into an MCAP bag that rosbag2 reads, losing nothing.

* **QoS of the publishers** (as rosbag2): a topic is subscribed once the graph shows its
  publishers, reliable only if every publisher offers reliable and transient-local only if
  every one offers it (:func:`adapted_qos`; a reliable request would not match a best-effort
  publisher, a best-effort one would let DDS drop samples of a reliable publisher); history
  keep-last ``depth`` (1000: a burst must not overwrite unread samples).  The graph is
  checked every ``discovery_period``: when publishers come or go and the adapted QoS
  changes, the topic is subscribed again with it (counted as ``resubscribed``).
* **Topic names**: the ``topics`` parameter (default: the TOPICS table,
  :data:`~modal_jump.nodes.recording.DEFAULT_TOPICS`) is resolved in the recorder's own
  namespace with its remaps (``Node.resolve_topic_name``): ``joint_states`` of a recorder in
  ``/robot1`` is ``/robot1/joint_states``, and the bag holds that resolved name.  In the root
  namespace the names are those of the table with a leading ``/``.
* **What the bag holds**: the CDR bytes as received (``raw``, no re-encoding; schemas are
  complete ``ros2msg`` definitions), log time = rmw reception time, publish time = the
  publisher's source time; per topic the publishers' offered QoS profiles and the RIHS01 type
  hash, in the MCAP channel metadata and ``metadata.yaml``
  (:mod:`modal_jump.nodes.recording`).
* **Loss accounting** per topic: messages received and written, and messages lost = gaps in
  the publisher's publication sequence numbers (rmw message info) while the topic has one
  publisher (with several, rclpy 7.1.6 gives no publisher id to tell their sequences apart:
  reported as ``unknown``).  On ``/diagnostics``; WARN when a reliable topic lost any.
* **Taking messages**: the subscriptions are read in batches by one steady-clock timer every
  ``take_period`` with their message info, not one executor callback per message (at 1 kHz
  the executor's per-message dispatch costs more than writing; rclpy 7.1.6's EventsExecutor
  cannot deliver message info to callbacks at all).  The DDS reader queue (``depth``) holds
  what arrives between two takes.
* **Which types**: a topic is recorded only if its advertised type is a strict
  ``pkg/msg/Type`` name (:data:`TYPE_NAME`) of an interface package in
  :data:`KNOWN_TYPE_PACKAGES` or of a message module this process has imported already,
  and its ``.msg`` definition is installed (:func:`message_class`; the recorder never
  imports a module named after an arbitrary type on the graph).  Any other topic is skipped,
  with a warning (at most one per topic every :data:`SKIP_WARN_PERIOD`), counted and named
  on ``/diagnostics`` (WARN); it is checked again when its publishers change.
* **Start-up checks**: ``output`` must be a directory that can be created and written (not
  an existing file, not an existing bag), every entry of ``topics`` a valid topic name;
  else the node exits with status 2 naming the parameter.
* **Crash safety**: every ``flush_period`` (steady clock) the open chunk is closed and the
  file flushed, so a SIGKILL loses at most that much.  SIGINT/SIGTERM end the spin
  (:func:`modal_jump.nodes.startup.run_node`); :meth:`RecorderNode.destroy_node` takes what
  is still queued, then writes the summary, footer and ``metadata.yaml``, so the file is
  complete and holds exactly the messages counted as received.
"""
from __future__ import annotations

import datetime
import importlib
import os
import re
import sys
import time
from dataclasses import dataclass, field

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from modal_jump.nodes.diagnostics import DiagnosticsPublisher
from modal_jump.nodes.params import Param, ParameterError, declare_config
from modal_jump.nodes.recording import DEFAULT_TOPICS, BagWriter, message_definition, type_hash
from modal_jump.nodes.startup import rcl_reason, run_node

__all__ = ['RecorderNode', 'RecorderConfig', 'TopicRecord', 'adapted_qos', 'qos_profile_dict',
           'default_output_dir', 'message_class', 'UnknownTypeError', 'KNOWN_TYPE_PACKAGES',
           'TYPE_NAME', 'SKIP_WARN_PERIOD', 'main']

#: interface packages whose message modules the recorder may import to record a type (ROS 2
#: core and common interfaces, and this project's messages)
KNOWN_TYPE_PACKAGES = frozenset((
    'action_msgs', 'actionlib_msgs', 'builtin_interfaces', 'diagnostic_msgs', 'geometry_msgs',
    'lifecycle_msgs', 'modal_jump_msgs', 'nav_msgs', 'rcl_interfaces', 'rosgraph_msgs',
    'sensor_msgs', 'service_msgs', 'shape_msgs', 'statistics_msgs', 'std_msgs', 'stereo_msgs',
    'tf2_msgs', 'trajectory_msgs', 'type_description_interfaces', 'unique_identifier_msgs',
    'visualization_msgs'))
#: the only type names the recorder resolves: ``pkg/msg/Type``
TYPE_NAME = re.compile(r'^[A-Za-z][A-Za-z0-9_]*/msg/[A-Z][A-Za-z0-9]*$')
#: [s] steady clock: a skipped topic is warned about at most once per this period
SKIP_WARN_PERIOD = 10.0


def adapted_qos(publishers, depth: int = 1000) -> QoSProfile:
    """Subscription QoS matching every offered profile (as rosbag2 does): reliable /
    transient-local only if all ``publishers`` (``TopicEndpointInfo``) offer it.
    """
    rel = ReliabilityPolicy.RELIABLE
    dur = DurabilityPolicy.TRANSIENT_LOCAL
    for info in publishers:
        if info.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
            rel = ReliabilityPolicy.BEST_EFFORT
        if info.qos_profile.durability != DurabilityPolicy.TRANSIENT_LOCAL:
            dur = DurabilityPolicy.VOLATILE
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=rel,
                      durability=dur)


def _open_bag(path: str, c: 'RecorderConfig') -> BagWriter:
    """The :class:`BagWriter` of ``output``; :class:`ParameterError` naming ``output`` when
    the path is a file, a bag exists there already, or the directory cannot be created or
    written.
    """
    if os.path.exists(path) and not os.path.isdir(path):
        raise ParameterError(f'output: {path!r} exists and is not a directory')
    try:
        return BagWriter(path, chunk_size=c.chunk_size, compression=c.compression)
    except FileExistsError as exc:
        raise ParameterError(f'output: {exc}') from None
    except OSError as exc:
        raise ParameterError(f'output: cannot write a bag in {path!r} '
                             f'({exc.strerror or exc})') from None


def _duration(d) -> dict:
    sec, nsec = divmod(int(d.nanoseconds), 1_000_000_000)
    return {'sec': sec, 'nsec': nsec}


def qos_profile_dict(profile: QoSProfile) -> dict:
    """An offered QoS profile as rosbag2 serializes it (policy names, durations as
    ``sec``/``nsec``; :func:`modal_jump.nodes.recording.qos_profiles_yaml`).
    """
    return {'history': profile.history.short_key, 'depth': int(profile.depth),
            'reliability': profile.reliability.short_key,
            'durability': profile.durability.short_key,
            'deadline': _duration(profile.deadline), 'lifespan': _duration(profile.lifespan),
            'liveliness': profile.liveliness.short_key,
            'liveliness_lease_duration': _duration(profile.liveliness_lease_duration),
            'avoid_ros_namespace_conventions': bool(profile.avoid_ros_namespace_conventions)}


def default_output_dir(root: str = 'runs') -> str:
    """``<root>/<YYYYmmdd-HHMMSS>/bag``, in a run directory this call creates.

    Two recorders started in the same second (two namespaces, a quick restart) would otherwise
    share the path, and the second would refuse to start; the run directory is claimed with an
    atomic ``mkdir``, and a taken one gets the suffix ``-2``, ``-3``, ...  A directory that
    cannot be created is left to the bag writer, whose error names ``output``.
    """
    stamp = datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
    try:
        os.makedirs(root, exist_ok=True)
    except OSError:
        return os.path.join(root, stamp, 'bag')
    for n in range(1, 1000):
        run = os.path.join(root, stamp if n == 1 else f'{stamp}-{n}')
        try:
            os.mkdir(run)
        except FileExistsError:
            continue
        except OSError:
            break
        return os.path.join(run, 'bag')
    return os.path.join(root, stamp, 'bag')


class UnknownTypeError(LookupError):
    """The recorder does not resolve a type name; the message says why."""


def message_class(type_name: str):
    """``pkg/msg/Type`` -> the Python message class, for known packages only.

    The name must match :data:`TYPE_NAME`; the module ``pkg.msg`` is imported only if ``pkg``
    is in :data:`KNOWN_TYPE_PACKAGES`, otherwise it must have been imported already.  A type
    name read from the graph therefore never makes the recorder import a module of its
    choosing (``os/msg/System``, ``evil_pkg/msg/Payload``).

    Raises
    ------
    UnknownTypeError
        The name is malformed, names an unknown package, or the type is not installed.
    """
    if not isinstance(type_name, str) or not TYPE_NAME.match(type_name):
        raise UnknownTypeError(f'{type_name!r} is not a message type name pkg/msg/Type')
    pkg, _, name = type_name.split('/')
    module = sys.modules.get(f'{pkg}.msg')
    if module is None:
        if pkg not in KNOWN_TYPE_PACKAGES:
            raise UnknownTypeError(f'{type_name}: {pkg} is not an interface package the '
                                   'recorder imports (KNOWN_TYPE_PACKAGES)')
        try:
            module = importlib.import_module(f'{pkg}.msg')
        except ImportError as exc:
            raise UnknownTypeError(f'{type_name}: {pkg} is not installed ({exc})') from None
    cls = getattr(module, name, None)
    if not isinstance(cls, type) or not hasattr(cls, 'get_fields_and_field_types'):
        raise UnknownTypeError(f'{type_name}: no message {name} in {pkg}.msg')
    return cls


@dataclass(frozen=True)
class RecorderConfig:
    topics: tuple
    output: str
    flush_period: float     # [s] steady clock
    chunk_size: int         # [bytes]
    compression: str
    discovery_period: float  # [s]
    diagnostics_period: float  # [s]
    take_period: float      # [s] steady clock
    depth: int              # [messages] subscription queue per topic


PARAMS = (
    Param('topics', list(DEFAULT_TOPICS), 'topics to record (relative names resolve in the '
          "recorder's namespace)", read_only=True, min_length=1),
    Param('output', '', 'bag directory (empty: runs/<timestamp>/bag)', read_only=True),
    Param('flush_period', 0.5, 'close the chunk and flush the file this often [s] '
          '(bounds the loss on SIGKILL)', low=0.01, high=1.0, read_only=True),
    Param('chunk_size', 1 << 20, 'chunk size [bytes]', low=1024, high=1 << 28, read_only=True),
    Param('compression', 'zstd', 'chunk compression', choices=('zstd', 'lz4', 'none'),
          read_only=True),
    Param('discovery_period', 0.2, 'graph check for new topics and publishers [s]', low=0.01,
          high=10.0, read_only=True),
    Param('diagnostics_period', 1.0, 'period of /diagnostics [s]', low=0.05, high=60.0,
          read_only=True),
    Param('take_period', 0.01, 'queued messages are taken and written this often [s]',
          low=0.001, high=0.5, read_only=True),
    Param('depth', 1000, 'subscription queue per topic [messages] (keep-last): must hold '
          'what arrives in take_period plus the longest stall', low=10, high=100000,
          read_only=True),
)


@dataclass
class TopicRecord:
    """What the recorder knows about one topic.

    Attributes
    ----------
    received, written : int
        Messages taken from the subscription, and written to the bag.
    lost : int
        Gaps in the publication sequence numbers while the topic had one publisher.
    lost_known : bool
        False once the topic had several publishers at a time (their sequences interleave).
    """

    topic: str
    type_name: str = ''
    qos: QoSProfile | None = None
    publishers: tuple = ()
    profiles: dict = field(default_factory=dict)   # publisher gid -> offered profile dict
    received: int = 0
    written: int = 0
    lost: int = 0
    lost_known: bool = True
    last_seq: int | None = None
    resubscribed: int = 0
    full_takes: int = 0   # takes that emptied a full queue (keep-last may have dropped)
    skipped: int = 0      # times the advertised type could not be recorded
    skip_reason: str = ''  # why, the last time ('' once recording)
    warned_at: float | None = None   # [s] steady clock, last skip warning

    @property
    def reliable(self) -> bool:
        return self.qos is not None and self.qos.reliability == ReliabilityPolicy.RELIABLE

    def sequence(self, seq: int | None) -> None:
        """Account for one message's publication sequence number (``None``/0: unknown)."""
        if not seq or not self.lost_known:
            return
        if self.last_seq is not None and seq > self.last_seq + 1:
            self.lost += seq - self.last_seq - 1
        self.last_seq = seq        # smaller: a new publisher (restarted) starts again


class RecorderNode(Node):
    """Record the ``topics`` parameter into an MCAP bag; ``kwargs`` go to
    :class:`rclpy.node.Node`.
    """

    def __init__(self, **kwargs):
        super().__init__('recorder_node', **kwargs)
        self.config = c = declare_config(self, PARAMS, RecorderConfig)
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        #: resolved name -> the name as the topics parameter gives it (for the type check)
        self.requested = {}
        for t in c.topics:
            try:
                self.requested.setdefault(self.resolve_topic_name(t), t)
            except _rclpy.RCLError as exc:
                reason = rcl_reason(exc).removeprefix('failed to resolve name: ')
                Node.destroy_node(self)      # no bag opened yet
                raise ParameterError(f'topics: {t!r} is not a valid topic name '
                                     f'({reason})') from None
        self.bag = _open_bag(c.output or default_output_dir(), c)
        self.get_logger().info(f'recording {len(c.topics)} topics to {self.bag.path}')
        self.records = {t: TopicRecord(t) for t in self.requested}
        self._subs: dict = {}       # topic -> [handle, msg_type]
        self._impl = None
        try:
            from rclpy.impl.implementation_singleton import rclpy_implementation
            from rclpy.type_support import check_is_valid_msg_type
            if hasattr(rclpy_implementation, 'Subscription'):
                self._impl = rclpy_implementation
                self._check_type = check_is_valid_msg_type
        except ImportError:   # pragma: no cover - other rclpy
            self._impl = None
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.take_timer = self.create_timer(c.take_period, self.take, clock=steady)
        self.flush_timer = self.create_timer(c.flush_period, self.bag.flush, clock=steady)
        self.discovery_timer = self.create_timer(c.discovery_period, self.discover,
                                                 clock=steady)
        self.diagnostics = DiagnosticsPublisher(self, self._status, c.diagnostics_period)
        self.discover()

    @property
    def received(self) -> dict:
        """Messages received per topic, for the topics recorded so far."""
        return {t: r.received for t, r in self.records.items() if r.type_name}

    # -- graph -------------------------------------------------------------------------
    def discover(self) -> None:
        """Subscribe topics whose publishers appeared; subscribe again where the adapted QoS
        changed; keep the offered profiles of every publisher seen for the metadata.
        """
        for topic, rec in self.records.items():
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            gids = tuple(sorted(bytes(i.endpoint_gid) for i in infos))
            if gids == rec.publishers:
                continue
            rec.publishers = gids
            if len(infos) > 1:
                rec.lost_known = False
            for info in infos:
                rec.profiles[bytes(info.endpoint_gid)] = qos_profile_dict(info.qos_profile)
            qos = adapted_qos(infos, self.config.depth)
            if topic not in self._subs:
                self._start(rec, infos, qos)
                continue
            self.bag.set_offered_qos(topic, list(rec.profiles.values()))
            if (qos.reliability, qos.durability) != (rec.qos.reliability, rec.qos.durability):
                self.get_logger().warn(
                    f'{topic}: publishers now offer {qos.reliability.short_key}/'
                    f'{qos.durability.short_key}: subscribing again with it')
                self.take()
                self._destroy_sub(topic)
                self._subscribe(rec, qos)
                rec.resubscribed += 1
                rec.last_seq = None

    def _start(self, rec: TopicRecord, infos, qos: QoSProfile) -> None:
        type_name = infos[0].topic_type
        try:
            msg_type = message_class(type_name)       # validates the name first
            definition = message_definition(type_name)
        except (UnknownTypeError, FileNotFoundError, ValueError) as exc:
            self._skip(rec, str(exc))
            return
        expected = DEFAULT_TOPICS.get(self.requested.get(rec.topic, rec.topic))
        if expected and expected != type_name:
            self.get_logger().warn(f'{rec.topic}: the graph has {type_name}, the topic table '
                                   f'{expected}: recording {type_name}')
        hashes = {str(i.topic_type_hash) for i in infos}
        rihs = sorted(h for h in hashes if h.startswith('RIHS01_'))
        if rihs:
            type_hash_str = rihs[0]
        else:
            try:
                type_hash_str = type_hash(type_name)
            except FileNotFoundError:
                type_hash_str = ''
        try:
            self._subscribe(rec, qos, msg_type)
        except Exception as exc:  # noqa: BLE001 - type support import / rcl failure
            self._skip(rec, f'{type_name}: cannot subscribe ({exc})')
            return
        self.bag.add_topic(rec.topic, type_name, definition,
                           offered_qos=list(rec.profiles.values()), type_hash_str=type_hash_str)
        rec.type_name = type_name
        rec.skip_reason = ''
        self.get_logger().info(f'recording {rec.topic} ({type_name}, '
                               f'{qos.reliability.short_key}/{qos.durability.short_key})')

    def _skip(self, rec: TopicRecord, reason: str) -> None:
        """Leave ``rec`` unrecorded until its publishers change: counted, on /diagnostics,
        warned about at most once every :data:`SKIP_WARN_PERIOD` per topic.
        """
        rec.skipped += 1
        rec.skip_reason = reason
        now = time.monotonic()
        if rec.warned_at is None or now - rec.warned_at >= SKIP_WARN_PERIOD:
            rec.warned_at = now
            self.get_logger().warn(f'{rec.topic}: skipped, not recorded ({reason}); '
                                   f'{rec.skipped} time(s) so far, checked again when its '
                                   'publishers change')

    def _subscribe(self, rec: TopicRecord, qos: QoSProfile, msg_type=None) -> None:
        msg_type = msg_type or message_class(rec.type_name)
        rec.qos = qos
        if self._impl is None:   # pragma: no cover - other rclpy: a callback per message
            def callback(data) -> None:
                self._write(rec, data, None)
            sub = self.create_subscription(msg_type, rec.topic, callback, qos, raw=True)
            self._subs[rec.topic] = [sub, None]
            return
        self._check_type(msg_type)       # imports the type support, as create_subscription
        with self.handle:
            handle = self._impl.Subscription(self.handle, msg_type, rec.topic,
                                             qos.get_c_qos_profile())
        self._subs[rec.topic] = [handle, msg_type]

    def _destroy_sub(self, topic: str) -> None:
        handle, msg_type = self._subs.pop(topic)
        if msg_type is None:     # pragma: no cover - ordinary subscription
            self.destroy_subscription(handle)
        else:
            handle.destroy_when_not_in_use()

    # -- messages ----------------------------------------------------------------------
    def take(self) -> int:
        """Take and write every queued message of every topic; returns how many."""
        total = 0
        for topic, (handle, msg_type) in list(self._subs.items()):
            if msg_type is None:     # pragma: no cover - ordinary subscription
                continue
            rec = self.records[topic]
            n = 0
            while n < self.config.depth:     # a flood must not hold the executor forever
                with handle:
                    r = handle.take_message(msg_type, True)
                if r is None:
                    break
                self._write(rec, r[0], r[1])
                n += 1
            if n >= self.config.depth:
                rec.full_takes += 1
            total += n
        return total

    def _write(self, rec: TopicRecord, data: bytes, info: dict | None) -> None:
        rec.received += 1
        recv_ns = src_ns = None
        if info:
            rec.sequence(info.get('publication_sequence_number'))
            recv_ns = info.get('received_timestamp') or None
            src_ns = info.get('source_timestamp') or None
        self.bag.write(rec.topic, data, recv_ns or time.time_ns(), src_ns)
        rec.written += 1

    # -- diagnostics -------------------------------------------------------------------
    def _status(self):
        skipped = sorted(t for t, r in self.records.items() if r.skip_reason)
        values = {'messages': self.bag.message_count, 'topics': len(self._subs),
                  'waiting_for_publishers': len(self.records) - len(self._subs) - len(skipped),
                  'skipped_topics': len(skipped), 'file': self.bag.path}
        lossy = []
        for topic, rec in self.records.items():
            if rec.skip_reason:
                values[f'{topic}.skipped'] = rec.skip_reason
                values[f'{topic}.skips'] = rec.skipped
            if not rec.type_name:
                continue
            lost = rec.lost if rec.lost_known else 'unknown'
            values.update({
                f'{topic}.received': rec.received, f'{topic}.written': rec.written,
                f'{topic}.lost': lost,
                f'{topic}.qos': f'{rec.qos.reliability.short_key}/{rec.qos.durability.short_key}',
                f'{topic}.publishers': len(rec.publishers)})
            if rec.resubscribed:
                values[f'{topic}.resubscribed'] = rec.resubscribed
            if rec.full_takes:
                values[f'{topic}.full_takes'] = rec.full_takes
            if rec.reliable and (rec.lost or rec.written != rec.received):
                lossy.append(f'{topic} ({rec.received - rec.written + rec.lost})')
        problems = []
        if lossy:
            problems.append('lost on reliable topics: ' + ', '.join(lossy))
        if skipped:
            problems.append('skipped (type not recordable): ' + ', '.join(skipped))
        if problems:
            return DiagnosticsPublisher.WARN, '; '.join(problems), values
        return DiagnosticsPublisher.OK, 'recording', values

    # -- shutdown ----------------------------------------------------------------------
    def close(self) -> None:
        """Take what is still queued, then write summary, footer and ``metadata.yaml``."""
        if self.bag.closed:
            return
        self.take()
        for topic in list(self._subs):
            self._destroy_sub(topic)
        self.bag.close()
        lost = {t: r.lost for t, r in self.records.items() if r.lost}
        text = f'closed {self.bag.path}: {self.bag.message_count} messages' + \
            (f', lost (sequence gaps) {lost}' if lost else '')
        if self.context.ok():
            self.get_logger().info(text)
        else:  # the context (and /rosout) is gone already
            print(f'[recorder_node] {text}', file=sys.stderr, flush=True)

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def main(args=None) -> None:
    raise SystemExit(run_node(lambda: RecorderNode(), args))


if __name__ == '__main__':
    main()
