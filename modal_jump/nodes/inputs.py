"""Validated input: ``sensor_msgs/JointState`` by joint name, ``nav_msgs/Odometry`` fields.

Both accept the message object or its serialized CDR bytes (a ``raw=True`` subscription,
decoded by :mod:`modal_jump.nodes.wire`).
"""
from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from modal_jump.nodes.stamps import stamp_to_ns
from modal_jump.nodes.wire import WireError, decode_joint_state, decode_odometry

__all__ = ['JointSample', 'JointStateReader', 'odometry_fields']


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
        counted).
        """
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
