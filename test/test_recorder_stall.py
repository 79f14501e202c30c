"""A stalled recorder loses no state and no command: the system as separate processes
(lockstep), the recorder process stopped (SIGSTOP) while the simulation runs 0.3 s of
simulated time, three times; the bag still holds every /joint_states stamp, and
/motor_commands and the tools streams (/motor_states, /odom) without a gap and to the end of
the run (a stopping node first lets its readers acknowledge what its writers hold,
``startup.flush_publishers``; without it 1 of 3 runs lost the tail).  The bridge's state
writers and the stance node's command writers keep 1000 samples (``STATE_PUB_QOS``,
``COMMAND_PUB_QOS``) for a reliable reader that fell behind.  With a
state depth of 10 this test failed in 2 of 2 runs (the first stall lost ~160 states); its
stops are too short to show the command loss at depth 10 (docs/notes/ros_loop.md).
"""
import os
import signal
import time

import pytest

import ros_domains

pytestmark = [pytest.mark.ros, pytest.mark.sim, pytest.mark.slow]

(DOMAIN,) = ros_domains.block(__name__)
STALLS = 3
STALL_SIM = 0.3          # [s] simulated while the recorder is stopped
WALL_LIMIT = 120.0       # [s]


class Clock:
    """The system's /clock, read in this process (its own context)."""

    def __init__(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock as ClockMsg

        from modal_jump.nodes.qos import STATE_SUB_QOS
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=DOMAIN)
        self.node = rclpy.create_node('stall_clock', context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.t = 0.0
        self.node.create_subscription(ClockMsg, '/clock', self._on, STATE_SUB_QOS)

    def _on(self, msg):
        self.t = msg.clock.sec + 1e-9 * msg.clock.nanosec

    def wait_until(self, t, deadline, procs):
        while self.t < t:
            assert time.monotonic() < deadline, ('wall-clock limit', self.t)
            dead = [name for name, p, _ in procs if p.poll() is not None]
            assert not dead, f'process ended early: {dead}'
            self.ex.spin_once(timeout_sec=0.05)

    def close(self):
        import rclpy
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def _tools_rate() -> float:
    """[Hz] the bridge's tools_rate in the system's start arguments."""
    from modal_jump.nodes.system import SYSTEM
    bridge = next(s for s in SYSTEM if s.name == 'sim_bridge_node')
    return next(float(a.split(':=', 1)[1]) for a in bridge.arguments
                if a.startswith('tools_rate:='))


def test_stalled_recorder_loses_nothing(tmp_path):
    from mcap_ros2.reader import read_ros2_messages

    from modal_jump.cli import demo_system
    from modal_jump.nodes.recording import bag_summary

    env = demo_system.demo_env(DOMAIN)
    clock = Clock()
    deadline = time.monotonic() + WALL_LIMIT
    procs = demo_system.start_processes(tmp_path, env, tmp_path / 'bag', composed=False,
                                        extra_subscriptions=('/clock',))
    recorder = next(p for name, p, _ in procs if name == 'recorder_node')
    try:
        clock.wait_until(1.0, deadline, procs)
        for _ in range(STALLS):
            os.kill(recorder.pid, signal.SIGSTOP)
            try:
                clock.wait_until(clock.t + STALL_SIM, deadline, procs)
            finally:
                os.kill(recorder.pid, signal.SIGCONT)
            clock.wait_until(clock.t + 0.2, deadline, procs)
        end = clock.t
    finally:
        codes = demo_system.stop_processes(procs)
        clock.close()
    assert all(c == 0 for c in codes.values()), codes
    bag = str(tmp_path / 'bag')
    assert bag_summary(bag).complete
    files = sorted(str(p) for p in (tmp_path / 'bag').glob('*.mcap'))

    def stamps(topic):
        return sorted({m.ros_msg.header.stamp.sec * 10**9 + m.ros_msg.header.stamp.nanosec
                       for f in files for m in read_ros2_messages(f, topics=[topic])})

    states = stamps('/joint_states')
    assert states[0] == 0 and states[-1] >= int(end * 1e9)
    assert states == list(range(0, states[-1] + 1, 1_000_000))    # no state lost
    commands = stamps('/motor_commands')      # lockstep: one command answers each state
    assert commands == list(range(0, commands[-1] + 1, 1_000_000))
    # to the end: the bridge stops first, and the stance node still answers its last state
    # (or that state was the bridge's last, unanswered: one period short)
    assert commands[-1] >= states[-1] - 1_000_000, (commands[-1], states[-1])
    period = round(1e9 / _tools_rate())
    for topic in ('/motor_states', '/odom'):  # the bridge's tools streams: no gap, to the end
        tools = stamps(topic)
        assert tools == list(range(0, tools[-1] + 1, period)), topic
        assert tools[-1] >= states[-1] - period, (topic, tools[-1], states[-1])
