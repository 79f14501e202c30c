"""Validated input: ``sensor_msgs/JointState`` by joint name, the robot state stream, and
``nav_msgs/Odometry`` fields.

All accept the message object or its serialized CDR bytes (a ``raw=True`` subscription,
decoded by :mod:`modal_jump.nodes.wire`).

The robot state stream (:class:`StateLayout`, :class:`RobotStateReader`) is the one
``sensor_msgs/JointState`` per control step on ``/joint_states``: the link joints, the motors
as their own joints (``<joint>_motor``) and the planar base joints of the URDF, the way
ros2_control's joint_state_broadcaster lists every joint of a series-elastic drive.
"""
from __future__ import annotations

import collections
import math
import time
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from modal_jump.nodes.stamps import stamp_to_ns
from modal_jump.nodes.wire import (
    JointStateEncoder, WireError, decode_joint_state, decode_odometry)

__all__ = ['StampWindow', 'SourcePin', 'graph_publishers', 'state_size_bound', 'PhaseEventFilter',
           'JointSample', 'JointStateReader', 'MOTOR_SUFFIX', 'StateLayout', 'RobotState',
           'RobotStateReader', 'odometry_fields']


class StampWindow:
    """Stamp check of one stream: a bounded window after the last accepted stamp, with
    re-synchronisation to a source whose time jumped.

    A stamp ``t`` is in the window when ``last <= t <= last + max_step_ns`` (equal stamps are
    accepted: the lockstep bridge re-publishes a state whose command was lost).  Outside it
    the message is rejected: ``'stamp'`` (older than the last accepted one) or
    ``'stamp_ahead'`` (more than ``max_step_ns`` ahead: one forged future stamp must not make
    every later real message "old").  A source whose time restarted (a new bridge, time back
    to 0) or jumped is re-synced to once ``resync_count`` consecutive rejected stamps are
    consistent among themselves (each in the window of the one before) and no stamp was
    accepted for ``quiet_ns`` of wall time (the old stream has stopped): the last of them is
    accepted and :attr:`resyncs` counts it.  An accepted in-window stamp drops the
    candidate, so while the real stream flows (the lockstep bridge re-publishes its state
    every ``command_timeout`` while it waits) another publisher never re-syncs the reader.
    With a ``source`` (:class:`SourcePin`) a re-sync back in time also needs a publisher of
    the stream's first accepted stamp to have left the graph (a restarted bridge is a new
    publisher): a flood of old stamps from another publisher that holds the real states back
    for ``quiet_ns`` does not take the reader over while the source it follows is still
    there (refused re-syncs are counted in :attr:`refused_resyncs`).  A re-sync forward (the
    followed source after a gap of lost states) needs no graph change.

    Parameters
    ----------
    max_step_ns : int or None
        Window [ns]; None: no upper bound (only "never backwards", no re-sync).
    resync_count : int
        Consistent out-of-window stamps that re-sync (>= 2).
    quiet_ns : int
        Wall time without an accepted stamp before a re-sync [ns] (>= 0).
    wall_ns : callable
        Wall clock [ns] (``time.monotonic_ns``; tests pass their own).
    source : SourcePin, optional
        The stream's publishers; pinned at the first accepted stamp and at each re-sync.
    """

    def __init__(self, max_step_ns: int | None = None, resync_count: int = 3,
                 quiet_ns: int = 250_000_000, wall_ns=time.monotonic_ns,
                 source: 'SourcePin | None' = None):
        if max_step_ns is not None and max_step_ns <= 0:
            raise ValueError(f'max_step_ns: must be > 0 (got {max_step_ns})')
        if resync_count < 2:
            raise ValueError(f'resync_count: must be >= 2 (got {resync_count})')
        if quiet_ns < 0:
            raise ValueError(f'quiet_ns: must be >= 0 (got {quiet_ns})')
        self.max_step_ns = None if max_step_ns is None else int(max_step_ns)
        self.resync_count = int(resync_count)
        self.quiet_ns = int(quiet_ns)
        self._wall_ns = wall_ns
        self._accepted_wall_ns = 0
        self.last_ns: int | None = None
        self.resyncs = 0
        self.refused_resyncs = 0
        self.source = source
        self._cand_ns: int | None = None
        self._cand_n = 0

    def check(self, stamp_ns: int) -> str | None:
        """``None``: accept ``stamp_ns`` (now the last accepted one), ``'resync'``: accept
        after a re-sync, else the rejection reason (``'stamp'``, ``'stamp_ahead'``).
        """
        last, w = self.last_ns, self.max_step_ns
        if last is None or (stamp_ns >= last and (w is None or stamp_ns - last <= w)):
            self.last_ns = stamp_ns
            self._cand_ns, self._cand_n = None, 0
            if w is not None:
                self._accepted_wall_ns = self._wall_ns()
            src = self.source
            if src is not None and not src.pinned:
                src.pin()
            return None
        reason = 'stamp' if stamp_ns < last else 'stamp_ahead'
        if w is None:
            return reason
        c = self._cand_ns
        if c is not None and c <= stamp_ns <= c + w:
            self._cand_n += 1
        else:
            self._cand_n = 1
        self._cand_ns = stamp_ns
        if (self._cand_n >= self.resync_count
                and self._wall_ns() - self._accepted_wall_ns >= self.quiet_ns):
            src = self.source
            if src is not None and stamp_ns < last and not src.source_gone():
                self.refused_resyncs += 1
                return reason
            if src is not None:
                src.pin(refresh=True)
            self.last_ns = stamp_ns
            self._accepted_wall_ns = self._wall_ns()
            self._cand_ns, self._cand_n = None, 0
            self.resyncs += 1
            return 'resync'
        return reason


class SourcePin:
    """The publishers a state stream came from, read from the ROS graph.

    rclpy's message info carries no publisher identity here, so a message cannot be
    attributed to its sender; the graph can say whether the sender a reader follows is still
    there.  :meth:`pin` records the publishers of the topic (their GIDs) when the reader
    accepts its first stamp (and again at a re-sync); :meth:`source_gone` is True when one of
    them has left the graph (a restarted bridge is a new publisher) or nothing was pinned.
    The graph is read at most once per ``period_ns`` of wall time (a flood asks at every
    message).

    Parameters
    ----------
    publishers : callable
        ``publishers() -> iterable`` of the topic's publisher GIDs (hashable), e.g. from a
        node's ``get_publishers_info_by_topic``.
    period_ns : int
        Wall time [ns] a graph answer is reused.
    wall_ns : callable
        Wall clock [ns].
    """

    def __init__(self, publishers, period_ns: int = 100_000_000, wall_ns=time.monotonic_ns):
        self.publishers = publishers
        self.period_ns = int(period_ns)
        self._wall_ns = wall_ns
        self.pinned: frozenset = frozenset()
        self._seen: frozenset = frozenset()
        self._seen_wall_ns: int | None = None

    def _current(self, refresh: bool = False) -> frozenset:
        now = self._wall_ns()
        if refresh or self._seen_wall_ns is None or now - self._seen_wall_ns >= self.period_ns:
            self._seen = frozenset(self.publishers())
            self._seen_wall_ns = now
        return self._seen

    def pin(self, refresh: bool = False) -> None:
        """Follow the publishers on the graph now."""
        self.pinned = self._current(refresh)

    def source_gone(self) -> bool:
        """Whether a pinned publisher has left the graph (True with none pinned)."""
        return not self.pinned or not self.pinned <= self._current()


def graph_publishers(node, topic: str):
    """``() -> [GID bytes]`` of the publishers of ``topic`` seen by ``node`` (the
    ``publishers`` of :class:`SourcePin`).
    """
    return lambda: [bytes(i.endpoint_gid) for i in node.get_publishers_info_by_topic(topic)]


#: [bytes] per joint beyond the reader's own in :func:`state_size_bound`: a name of up to
#: 32 bytes and its three doubles
_EXTRA_JOINT_BYTES = 4 + 32 + 4 + 3 * 8
#: [bytes] room for a ``header.frame_id`` in :func:`state_size_bound`
_FRAME_ID_BYTES = 256


def state_size_bound(names: Sequence[str], extra_joints: int = 16) -> int:
    """Largest serialized ``sensor_msgs/JointState`` a reader of ``names`` decodes [bytes].

    The CDR size of a state of exactly these joints (position, velocity and effort each),
    plus a ``header.frame_id`` of up to 256 bytes and ``extra_joints`` more joints with
    names of up to 32 bytes (joints of the message the reader ignores, e.g. the efficiency
    node's base joints): for the quadruped's 11 joints 1 788 bytes.  A longer message is not
    a state of this robot; rejecting it on its length keeps the cost of every message to a
    few µs (decoding a 100 000-name message takes about half a second).
    """
    n = len(names)
    exact = len(JointStateEncoder(names).encode(0, (0.0,) * n, (0.0,) * n, (0.0,) * n))
    return exact + _FRAME_ID_BYTES + extra_joints * _EXTRA_JOINT_BYTES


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
    is NaN/inf or outside its range; or its stamp is outside the window of
    :class:`StampWindow` (older than the last accepted one, or with ``max_stamp_step`` set,
    more than that ahead of it; equal stamps are accepted).  Serialized bytes longer than
    ``max_bytes`` are rejected (``'oversized'``) before they are decoded: the cost of a
    message is bounded whatever its size.  Each rejection is counted in
    :attr:`rejections` by reason and logged as an error at most once per ``log_period``
    seconds per reason.  :attr:`last` keeps the last good sample.

    Parameters
    ----------
    names : sequence of str
        Joint names in the order the caller wants.
    require_effort : bool
        Whether ``effort`` must be present (link joint states: spring torque).
    max_abs_position, max_abs_velocity, max_abs_effort : float or sequence of float
        Range limits [rad], [rad/s], [Nm]; a sequence gives one limit per name of ``names``
        (a stream that mixes revolute and prismatic joints).
    logger : rclpy logger, optional
    label : str
        Topic name used in messages.
    as_arrays : bool
        Fields of the returned samples as float arrays (default) or as tuples of floats
        (cheaper, for nodes that only do scalar arithmetic on them).
    ignore_unknown : bool
        Accept joints of the message that are not in ``names`` (a node that reads part of
        the robot state); their values must still be finite.
    max_stamp_step : float or None
        Stamp window [s] (:class:`StampWindow`); None: stamps only never backwards.
    resync_count, resync_quiet : int, float
        Consistent out-of-window stamps, and wall time [s] without an accepted one, after
        which the reader re-syncs to the source.
    on_resync : callable, optional
        ``on_resync(previous_ns, new_ns)`` when the reader re-synced (before the sample is
        returned): a source whose time restarted has ``new_ns < previous_ns``.
    source : SourcePin, optional
        Re-sync only when the followed publisher left the graph (:class:`StampWindow`).
    max_bytes : int or None
        Longest serialized message decoded [bytes]; None: :func:`state_size_bound` of
        ``names``.
    """

    def __init__(self, names: Sequence[str], *, require_effort: bool = False,
                 max_abs_position=2 * math.pi, max_abs_velocity=200.0,
                 max_abs_effort=100.0, logger=None, label: str = 'joint_states',
                 log_period: float = 1.0, as_arrays: bool = True,
                 ignore_unknown: bool = False, max_stamp_step: float | None = None,
                 resync_count: int = 3, resync_quiet: float = 0.25, on_resync=None,
                 source: SourcePin | None = None, max_bytes: int | None = None):
        self.names = tuple(names)
        self.window = StampWindow(None if max_stamp_step is None
                                  else int(round(max_stamp_step * 1e9)), resync_count,
                                  int(round(resync_quiet * 1e9)), source=source)
        self.max_bytes = state_size_bound(self.names) if max_bytes is None else int(max_bytes)
        self.on_resync = on_resync
        self.ignore_unknown = ignore_unknown
        if len(set(self.names)) != len(self.names) or not self.names:
            raise ValueError(f'{label}: joint names must be unique and non-empty')
        self._index_of = {n: i for i, n in enumerate(self.names)}
        self.require_effort = require_effort
        self.limits = tuple(self._limit(v, label) for v in (max_abs_position, max_abs_velocity,
                                                             max_abs_effort))
        self.logger = logger
        self.label = label
        self.log_period = log_period
        self.as_arrays = as_arrays
        self.rejections: collections.Counter = collections.Counter()
        self._log_after: dict = {}      # reason -> wall time [s] of its next error log
        self.accepted = 0
        self.last: JointSample | None = None
        # (names tuple, permutation array, limits in message order, perm is the identity)
        self._order_cache: tuple | None = None

    def _limit(self, value, label: str):
        if isinstance(value, (int, float)):
            return float(value)
        lims = tuple(float(v) for v in value)
        if len(lims) != len(self.names):
            raise ValueError(f'{label}: {len(lims)} limits for {len(self.names)} joint names')
        return lims

    @property
    def rejected(self) -> int:
        return sum(self.rejections.values())

    def _reject(self, reason: str, detail: str) -> None:
        self.rejections[reason] += 1
        if self.logger is not None:
            # throttled here: rclpy's throttled call costs ~80 µs even when it logs nothing
            # (it inspects the caller's frame), too much per message of a flood
            now = time.monotonic()
            if now >= self._log_after.get(reason, -math.inf):
                self._log_after[reason] = now + self.log_period
                self.logger.error(f'{self.label}: rejected message: {detail}')
        return None

    def _out_of_range(self, fname: str, data, lim: float) -> None:
        if not all(map(math.isfinite, data)):
            return self._reject('non_finite', f'{fname} contains NaN/inf')
        return self._reject('range', f'{fname} outside +-{lim}')

    def _permutation(self, names) -> np.ndarray | str:
        key = tuple(names)
        cache = self._order_cache
        if cache is not None and cache[0] == key:
            return cache[1]
        if len(set(key)) != len(key):
            return 'duplicate joint names'
        unknown = [n for n in key if n not in self._index_of]
        if unknown and not self.ignore_unknown:
            return f'unknown joint name {unknown[0]!r}'
        missing = [n for n in self.names if n not in key]
        if missing:
            return f'missing joint name {missing[0]!r}'
        pos_in_msg = {n: i for i, n in enumerate(key)}
        perm = np.array([pos_in_msg[n] for n in self.names], dtype=np.intp)
        # per-name limits in message order (scalars as they are; an ignored joint: finite)
        lims = tuple(lim if isinstance(lim, float) else
                     tuple(lim[self._index_of[n]] if n in self._index_of else math.inf
                           for n in key) for lim in self.limits)
        identity = len(key) == len(self.names) and bool(np.array_equal(perm,
                                                                        np.arange(len(perm))))
        self._order_cache = (key, perm, lims, identity)
        return perm

    def read(self, msg) -> JointSample | None:
        """Validate ``msg`` — a ``sensor_msgs/JointState`` or its serialized bytes (a
        ``raw=True`` subscription) — and return a :class:`JointSample` or ``None`` (rejected,
        counted).
        """
        if isinstance(msg, (bytes, bytearray, memoryview)):
            if len(msg) > self.max_bytes:
                return self._reject('oversized', f'{len(msg)} bytes, more than the '
                                    f'{self.max_bytes} of a state of these joints')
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
        _, _, (lim_p, lim_v, lim_e), identity = self._order_cache
        fields = [('position', position, lim_p), ('velocity', velocity, lim_v)]
        if self.require_effort:
            fields.append(('effort', effort, lim_e))
        for fname, data, lim in fields:
            if len(data) != n:
                return self._reject('length', f'{fname} has {len(data)} entries for {n} names')
            # One comparison per value catches NaN, inf and out-of-range (NaN <= lim is
            # False); the reason is sorted out only for a rejected message.
            if type(lim) is float:
                for x in data:
                    if not -lim <= x <= lim:
                        return self._out_of_range(fname, data, lim)
            else:
                for x, b in zip(data, lim):
                    if not -b <= x <= b:
                        return self._out_of_range(fname, data, b)
        previous = self.window.last_ns
        verdict = self.window.check(stamp_ns)
        if verdict == 'resync':
            if self.logger is not None:
                self.logger.warn(f'{self.label}: source time jumped from {previous} ns to '
                                 f'{stamp_ns} ns: re-synced')
            if self.on_resync is not None:
                self.on_resync(previous, stamp_ns)
        elif verdict is not None:
            return self._reject(verdict, f'stamp {stamp_ns} ns outside the window after '
                                f'{previous} ns')
        # the output only for an accepted message (a flood of old stamps costs less)
        out = []
        for _, data, _ in fields:
            if self.as_arrays:
                a = np.array(data, dtype=float)
                out.append(a if identity else a[perm])
            elif not identity:
                out.append(tuple(float(data[i]) for i in perm))
            else:
                out.append(data if type(data) is tuple else tuple(map(float, data)))
        sample = JointSample(stamp_ns, out[0], out[1], out[2] if self.require_effort else None)
        self.last = sample
        self.accepted += 1
        return sample


#: suffix of a motor's joint name: the motor of ``fore_thigh`` is ``fore_thigh_motor``
MOTOR_SUFFIX = '_motor'


@dataclass(frozen=True)
class StateLayout:
    """Joint names of the robot state message, in message order.

    ``links`` (``<leg>_thigh``, ``<leg>_pulley`` = paper q1, q2): position [rad], velocity
    [rad/s], effort = spring torque ``K (theta - q)`` [Nm].  ``motors`` (``<link>_motor``):
    motor position theta [rad], velocity [rad/s], effort = the same spring torque (the load
    the drive feels).  ``base`` (the URDF's planar base joints, ``base_x``, ``base_z``
    [, ``base_pitch``]): trunk position [m, m, rad] and velocity [m/s, m/s, rad/s] in the
    world frame, effort 0 (unactuated).
    """

    links: tuple
    motors: tuple
    base: tuple

    @classmethod
    def of(cls, link_names, base_names) -> 'StateLayout':
        links = tuple(link_names)
        return cls(links, tuple(n + MOTOR_SUFFIX for n in links), tuple(base_names))

    @property
    def names(self) -> tuple:
        return self.links + self.motors + self.base

    def message_fields(self, q, dq, tau, theta, dtheta, base_pose, base_twist) -> tuple:
        """``(position, velocity, effort)`` lists of the message from the robot's vectors
        (``base_pose``/``base_twist`` = (x, z, pitch) / (vx, vz, pitch rate), world frame;
        the hopper's base has no pitch joint, its entry is left out).
        """
        nb = len(self.base)
        tau = list(tau)
        return (list(q) + list(theta) + list(base_pose)[:nb],
                list(dq) + list(dtheta) + list(base_twist)[:nb],
                tau + tau + [0.0] * nb)


@dataclass(frozen=True)
class RobotState:
    """A validated robot state message, split by :class:`StateLayout`."""

    stamp_ns: int
    q: object              # link positions [rad] (array, or tuple with as_arrays=False)
    dq: object             # link velocities [rad/s]
    tau: object            # spring torques [Nm]
    theta: object          # motor positions [rad]
    dtheta: object         # motor velocities [rad/s]
    pose: object           # trunk (x, z, pitch) [m, m, rad], world frame
    twist: object          # trunk (vx, vz, pitch rate) [m/s, m/s, rad/s], world frame

    @property
    def t(self) -> float:
        """Stamp [s]."""
        return self.stamp_ns * 1e-9


class RobotStateReader:
    """Validate the robot state ``sensor_msgs/JointState`` (:class:`StateLayout`) by name.

    The rules of :class:`JointStateReader` (names matched in any order, lengths, NaN/inf,
    ranges, stamps in a window (:class:`StampWindow`), the size bound of the layout before
    decoding; rejections counted by reason in :attr:`rejections`),
    with one range per joint: link and motor positions ``max_abs_position`` [rad],
    velocities ``max_abs_velocity`` [rad/s], efforts ``max_abs_effort`` [Nm]; the trunk
    position ``max_abs_base_position`` [m] (pitch ``max_abs_position``), its speed
    ``max_abs_trunk_speed`` [m/s] (pitch rate ``max_abs_velocity``).

    :meth:`read` returns a :class:`RobotState` (arrays, or tuples with ``as_arrays=False``)
    or ``None``.
    """

    def __init__(self, layout: StateLayout, *, max_abs_position: float = 2 * math.pi,
                 max_abs_velocity: float = 200.0, max_abs_effort: float = 100.0,
                 max_abs_trunk_speed: float = 50.0, max_abs_base_position: float = 1e6,
                 logger=None, label: str = '/joint_states', log_period: float = 1.0,
                 as_arrays: bool = True, max_stamp_step: float | None = None,
                 resync_count: int = 3, resync_quiet: float = 0.25, on_resync=None,
                 source: SourcePin | None = None):
        self.layout = layout
        n_j = len(layout.links) + len(layout.motors)
        base_pos = [max_abs_base_position, max_abs_base_position, max_abs_position]
        base_vel = [max_abs_trunk_speed, max_abs_trunk_speed, max_abs_velocity]
        nb = len(layout.base)
        self.reader = JointStateReader(
            layout.names, require_effort=True,
            max_abs_position=[max_abs_position] * n_j + base_pos[:nb],
            max_abs_velocity=[max_abs_velocity] * n_j + base_vel[:nb],
            max_abs_effort=[max_abs_effort] * (n_j + nb), logger=logger, label=label,
            log_period=log_period, as_arrays=as_arrays, max_stamp_step=max_stamp_step,
            resync_count=resync_count, resync_quiet=resync_quiet, on_resync=on_resync,
            source=source)
        self.as_arrays = as_arrays
        n = len(layout.links)
        self._cuts = (n, 2 * n, 2 * n + nb)
        self._pad = (0.0,) * (3 - nb)
        self.last: RobotState | None = None

    @property
    def rejections(self) -> collections.Counter:
        return self.reader.rejections

    @property
    def rejected(self) -> int:
        return self.reader.rejected

    @property
    def accepted(self) -> int:
        return self.reader.accepted

    def read(self, msg) -> RobotState | None:
        """Validate ``msg`` (message or CDR bytes); a :class:`RobotState` or ``None``."""
        s = self.reader.read(msg)
        if s is None:
            return None
        a, b, c = self._cuts
        p, v, e = s.position, s.velocity, s.effort
        pose, twist = p[b:c], v[b:c]
        if self._pad:
            if self.as_arrays:
                pose = np.concatenate((pose, self._pad))
                twist = np.concatenate((twist, self._pad))
            else:
                pose, twist = tuple(pose) + self._pad, tuple(twist) + self._pad
        state = RobotState(s.stamp_ns, p[:a], v[:a], e[:a], p[a:b], v[a:b], pose, twist)
        self.last = state
        return state


class PhaseEventFilter:
    """``/phase_events`` accepted only from the stance node and only in order.

    Source: the message itself does not name its sender (and rclpy's message info carries no
    publisher identity here), so the graph decides: an event is accepted only while every
    publisher of ``topic`` belongs to a node named ``source``; with another publisher on the
    graph no event can be attributed and all are rejected (``'foreign_source'``, the
    foreign node named in the error).  A node that takes the stance node's name passes this
    check: restricting who may publish is the job of ROS 2 security (enclaves).

    Order, per leg and event name (``touchdown``, ``push_off``, ``takeoff``): the hop index
    and the stamp never decrease (``'order'``), and an event already accepted (same leg,
    name and hop) is not accepted again (``'repeat'``); a hop index back to 0 or 1 after a
    later one is a restarted stance node (accepted, counted in :attr:`restarts`).  Whole-robot
    events (``leg`` '') are
    checked for their source only.

    :meth:`accept` returns True or False; rejections are counted by reason in
    :attr:`rejections`.

    Parameters
    ----------
    publishers_of : callable
        ``publishers_of(topic)`` -> node names of its publishers (a node's
        ``get_publishers_info_by_topic``, mapped to ``node_name``).
    source : str
        Node name of the one legitimate publisher.
    """

    LEG_EVENTS = ('touchdown', 'push_off', 'takeoff')

    def __init__(self, publishers_of, source: str = 'stance_control_node', *,
                 topic: str = '/phase_events', logger=None, log_period: float = 1.0):
        self.publishers_of = publishers_of
        self.source = source
        self.topic = topic
        self.logger = logger
        self.log_period = log_period
        self.rejections: collections.Counter = collections.Counter()
        self.accepted = 0
        self.restarts = 0
        self._last = {}         # (leg, event) -> (hop, stamp_ns) of the last accepted one

    @property
    def rejected(self) -> int:
        return sum(self.rejections.values())

    def _reject(self, reason: str, detail: str) -> bool:
        self.rejections[reason] += 1
        if self.logger is not None:
            self.logger.error(f'{self.topic}: rejected event: {detail}',
                              throttle_duration_sec=self.log_period)
        return False

    def accept(self, msg) -> bool:
        try:
            event, leg = str(msg.event), str(msg.leg)
            hop, stamp = int(msg.hop_index), stamp_to_ns(msg.header.stamp)
        except (AttributeError, TypeError, ValueError) as exc:
            return self._reject('malformed', f'malformed message ({exc})')
        foreign = sorted({n for n in self.publishers_of(self.topic) if n != self.source})
        if foreign:
            return self._reject('foreign_source', f'{event!r} while {foreign} publish on '
                                f'{self.topic} besides {self.source!r}')
        if leg and event in self.LEG_EVENTS:
            last = self._last.get((leg, event))
            if last is not None and hop <= 1 < last[0]:
                self.restarts += 1      # a restarted stance node counts its hops afresh
            elif last is not None:
                if hop == last[0]:
                    return self._reject('repeat', f'{event!r} of leg {leg!r}, hop {hop} again')
                if hop < last[0] or stamp < last[1]:
                    return self._reject('order', f'{event!r} of leg {leg!r}: hop {hop} at '
                                        f'{stamp} ns after hop {last[0]} at {last[1]} ns')
            self._last[(leg, event)] = (hop, stamp)
        self.accepted += 1
        return True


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
