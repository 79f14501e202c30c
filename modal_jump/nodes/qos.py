"""QoS profiles of the modal_jump topics, one per stream (``docs/ARCHITECTURE.md``, topic table).

State streams are sensor data: the publisher is reliable keep-last 1000 (how far a reliable
reader such as a recorder may fall behind), subscribers are best effort (a late sample is
worth less than the next one).  The command writers keep 1000 too; the bridge's command
reader keeps 10.  Targets and results are reliable, transient-local, depth 1 (the latest
value, also for late joiners).
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ['STATE_PUB_QOS', 'STATE_SUB_QOS', 'CONTROL_STATE_SUB_QOS', 'STATE_DRAIN_SUB_QOS',
           'COMMAND_QOS', 'COMMAND_PUB_QOS', 'PHASE_EVENTS_QOS', 'LATCHED_QOS', 'MODE_STATE_QOS',
           'DIAGNOSTICS_QOS', 'CLOCK_QOS', 'CONTACTS_QOS', 'QUIET_PUB', 'QUIET_SUB']


def _qos(depth: int, reliable: bool, latched: bool = False) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=(ReliabilityPolicy.RELIABLE if reliable
                                   else ReliabilityPolicy.BEST_EFFORT),
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


#: /joint_states, /motor_states, /odom: the bridge's publishers.  A reliable keep-last writer
#: drops a sample that a reader has not acknowledged once ``depth`` newer ones exist, so the
#: depth is how far a reliable reader (the recorder, ``ros2 bag``) may fall behind without
#: losing a state: 1000 = 1 s of simulated time (with 10, a 0.3 s stall of the recorder lost
#: ~160 states; test_recorder_stall.py).  Best-effort readers (the controllers) are unaffected.
STATE_PUB_QOS = _qos(1000, reliable=True)
#: the same streams, subscribed
STATE_SUB_QOS = _qos(10, reliable=False)
#: /joint_states of the stance node: one history per reader holds every publisher's messages,
#: so a burst from another publisher (each rejected in a few µs) must not push the real state
#: out before the node takes it: 100 = 10 ms of a 10 kHz flood.  Lockstep has one real state
#: in flight; free-running, a controller that fell behind answers what is queued.
CONTROL_STATE_SUB_QOS = _qos(100, reliable=False)
#: State streams read in batches and buffered by stamp (:class:`DrainedSubscriptions`, every
#: 50 ms by default; mode matching's odometry for the takeoff plan): still best effort, but
#: deep enough for 10 kHz (lockstep runs faster than real time) between two drains.
STATE_DRAIN_SUB_QOS = _qos(500, reliable=False)
#: /motor_commands, /stance_control_node/commands, subscribed (the bridge: reliable, its own
#: queue 10; a lockstep bridge has one command in flight)
COMMAND_QOS = _qos(10, reliable=True)
#: the same, published (the stance node): as ``STATE_PUB_QOS``, the writer's history is how far
#: a reliable reader may fall behind (1 s of commands; a recorder stopped ten times for 0.5 s
#: lost 4 688 of 15 191 commands at depth 10, none at 1000; docs/notes/ros_loop.md).  A bridge
#: that fell behind should be resent at most its own queue of older commands, which its stamp
#: check rejects as stale (from the reader's queue depth; not measured)
COMMAND_PUB_QOS = _qos(1000, reliable=True)
#: /phase_events: every transition matters, bursts of a few per step
PHASE_EVENTS_QOS = _qos(50, reliable=True)
#: /touchdown_target, /efficiency: the latest result, also for late joiners
LATCHED_QOS = _qos(1, reliable=True, latched=True)
#: /mode_state (decimated monitoring stream)
MODE_STATE_QOS = _qos(10, reliable=False)
#: /diagnostics (rclpy's default profile)
DIAGNOSTICS_QOS = _qos(10, reliable=True)
#: /clock published by the bridge: only the latest time matters
CLOCK_QOS = _qos(1, reliable=True)
#: /ground_truth/contacts (validation stream)
CONTACTS_QOS = _qos(10, reliable=False)

#: rclpy's default QoS-event handlers (incompatible-QoS / liveliness warnings) add waitables
#: to every executor wait; the 1 kHz endpoints go without them (pass as ``event_callbacks=``).
try:
    from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
    QUIET_PUB = PublisherEventCallbacks(use_default_callbacks=False)
    QUIET_SUB = SubscriptionEventCallbacks(use_default_callbacks=False)
except ImportError:   # pragma: no cover - older rclpy
    QUIET_PUB = QUIET_SUB = None
