"""High-rate subscriptions read in batches by one timer (:class:`DrainedSubscriptions`)."""
from __future__ import annotations

from typing import Callable

from rclpy.qos import QoSProfile

from modal_jump.nodes.qos import QUIET_SUB

__all__ = ['DrainedSubscriptions']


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
