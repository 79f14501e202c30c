"""Side process of ``test_dds_profile.py``: ``python dds_queue_memory.py pub|sub DOMAIN``.

``pub`` publishes 100 JointStates of 600 kB (30 000 names and positions) on ``/flood`` as fast as it can
once a reader matched, then idles.  ``sub`` subscribes (depth 500, reliable) without taking
anything until the 100 are queued, takes them all, and prints one line
``rss_before_kb rss_queued_kb rss_after_kb taken``.
"""
import ctypes
import signal
import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

N, NAMES = 100, 30000
QOS = QoSProfile(depth=500, reliability=ReliabilityPolicy.RELIABLE)
#: [kB] resident growth taken as "the flood is queued": over half of the 100 payloads
QUEUED_KB = 50 * 600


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
        for _ in range(N):
            pub.publish(msg)
        signal.pause()                       # keeps the writer alive until the test kills it
        return
    taken = []
    sub = node.create_subscription(JointState, '/flood', lambda b: taken.append(len(b)), QOS,
                                   raw=True)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    before = _rss_kb()
    end = time.monotonic() + 30.0
    # the messages queue in the reader, untaken, until (nearly) all 100 x 600 kB are there
    while sub.handle is not None and time.monotonic() < end and _rss_kb() - before < QUEUED_KB:
        time.sleep(0.05)
    queued = _rss_kb()
    while len(taken) < N and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.1)
    # freed heap goes back to the system only when glibc trims it, which it does by its own
    # heuristics (thread arenas, fragmentation): trim, so the last figure is what is still held
    ctypes.CDLL('libc.so.6').malloc_trim(0)
    print(before, queued, _rss_kb(), len(taken), flush=True)


if __name__ == '__main__':
    main(sys.argv[1], int(sys.argv[2]))
