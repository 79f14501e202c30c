"""``recorder_node``: record topics into an MCAP bag that rosbag2 reads.

Subscribes each topic with ``raw=True`` and writes the received CDR bytes unchanged
(:class:`modal_jump.nodes.recording.BagWriter`; schemas = complete ``ros2msg`` definitions).
Every ``flush_period`` (steady clock, independent of sim time) the open chunk is closed
and the file flushed, so a SIGKILL loses at most that much.  SIGINT/SIGTERM end the spin
(rclpy's signal handlers); :meth:`destroy_node` then writes the summary and footer, so the
file is complete and holds exactly the messages counted in :attr:`RecorderNode.received`.
Topics whose type is not in the TOPICS table are subscribed as soon as the graph shows them.
"""
from __future__ import annotations

import datetime
import importlib
import os
import sys
import time
from dataclasses import dataclass

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from modal_jump.nodes.diagnostics import DiagnosticsPublisher
from modal_jump.nodes.params import Param, declare_config
from modal_jump.nodes.qos import (
    COMMAND_QOS, DIAGNOSTICS_QOS, LATCHED_QOS, MODE_STATE_QOS, PHASE_EVENTS_QOS, STATE_SUB_QOS)
from modal_jump.nodes.startup import run_node
from modal_jump.nodes.recording import DEFAULT_TOPICS, BagWriter

def _deep(profile: QoSProfile, depth: int = 1000) -> QoSProfile:
    """Same policies with a deep history: a burst must not overwrite unread samples."""
    return QoSProfile(history=profile.history, depth=max(profile.depth, depth),
                      reliability=profile.reliability, durability=profile.durability)


#: subscription QoS per topic, compatible with the publishers of the TOPICS table
TOPIC_QOS = {
    '/joint_states': STATE_SUB_QOS, '/motor_states': STATE_SUB_QOS, '/odom': STATE_SUB_QOS,
    '/clock': STATE_SUB_QOS, '/ground_truth/contacts': STATE_SUB_QOS,
    '/motor_commands': COMMAND_QOS, '/stance_control/commands': COMMAND_QOS,
    '/phase_events': PHASE_EVENTS_QOS, '/touchdown_target': LATCHED_QOS,
    '/mode_state': MODE_STATE_QOS, '/efficiency': LATCHED_QOS, '/diagnostics': DIAGNOSTICS_QOS,
}
TOPIC_QOS = {k: _deep(v) for k, v in TOPIC_QOS.items()}


def adapted_qos(publishers) -> QoSProfile:
    """QoS matching every offered profile (as rosbag2 does): reliable / transient-local only
    if all publishers offer it.
    """
    rel = ReliabilityPolicy.RELIABLE
    dur = DurabilityPolicy.TRANSIENT_LOCAL
    for info in publishers:
        if info.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
            rel = ReliabilityPolicy.BEST_EFFORT
        if info.qos_profile.durability != DurabilityPolicy.TRANSIENT_LOCAL:
            dur = DurabilityPolicy.VOLATILE
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=rel,
                      durability=dur)


def default_output_dir(root: str = 'runs') -> str:
    stamp = datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
    return os.path.join(root, stamp, 'bag')


def message_class(type_name: str):
    """``pkg/msg/Type`` -> the Python message class."""
    pkg, sub, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{sub}'), name)


@dataclass(frozen=True)
class RecorderConfig:
    topics: tuple
    output: str
    flush_period: float     # [s] steady clock
    chunk_size: int         # [bytes]
    compression: str
    discovery_period: float  # [s]
    diagnostics_period: float  # [s]


PARAMS = (
    Param('topics', list(DEFAULT_TOPICS), 'topics to record', read_only=True, min_length=1),
    Param('output', '', 'bag directory (empty: runs/<timestamp>/bag)', read_only=True),
    Param('flush_period', 0.5, 'close the chunk and flush the file this often [s] '
          '(bounds the loss on SIGKILL)', low=0.01, high=1.0, read_only=True),
    Param('chunk_size', 1 << 20, 'chunk size [bytes]', low=1024, high=1 << 28, read_only=True),
    Param('compression', 'zstd', 'chunk compression', choices=('zstd', 'lz4', 'none'),
          read_only=True),
    Param('discovery_period', 0.2, 'graph poll for topics of unknown type [s]', low=0.01,
          high=10.0, read_only=True),
    Param('diagnostics_period', 1.0, 'period of /diagnostics [s]', low=0.05, high=60.0,
          read_only=True),
)


class RecorderNode(Node):
    def __init__(self, **kwargs):
        super().__init__('recorder_node', **kwargs)
        self.config = c = declare_config(self, PARAMS, RecorderConfig)
        self.bag = BagWriter(c.output or default_output_dir(), chunk_size=c.chunk_size,
                             compression=c.compression)
        self.get_logger().info(f'recording {len(c.topics)} topics to {self.bag.path}')
        self.received: dict[str, int] = {}
        self._pending = []
        self._subs = []
        for topic in c.topics:
            type_name = DEFAULT_TOPICS.get(topic)
            if type_name is None:
                self._pending.append(topic)
            else:
                self._subscribe(topic, type_name)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.flush_timer = self.create_timer(c.flush_period, self.bag.flush, clock=steady)
        if self._pending:
            self.discovery_timer = self.create_timer(c.discovery_period, self._discover,
                                                     clock=steady)
        self.diagnostics = DiagnosticsPublisher(self, self._status, c.diagnostics_period)

    def _subscribe(self, topic: str, type_name: str, qos: QoSProfile | None = None) -> None:
        self.bag.add_topic(topic, type_name)
        self.received[topic] = 0
        write = self.bag.write
        received = self.received

        def callback(data: bytes, topic=topic) -> None:
            write(topic, data, time.time_ns())
            received[topic] += 1

        self._subs.append(self.create_subscription(
            message_class(type_name), topic, callback,
            qos or TOPIC_QOS.get(topic, _deep(STATE_SUB_QOS)), raw=True))

    def _discover(self) -> None:
        if not self._pending:
            return
        graph = dict(self.get_topic_names_and_types())
        for topic in list(self._pending):
            types = graph.get(topic)
            if types:
                qos = adapted_qos(self.get_publishers_info_by_topic(topic))
                self._subscribe(topic, types[0], qos)
                self._pending.remove(topic)
                self.get_logger().info(f'recording {topic} ({types[0]})')

    def _status(self):
        values = {'messages': self.bag.message_count, 'topics': len(self.received),
                  'waiting_for_type': len(self._pending), 'file': self.bag.path}
        return DiagnosticsPublisher.OK, 'recording', values

    def close(self) -> None:
        if not self.bag.closed:
            self.bag.close()
            text = f'closed {self.bag.path}: {self.bag.message_count} messages'
            if self.context.ok():
                self.get_logger().info(text)
            else:  # after SIGINT/SIGTERM the context (and /rosout) is gone
                print(f'[recorder_node] {text}', file=sys.stderr, flush=True)

    def destroy_node(self) -> None:
        # Stop callbacks first so the count in the file equals `received`.
        for sub in self._subs:
            self.destroy_subscription(sub)
        self._subs = []
        self.close()
        super().destroy_node()


def main(args=None) -> None:
    raise SystemExit(run_node(lambda: RecorderNode(), args))


if __name__ == '__main__':
    main()
