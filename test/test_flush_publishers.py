"""A stopping node lets its readers acknowledge what its writers hold
(``startup.flush_publishers``, called by ``run_node`` before ``destroy_node``): the wait
ends as soon as every reliable reader has acknowledged, and a reader that does not answer
(its process stopped with SIGSTOP) costs at most the budget.  The profile's heartbeat period,
with which a writer asks for the acknowledgements, lies well inside the budget (with Fast
DDS's default, 3 s, the first wait below did not end within 2 s).
"""
import os
import queue
import signal
import subprocess
import sys
import threading
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

import ros_domains

(DOMAIN,) = ros_domains.block(__name__)
TOPIC = 'flush_probe'
ROOT = Path(__file__).resolve().parents[1]

READER = f'''
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
rclpy.init(domain_id={DOMAIN})
node = rclpy.create_node('flush_reader')
sub = node.create_subscription(String, '{TOPIC}', lambda m: None,
                               QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
print('ready', flush=True)
said = []
def tell():
    if not said and sub.get_publisher_count() >= 1:
        said.append(1)
        print('matched', flush=True)
node.create_timer(0.01, tell)
rclpy.spin(node)
'''


class Lines:
    """``proc``'s stdout line by line, read in a thread; :meth:`next` waits until a deadline."""

    def __init__(self, proc):
        self.queue = queue.Queue()
        threading.Thread(target=self._read, args=(proc.stdout,), daemon=True).start()

    def _read(self, stream):
        for line in stream:
            self.queue.put(line.strip())

    def next(self, deadline: float) -> str:
        try:
            return self.queue.get(timeout=max(0.0, deadline - time.monotonic()))
        except queue.Empty:
            raise AssertionError('the reader process did not answer') from None


def test_profile_heartbeat_period_is_inside_the_flush_budget():
    from modal_jump.core.config import load_yaml
    from modal_jump.nodes.startup import FLUSH_BUDGET
    ns = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    root = ET.parse(ROOT / 'config' / 'fastdds_localhost.xml').getroot()
    writer = next(w for w in root.findall('p:data_writer', ns)
                  if w.get('is_default_profile') == 'true')
    hb = writer.find('p:times/p:heartbeatPeriod', ns)
    period = int(hb.find('p:sec', ns).text) + 1e-9 * int(hb.find('p:nanosec', ns).text)
    # a reader that lost a sample learns of it from the next heartbeat: several of them
    # fit into the budget (Fast DDS's default, 3 s, does not)
    assert 0.0 < period <= FLUSH_BUDGET / 4
    # a stopping bridge falls silent for at most the budget: shorter than the shipped
    # stale-input timeout, so the stance node does not hold the motors at every stop
    nodes = load_yaml(ROOT / 'config' / 'nodes.yaml')
    stale = nodes['/**/stance_control_node']['ros__parameters']['stale_timeout']
    assert FLUSH_BUDGET < stale


@pytest.mark.ros
def test_flush_waits_for_readers_and_is_bounded_by_its_budget():
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from modal_jump.nodes.startup import flush_publishers

    reader = subprocess.Popen([sys.executable, '-c', READER], stdout=subprocess.PIPE, text=True,
                              env=os.environ.copy())
    lines = Lines(reader)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN)
    node = rclpy.create_node('flush_writer', context=ctx)
    try:
        deadline = time.monotonic() + 30.0
        assert lines.next(deadline) == 'ready'
        pub = node.create_publisher(String, TOPIC,
                                    QoSProfile(depth=1000,
                                               reliability=ReliabilityPolicy.RELIABLE))
        best_effort = node.create_publisher(String, TOPIC + '_be', QoSProfile(
            depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        assert lines.next(deadline) == 'matched'      # the reader's side of the match
        while pub.get_subscription_count() < 1:          # and the writer's
            assert time.monotonic() < deadline, 'reader not discovered'
            time.sleep(0.01)
        for i in range(200):
            pub.publish(String(data=str(i)))
            best_effort.publish(String(data=str(i)))
        t0 = time.monotonic()
        assert flush_publishers(node, budget=2.0)
        answered = time.monotonic() - t0

        os.kill(reader.pid, signal.SIGSTOP)
        try:
            for i in range(200):
                pub.publish(String(data=str(i)))
            t0 = time.monotonic()
            assert not flush_publishers(node, budget=0.2)    # nobody acknowledges
            stalled = time.monotonic() - t0
        finally:
            os.kill(reader.pid, signal.SIGCONT)
        t0 = time.monotonic()
        assert flush_publishers(node, budget=2.0)            # resumed: it catches up
        resumed = time.monotonic() - t0
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        reader.kill()
        reader.wait(timeout=10)
    # the wait ends with the acknowledgements (measured: one heartbeat period of the
    # profile, 50 ms), not with the budget
    assert answered < 1.0, answered
    assert resumed < 1.0, resumed
    # a silent reader: the budget (0.2 s), plus scheduling on a loaded machine
    assert 0.15 <= stalled < 1.0, stalled
