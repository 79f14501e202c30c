"""Shared pieces of the modal_jump nodes: QoS, parameters, validated input, watchdog, diagnostics.

Everything here is ROS plumbing; numerics live in :mod:`modal_jump.core`.

* QoS profiles named per stream, as in the TOPICS table of ``docs/ARCHITECTURE.md``.
* :func:`declare_config` declares every parameter once with a ``ParameterDescriptor``
  (description, ranges, read-only), reads the values into a frozen dataclass and validates
  runtime changes (:class:`ParameterError` names the parameter and its allowed range).
* :class:`JointStateReader` turns ``sensor_msgs/JointState`` into arrays *by name* and
  rejects malformed messages (counted per reason, rate-limited error, last good kept).
* :class:`StaleWatchdog` (stale input), :class:`DiagnosticsPublisher` (``/diagnostics``).
* :func:`run_node` is the Jazzy ``main()`` idiom.
"""
from __future__ import annotations

import collections
import dataclasses
import math
import sys
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult)
from rclpy.executors import ExternalShutdownException
from rclpy.qos import (
    DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

from modal_jump.nodes.wire import WireError, decode_joint_state, decode_odometry

__all__ = [
    'STATE_PUB_QOS', 'STATE_SUB_QOS', 'COMMAND_QOS', 'PHASE_EVENTS_QOS', 'LATCHED_QOS',
    'MODE_STATE_QOS', 'DIAGNOSTICS_QOS', 'ParameterError', 'Param', 'declare_config',
    'JointSample', 'JointStateReader', 'StaleWatchdog', 'DiagnosticsPublisher', 'run_node',
    'stamp_to_ns', 'ns_to_stamp', 'EXECUTORS', 'QUIET_PUB', 'QUIET_SUB', 'make_executor',
    'spin_until_shutdown', 'default_executor_kind', 'parse_start_when',
    'odometry_fields', 'DrainedSubscriptions', 'STATE_DRAIN_SUB_QOS',
]

# --------------------------------------------------------------------------- QoS
def _qos(depth: int, reliable: bool, latched: bool = False) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=(ReliabilityPolicy.RELIABLE if reliable
                                   else ReliabilityPolicy.BEST_EFFORT),
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


# State streams: publisher reliable keep-last 10, subscribers best-effort keep-last 10
# (sensor data: a late sample is worth less than the next one).
STATE_PUB_QOS = _qos(10, reliable=True)
STATE_SUB_QOS = _qos(10, reliable=False)
#: State streams read in batches and buffered by stamp (:class:`DrainedSubscriptions`, every
#: 50 ms by default; mode matching's odometry for the takeoff plan): still best effort, but
#: deep enough for 10 kHz (lockstep runs faster than real time) between two drains.
STATE_DRAIN_SUB_QOS = _qos(500, reliable=False)
#: /motor_commands, /stance_control/commands
COMMAND_QOS = _qos(10, reliable=True)
#: /phase_events: every transition matters, bursts of a few per step
PHASE_EVENTS_QOS = _qos(50, reliable=True)
#: /touchdown_target, /efficiency: the latest result, also for late joiners
LATCHED_QOS = _qos(1, reliable=True, latched=True)
#: /mode_state (decimated monitoring stream)
MODE_STATE_QOS = _qos(10, reliable=False)
DIAGNOSTICS_QOS = _qos(10, reliable=True)


def stamp_to_ns(stamp) -> int:
    """``builtin_interfaces/Time`` -> integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int, out):
    """Write integer nanoseconds into a ``builtin_interfaces/Time`` ``out`` and return it."""
    out.sec, out.nanosec = divmod(int(ns), 1_000_000_000)
    return out


# --------------------------------------------------------------------------- parameters
class ParameterError(ValueError):
    """A parameter value is invalid; the message names the parameter and its allowed values."""


@dataclass(frozen=True)
class Param:
    """One parameter: name (= dataclass field), default, description, allowed values.

    ``low``/``high`` are closed bounds for numbers; ``choices`` lists allowed strings;
    ``positive`` requires > 0 (open lower bound) where a closed range cannot say it.
    """

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    positive: bool = False
    read_only: bool = False
    choices: tuple | None = None
    min_length: int = 0

    def allowed(self) -> str:
        if self.choices is not None:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        lo = '(0' if self.positive else (f'[{self.low}' if self.low is not None else '(-inf')
        hi = f'{self.high}]' if self.high is not None else 'inf)'
        return f'in {lo}, {hi}'

    def check(self, value) -> Any:
        """Return ``value`` converted to the default's type, or raise :class:`ParameterError`."""
        d = self.default
        if isinstance(d, bool):
            if not isinstance(value, bool):
                raise ParameterError(f'{self.name}: must be a bool (got {value!r})')
            return value
        if isinstance(d, (int, float)):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f'{self.name}: must be a number {self.allowed()} '
                                     f'(got {value!r})')
            if isinstance(d, int) and not isinstance(value, int):
                raise ParameterError(f'{self.name}: must be an integer {self.allowed()} '
                                     f'(got {value!r})')
            v = type(d)(value)
            bad = (not math.isfinite(v)
                   or (self.positive and v <= 0)
                   or (self.low is not None and v < self.low)
                   or (self.high is not None and v > self.high))
            if bad:
                raise ParameterError(f'{self.name}: must be {self.allowed()} (got {value!r})')
            return v
        if isinstance(d, str):
            if not isinstance(value, str):
                raise ParameterError(f'{self.name}: must be a string (got {value!r})')
            if self.choices is not None and value not in self.choices:
                raise ParameterError(f'{self.name}: must be {self.allowed()} (got {value!r})')
            return value
        if isinstance(d, (list, tuple)):
            if not isinstance(value, (list, tuple)) or isinstance(value, str):
                raise ParameterError(f'{self.name}: must be a list (got {value!r})')
            vals = list(value)
            if len(vals) < self.min_length:
                raise ParameterError(f'{self.name}: needs at least {self.min_length} entries '
                                     f'(got {len(vals)})')
            return tuple(vals)
        raise TypeError(f'{self.name}: unsupported default type {type(d).__name__}')

    def descriptor(self) -> ParameterDescriptor:
        desc = ParameterDescriptor(name=self.name, description=self.description,
                                   read_only=self.read_only)
        if self.choices is not None:
            desc.additional_constraints = self.allowed()
        d = self.default
        if (isinstance(d, float) and not isinstance(d, bool)
                and self.low is not None and self.high is not None):
            # step 0.0: continuous values
            desc.floating_point_range = [FloatingPointRange(
                from_value=float(self.low), to_value=float(self.high), step=0.0)]
        elif (isinstance(d, int) and not isinstance(d, bool)
              and self.low is not None and self.high is not None):
            desc.integer_range = [IntegerRange(from_value=int(self.low),
                                               to_value=int(self.high), step=1)]
        elif self.positive:
            desc.additional_constraints = 'must be > 0'
        return desc


def declare_config(node, specs: Sequence[Param], cls, on_change: Callable[[Any], None] | None = None):
    """Declare ``specs`` on ``node``, return ``cls(**values)`` and validate runtime changes.

    Parameters
    ----------
    node : rclpy.node.Node
    specs : sequence of Param
        One per field of the frozen dataclass ``cls``.
    cls : type
        Frozen dataclass whose fields are the parameter names.
    on_change : callable, optional
        Called with the new ``cls`` instance after an accepted runtime change.

    Raises
    ------
    ParameterError
        A start-up value (from a params file or overrides) is invalid; names it and its range.
    """
    from rclpy.exceptions import (InvalidParameterTypeException,
                                  InvalidParameterValueException)
    by_name = {p.name: p for p in specs}
    values = {}
    for p in specs:
        default = list(p.default) if isinstance(p.default, tuple) else p.default
        try:
            param = node.declare_parameter(p.name, default, p.descriptor())
        except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
            raise ParameterError(f'{p.name}: must be {p.allowed()} ({exc})') from None
        values[p.name] = p.check(param.value)
    state = {'config': cls(**values)}

    def _on_set(params) -> SetParametersResult:
        changes = {}
        for prm in params:
            spec = by_name.get(prm.name)
            if spec is None:
                continue  # e.g. use_sim_time: handled by rclpy
            try:
                changes[prm.name] = spec.check(prm.value)
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        if changes:
            try:
                new = dataclasses.replace(state['config'], **changes)
            except (ValueError, TypeError) as exc:  # cross-field checks in __post_init__
                return SetParametersResult(successful=False, reason=str(exc))
            state['config'] = new
            if on_change is not None:
                on_change(new)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(_on_set)
    return state['config']


# --------------------------------------------------------------------------- JointState
@dataclass(frozen=True)
class JointSample:
    """A validated JointState in a fixed joint order."""

    stamp_ns: int
    position: np.ndarray        # [rad]
    velocity: np.ndarray        # [rad/s]
    effort: np.ndarray | None   # [Nm] (None if the reader does not require it)

    @property
    def t(self) -> float:
        """Stamp [s]."""
        return self.stamp_ns * 1e-9


class JointStateReader:
    """Validate ``sensor_msgs/JointState`` and return arrays in the order of ``names``.

    A message is rejected (``read`` returns ``None``) when: the names are duplicated,
    missing or unknown; a required field's length differs from the names'; a required value
    is NaN/inf or outside its range; or its stamp is older than the last accepted one
    (equal stamps are accepted: the lockstep bridge re-publishes a state whose command was
    lost).  Each rejection is counted in :attr:`rejections` by reason and logged as an error
    at most once per ``log_period`` seconds per reason.  :attr:`last` keeps the last good
    sample.

    Parameters
    ----------
    names : sequence of str
        Joint names in the order the caller wants.
    require_effort : bool
        Whether ``effort`` must be present (link joint states: spring torque).
    max_abs_position, max_abs_velocity, max_abs_effort : float
        Range limits [rad], [rad/s], [Nm].
    logger : rclpy logger, optional
    label : str
        Topic name used in messages.
    as_arrays : bool
        Fields of the returned samples as float arrays (default) or as tuples of floats
        (cheaper, for nodes that only do scalar arithmetic on them).
    """

    def __init__(self, names: Sequence[str], *, require_effort: bool = False,
                 max_abs_position: float = 2 * math.pi, max_abs_velocity: float = 200.0,
                 max_abs_effort: float = 100.0, logger=None, label: str = 'joint_states',
                 log_period: float = 1.0, as_arrays: bool = True):
        self.names = tuple(names)
        if len(set(self.names)) != len(self.names) or not self.names:
            raise ValueError(f'{label}: joint names must be unique and non-empty')
        self._index_of = {n: i for i, n in enumerate(self.names)}
        self.require_effort = require_effort
        self.limits = (float(max_abs_position), float(max_abs_velocity), float(max_abs_effort))
        self.logger = logger
        self.label = label
        self.log_period = log_period
        self.as_arrays = as_arrays
        self.rejections: collections.Counter = collections.Counter()
        self.accepted = 0
        self.last: JointSample | None = None
        self._order_cache: tuple | None = None   # (names tuple, permutation array)
        self._identity_cache = (None, False)      # (id of perm, perm is the identity)

    @property
    def rejected(self) -> int:
        return sum(self.rejections.values())

    def _reject(self, reason: str, detail: str) -> None:
        self.rejections[reason] += 1
        if self.logger is not None:
            self.logger.error(f'{self.label}: rejected message: {detail}',
                              throttle_duration_sec=self.log_period)
        return None

    def _permutation(self, names) -> np.ndarray | str:
        key = tuple(names)
        cache = self._order_cache
        if cache is not None and cache[0] == key:
            return cache[1]
        if len(set(key)) != len(key):
            return 'duplicate joint names'
        unknown = [n for n in key if n not in self._index_of]
        if unknown:
            return f'unknown joint name {unknown[0]!r}'
        if len(key) != len(self.names):
            missing = [n for n in self.names if n not in key]
            return f'missing joint name {missing[0]!r}'
        pos_in_msg = {n: i for i, n in enumerate(key)}
        perm = np.array([pos_in_msg[n] for n in self.names], dtype=np.intp)
        self._order_cache = (key, perm)
        return perm

    def _identity(self, perm) -> bool:
        key = id(perm)
        if self._identity_cache[0] != key:
            self._identity_cache = (key, bool(np.array_equal(perm, np.arange(len(perm)))))
        return self._identity_cache[1]

    def read(self, msg) -> JointSample | None:
        """Validate ``msg`` — a ``sensor_msgs/JointState`` or its serialized bytes (a
        ``raw=True`` subscription) — and return a :class:`JointSample` or ``None`` (rejected,
        counted)."""
        if isinstance(msg, (bytes, bytearray, memoryview)):
            try:
                f = decode_joint_state(msg)
            except WireError as exc:
                return self._reject('malformed', f'malformed message ({exc})')
            return self.read_fields(f.stamp_ns, f.name, f.position, f.velocity, f.effort)
        try:
            stamp_ns = stamp_to_ns(msg.header.stamp)
            names = tuple(msg.name)
            position, velocity = msg.position, msg.velocity
            effort = msg.effort if self.require_effort else ()
        except (AttributeError, TypeError, ValueError) as exc:
            return self._reject('malformed', f'malformed message ({exc})')
        return self.read_fields(stamp_ns, names, position, velocity, effort)

    def read_fields(self, stamp_ns: int, names, position, velocity, effort=()
                    ) -> JointSample | None:
        """:meth:`read` on the message's fields (``names`` a tuple of str)."""
        perm = self._permutation(names)
        if isinstance(perm, str):
            return self._reject('names', perm)
        n = len(names)
        lim_p, lim_v, lim_e = self.limits
        fields = [('position', position, lim_p), ('velocity', velocity, lim_v)]
        if self.require_effort:
            fields.append(('effort', effort, lim_e))
        out = []
        identity = self._identity(perm)
        for fname, data, lim in fields:
            if len(data) != n:
                return self._reject('length', f'{fname} has {len(data)} entries for {n} names')
            # One comparison per value catches NaN, inf and out-of-range (NaN <= lim is
            # False); the reason is sorted out only for a rejected message.
            for x in data:
                if not -lim <= x <= lim:
                    if not all(map(math.isfinite, data)):
                        return self._reject('non_finite', f'{fname} contains NaN/inf')
                    return self._reject('range', f'{fname} outside +-{lim}')
            if self.as_arrays:
                a = np.array(data, dtype=float)
                out.append(a if identity else a[perm])
            else:
                if not identity:
                    out.append(tuple(float(data[i]) for i in perm))
                else:
                    out.append(data if type(data) is tuple else tuple(map(float, data)))
        if self.last is not None and stamp_ns < self.last.stamp_ns:
            return self._reject('stamp', f'stamp went backwards ({stamp_ns} ns < '
                                f'{self.last.stamp_ns} ns)')
        sample = JointSample(stamp_ns, out[0], out[1], out[2] if self.require_effort else None)
        self.last = sample
        self.accepted += 1
        return sample


def odometry_fields(msg) -> tuple:
    """``(stamp_ns, position, orientation, linear, angular)`` of a ``nav_msgs/Odometry`` or
    of its serialized bytes (tuples of floats; twist in the body frame).

    Raises
    ------
    ValueError
        Malformed bytes (:class:`~modal_jump.nodes.wire.WireError`) or message.
    """
    if isinstance(msg, (bytes, bytearray, memoryview)):
        f = decode_odometry(msg)
        return f.stamp_ns, f.position, f.orientation, f.linear, f.angular
    try:
        p, o = msg.pose.pose.position, msg.pose.pose.orientation
        v, w = msg.twist.twist.linear, msg.twist.twist.angular
        return (stamp_to_ns(msg.header.stamp), (p.x, p.y, p.z), (o.x, o.y, o.z, o.w),
                (v.x, v.y, v.z), (w.x, w.y, w.z))
    except AttributeError as exc:
        raise ValueError(f'malformed odometry ({exc})') from None


# --------------------------------------------------------------------------- watchdog
class StaleWatchdog:
    """Stale-input detector on the node's clock.

    ``feed(now_ns)`` at each accepted input; ``check(now_ns)`` returns ``'stale'`` on the
    transition to stale (no input for longer than ``timeout``), ``'resumed'`` on the first
    ``feed`` after being stale (via :meth:`feed`'s return value), else ``None``.  Before the
    first input the watchdog is not armed (a node that never got data is "waiting", not
    "stale").
    """

    def __init__(self, timeout: float):
        if not (math.isfinite(timeout) and timeout > 0.0):
            raise ValueError(f'timeout: must be finite and > 0 [s] (got {timeout})')
        self.timeout_ns = int(round(timeout * 1e9))
        self.last_ns: int | None = None
        self.stale = False
        self.trips = 0

    def feed(self, now_ns: int) -> str | None:
        self.last_ns = int(now_ns)
        if self.stale:
            self.stale = False
            return 'resumed'
        return None

    def check(self, now_ns: int) -> str | None:
        if self.last_ns is None or self.stale:
            return None
        if int(now_ns) - self.last_ns > self.timeout_ns:
            self.stale = True
            self.trips += 1
            return 'stale'
        return None


# --------------------------------------------------------------------------- diagnostics
class DiagnosticsPublisher:
    """Publish one ``DiagnosticStatus`` on ``/diagnostics`` every ``period`` seconds.

    ``status_fn() -> (level, message, values)`` supplies the content; ``level`` is one of
    ``DiagnosticStatus.OK/WARN/ERROR``, ``values`` a mapping of key -> number/str.
    """

    OK = DiagnosticStatus.OK
    WARN = DiagnosticStatus.WARN
    ERROR = DiagnosticStatus.ERROR

    def __init__(self, node, status_fn: Callable[[], tuple], period: float = 1.0,
                 hardware_id: str = 'modal_jump'):
        self._node = node
        self._fn = status_fn
        self._name = f'{node.get_name()}'
        self._hw = hardware_id
        self.pub = node.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self.timer = node.create_timer(period, self.publish)

    @staticmethod
    def _fmt(v) -> str:
        if isinstance(v, float):
            return f'{v:.6g}'
        return str(v)

    def publish(self) -> None:
        level, message, values = self._fn()
        st = DiagnosticStatus(level=level, name=self._name, message=message,
                              hardware_id=self._hw)
        st.values = [KeyValue(key=str(k), value=self._fmt(v)) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self._node.get_clock().now().to_msg()
        arr.status = [st]
        self.pub.publish(arr)


# --------------------------------------------------------------------------- start gate
def parse_start_when(text: str, name: str = 'start_when') -> dict:
    """``"/topic:N,/other:M"`` -> ``{'/topic': N, ...}`` (minimum matched subscriptions per
    own publisher before a node starts the loop); ``''`` -> ``{}``.  :class:`ParameterError`
    names the bad entry."""
    out = {}
    for item in (x.strip() for x in str(text).split(',')):
        if not item:
            continue
        topic, sep, count = item.rpartition(':')
        try:
            n = int(count)
        except ValueError:
            n = -1
        if not sep or not topic.startswith('/') or n < 0:
            raise ParameterError(f"{name}: entries must look like '/topic:N' with N >= 0 "
                                 f'(got {item!r})')
        out[topic] = n
    return out


# --------------------------------------------------------------------------- executors
#: executor kinds for :func:`make_executor` (node parameter / ``--executor`` / ``MJ_EXECUTOR``)
EXECUTORS = ('events', 'single')
#: rclpy's default QoS-event handlers (incompatible-QoS / liveliness warnings) add waitables
#: to every executor wait; the 1 kHz endpoints go without them (pass as ``event_callbacks=``).
try:
    from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
    QUIET_PUB = PublisherEventCallbacks(use_default_callbacks=False)
    QUIET_SUB = SubscriptionEventCallbacks(use_default_callbacks=False)
except ImportError:   # pragma: no cover - older rclpy
    QUIET_PUB = QUIET_SUB = None


class DrainedSubscriptions:
    """High-rate subscriptions read in batches by one timer, not one executor callback per
    message.

    For nodes that need every sample but not within the millisecond (efficiency: integrals
    by stamp; mode matching: decimated modes, plans keyed by stamp).  Every ``period``
    seconds (and whenever the node calls :meth:`drain`, e.g. before handling an event that
    refers to recent stamps) all waiting messages are taken as CDR bytes, round robin over
    the subscriptions (so streams paired by stamp stay interleaved), and passed to their
    callbacks.  At 1 kHz this costs a few µs per message instead of the executor's
    wake-up, dispatch and message conversion (docs/notes/ros_loop.md).

    The subscriptions are created on the node (they are in the graph, counted by the
    publishers' ``get_subscription_count``) but not handed to the executor: rclpy's
    ``_rclpy.Subscription`` is used directly.  If that private API is missing (another
    rclpy), or ``period`` is 0, they are ordinary ``raw=True`` subscriptions with one callback
    per message, the same callbacks.  Their QoS depth must hold ``period`` times the message
    rate (a batch that fills the depth is counted in :attr:`overflows`: samples may be lost).
    """

    def __init__(self, node, period: float):
        self._node = node
        self._subs: list = []        # [handle, msg_type, callback, depth]
        self.taken = 0
        self.max_batch = 0
        self.overflows = 0
        self.batched = False
        if period > 0:
            try:
                from rclpy.impl.implementation_singleton import rclpy_implementation
                from rclpy.type_support import check_is_valid_msg_type
                self._impl = rclpy_implementation
                self._check_type = check_is_valid_msg_type
                self.batched = hasattr(rclpy_implementation, 'Subscription')
            except ImportError:   # pragma: no cover - other rclpy
                self.batched = False
        self._timer = node.create_timer(period, self.drain) if self.batched else None

    def add(self, msg_type, topic: str, qos: QoSProfile, callback: Callable) -> None:
        """Subscribe ``topic``; ``callback(bytes)`` gets each serialized message."""
        node = self._node
        if not self.batched:
            node.create_subscription(msg_type, topic, callback, qos, raw=True,
                                     event_callbacks=QUIET_SUB)
            return
        self._check_type(msg_type)        # imports the type support, as create_subscription
        with node.handle:
            handle = self._impl.Subscription(node.handle, msg_type, topic,
                                             qos.get_c_qos_profile())
        self._subs.append([handle, msg_type, callback, int(qos.depth)])

    def drain(self) -> int:
        """Take and dispatch every waiting message; returns how many."""
        active = list(self._subs)
        counts = [0] * len(active)
        idx = list(range(len(active)))
        total = 0
        while idx:
            for i in tuple(idx):
                handle, msg_type, callback, _ = active[i]
                with handle:
                    r = handle.take_message(msg_type, True)
                if r is None:
                    idx.remove(i)
                    continue
                counts[i] += 1
                total += 1
                callback(r[0])
        for (_, _, _, depth), c in zip(active, counts):
            if c >= depth:
                self.overflows += 1
        self.taken += total
        self.max_batch = max(self.max_batch, total)
        return total

    def destroy(self) -> None:
        for s in self._subs:
            s[0].destroy_when_not_in_use()
        self._subs = []
        if self._timer is not None:
            self._timer.cancel()


def default_executor_kind() -> str:
    """``MJ_EXECUTOR`` if set to one of :data:`EXECUTORS`, else ``'events'``."""
    import os
    kind = os.environ.get('MJ_EXECUTOR', 'events').strip().lower()
    return kind if kind in EXECUTORS else 'events'


def make_executor(kind: str | None = None, context=None):
    """``'events'``: rclpy's ``experimental.EventsExecutor`` (C++ event queue: ~3x less CPU per
    1 kHz message than the ``SingleThreadedExecutor`` here, fewer lost samples);
    ``'single'``: ``SingleThreadedExecutor``.  Falls back to ``'single'`` if the events
    executor is not available.  Spin either with :func:`spin_until_shutdown`."""
    from rclpy.executors import SingleThreadedExecutor
    kind = kind or default_executor_kind()
    if kind not in EXECUTORS:
        raise ParameterError(f'executor: must be one of {", ".join(EXECUTORS)} (got {kind!r})')
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            kind = 'single'
        else:
            return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin_until_shutdown(executor, context=None, period: float = 0.1) -> None:
    """Spin until the context shuts down (SIGINT/SIGTERM via rclpy's signal handlers).

    Why not ``executor.spin()``: rclpy 7.1.6's EventsExecutor ``spin()`` (no timeout)
    dispatched nothing and did not return on SIGINT here (timers never fired, SIGKILL needed;
    measured in a two-process experiment, see docs/notes/bench.md).  ``spin_once(timeout)``
    dispatches normally and returns at least every ``period`` s, so shutdown is seen.
    """
    import rclpy as _rclpy
    ctx = context or _rclpy.get_default_context()
    while ctx.ok():
        executor.spin_once(timeout_sec=period)


# --------------------------------------------------------------------------- main idiom
def _executor_parameter(node) -> str:
    """Declare ``executor`` on ``node`` (read-only, default :func:`default_executor_kind`)."""
    spec = Param('executor', default_executor_kind(), 'executor of this process: '
                 "'events' (rclpy experimental EventsExecutor) or 'single' "
                 '(SingleThreadedExecutor)', choices=EXECUTORS, read_only=True)
    if node.has_parameter('executor'):
        return spec.check(node.get_parameter('executor').value)
    return spec.check(node.declare_parameter('executor', spec.default,
                                             spec.descriptor()).value)


def run_node(factory: Callable[[], Any], args=None, executor_factory=None) -> int:
    """Jazzy ``main()``: init, build the node, spin, clean up; returns the exit status.

    ``rclpy.init()`` returns None on Jazzy (no context manager).  SIGINT/SIGTERM shut the
    context down (rclpy's signal handlers), which ends :func:`spin_until_shutdown` (or raises
    ``ExternalShutdownException`` / ``KeyboardInterrupt``); ``destroy_node`` runs in
    ``finally`` so nodes can close files.  An invalid parameter ends the process with
    status 2 and a message naming the parameter and its allowed range.  The executor is the
    node parameter ``executor`` ('events' default, 'single'; env ``MJ_EXECUTOR`` changes
    the default).
    """
    rclpy.init(args=args)
    node = None
    status = 0
    try:
        node = factory()
        if executor_factory is not None:
            ex = executor_factory()
        else:
            ex = make_executor(_executor_parameter(node))
        ex.add_node(node)
        spin_until_shutdown(ex)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParameterError as exc:
        print(f'invalid parameter: {exc}', file=sys.stderr)
        status = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status


def as_mapping(obj) -> Mapping[str, Any]:
    """Dataclass -> dict (for diagnostics and logs)."""
    return dataclasses.asdict(obj)
