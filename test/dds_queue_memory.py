"""Helper process of ``test_dds_profile.py``: ``python dds_queue_memory.py pub|sub DOMAIN``.

``pub`` publishes 100 JointStates of ~360 kB (30 000 names) on ``/flood`` as fast as it can
once a reader matched, then idles.  ``sub`` subscribes (depth 500, reliable) without taking
anything until the 100 are queued, takes them all, and prints one line
``rss_before_kb rss_queued_kb rss_after_kb taken``.
"""
import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

N, NAMES = 100, 30000
QOS = QoSProfile(depth=500, reliability=ReliabilityPolicy.RELIABLE)


def _rss_kb() -> int:
    with open('/proc/self/status') as fh:
        return next(int(line.split()[1]) for line in fh if line.startswith('VmRSS'))


def main(role: str, domain: int) -> None:
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node(f'queue_memory_{role}', context=ctx)
    if role == 'pub':
        pub = node.create_publisher(JointState, '/flood', QOS)
        msg = JointState(name=[f'j{i:05d}' for i in range(NAMES)], position=[0.0] * NAMES)
        while pub.get_subscription_count() < 1:
            time.sleep(0.05)
        time.sleep(0.5)
        for _ in range(N):
            pub.publish(msg)
        time.sleep(60.0)
        return
    taken = []
    sub = node.create_subscription(JointState, '/flood', lambda b: taken.append(len(b)), QOS,
                                   raw=True)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    before = _rss_kb()
    end = time.monotonic() + 30.0
    while sub.handle is not None and time.monotonic() < end:
        time.sleep(0.2)                      # the messages queue in the reader, untaken
        if _rss_kb() - before > 30_000:      # 100 x 360 kB arrived (or most of them)
            time.sleep(1.0)
            break
    queued = _rss_kb()
    while len(taken) < N and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.1)
    time.sleep(0.5)
    print(before, queued, _rss_kb(), len(taken), flush=True)


if __name__ == '__main__':
    main(sys.argv[1], int(sys.argv[2]))
