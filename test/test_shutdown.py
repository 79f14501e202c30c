"""SIGINT / SIGTERM at random moments end every process with status 0 and a clean log.

The demo's processes (``demo_system.start_processes``: recorder, efficiency, mode matching,
stance control, lockstep bridge) and a ``modal-jump record`` process are started together
under an extra CPU load created here; once every node is visible in the graph each process
gets SIGINT or SIGTERM at its own random moment (seeded).  Those moments fall into the
constructors (the bridge loading pybullet, the mode-matching drop plan), the start gates,
the running 1 kHz loop and the time after a peer has gone.  Every process must exit 0 with no
``Traceback``, ``FATAL`` or ``RCLError`` in its log, and both bags must be complete.
"""
from __future__ import annotations

import collections
import os
import signal
import subprocess
import sys
import time
import zlib

import numpy as np
import pytest

import ros_domains

pytestmark = [pytest.mark.ros, pytest.mark.sim, pytest.mark.slow]

#: from when on the signals of a round fall: all nodes visible in the graph (constructors,
#: start gates) or the lockstep loop running (:data:`LOOP_SIM_TIME`); rounds x 6 processes
#: >= 20 signals
ROUNDS = ('graph', 'loop', 'loop', 'loop')
#: [s] simulated time the lockstep loop has run when a 'loop' round's window opens
LOOP_SIM_TIME = 0.1
#: [s] window after that moment in which each process gets its signal
SIGNAL_WINDOW = {'graph': 1.0, 'loop': 3.0}
#: log text that must never appear
FORBIDDEN = ('Traceback', 'FATAL', 'RCLError', 'exited with failure')
#: names in the graph: the demo's nodes, and the record command's recorder_node once more
NODE_NAMES = collections.Counter({'recorder_node': 2, 'efficiency_node': 1,
                                  'mode_matching_node': 1, 'stance_control_node': 1,
                                  'sim_bridge_node': 1})


def _cpu_load(n: int) -> list:
    """``n`` busy processes (stopped by the caller)."""
    return [subprocess.Popen([sys.executable, '-c', 'while True: pass'],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            for _ in range(n)]


class _Monitor:
    """The graph and ``/clock`` seen from the test process (own context)."""

    def __init__(self, domain_id: int):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock

        from modal_jump.nodes.qos import STATE_SUB_QOS
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node('shutdown_test_monitor', context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.sim_time = 0.0    # [s] last /clock
        self.node.create_subscription(Clock, '/clock', self._clock, STATE_SUB_QOS)

    def _clock(self, msg) -> None:
        self.sim_time = msg.clock.sec + 1e-9 * msg.clock.nanosec

    def wait(self, condition, procs, deadline_s: float, what: str) -> None:
        """Spin until ``condition()``; fails if a process ends or ``deadline_s`` passes."""
        t0 = time.monotonic()
        while not condition():
            dead = [name for name, p, _ in procs if p.poll() is not None]
            assert not dead, f'ended while waiting for {what}: {dead}'
            assert time.monotonic() - t0 < deadline_s, f'no {what} within {deadline_s} s'
            self.ex.spin_once(timeout_sec=0.05)

    def graph_complete(self) -> bool:
        seen = collections.Counter(n for n, _ in self.node.get_node_names_and_namespaces())
        return all(seen[k] >= v for k, v in NODE_NAMES.items())

    def close(self) -> None:
        import rclpy
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def _one_round(tmp_path, round_index: int, start: str, rng: np.random.Generator) -> list:
    from modal_jump.cli import demo_system
    domain = ros_domains.block(__name__)[round_index]
    run_dir = tmp_path / f'round{round_index}'
    run_dir.mkdir()
    env = demo_system.demo_env(domain)
    procs = demo_system.start_processes(run_dir, env, run_dir / 'bag')
    log = open(run_dir / 'record_cli.log', 'wb')
    procs.append(('record_cli', subprocess.Popen(
        [sys.executable, '-m', 'modal_jump.cli', 'record', '--output', str(run_dir / 'cli_bag'),
         '--topics', '/clock', '/phase_events', '/motor_commands'],
        env=env, stdout=log, stderr=subprocess.STDOUT, cwd=str(demo_system.ROOT)), log))
    results = []
    monitor = _Monitor(domain)
    try:
        monitor.wait(monitor.graph_complete, procs, 120.0, 'all nodes in the graph')
        if start == 'loop':
            monitor.wait(lambda: monitor.sim_time >= LOOP_SIM_TIME, procs, 120.0,
                         f'{LOOP_SIM_TIME} s of simulated time')
        offsets = np.sort(rng.uniform(0.0, SIGNAL_WINDOW[start], size=len(procs)))
        order = rng.permutation(len(procs))
        kinds = rng.choice([signal.SIGINT, signal.SIGTERM], size=len(procs))
        t0 = time.monotonic()
        for offset, i, sig in zip(offsets, order, kinds):
            name, proc, _ = procs[i]
            while time.monotonic() < t0 + offset:       # the random moment itself
                monitor.ex.spin_once(timeout_sec=max(0.0, t0 + offset - time.monotonic()))
            phase = 'loop' if monitor.sim_time > 0.0 else 'start-up'
            proc.send_signal(int(sig))
            results.append({'round': round_index, 'process': name,
                            'signal': signal.Signals(int(sig)).name, 'at_s': float(offset),
                            'phase': phase, 'sim_time': monitor.sim_time})
        for r, (name, proc, _) in zip(results, (procs[i] for i in order)):
            try:
                r['code'] = proc.wait(timeout=30.0)
            except subprocess.TimeoutExpired:
                r['code'] = 'no exit within 30 s'
    finally:
        monitor.close()
        for name, proc, fh in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            fh.close()
    for r in results:
        path = run_dir / (f'{r["process"]}.log')
        with open(path, 'rb') as fh:
            text = fh.read().decode('utf-8', 'replace')
        r['forbidden'] = [w for w in FORBIDDEN if w in text]
        r['log'] = text[-1500:]
    from modal_jump.nodes.recording import bag_summary
    for bag in ('bag', 'cli_bag'):
        results.append({'round': round_index, 'process': bag, 'signal': '', 'phase': '',
                        'code': 0 if bag_summary(str(run_dir / bag)).complete else 'incomplete',
                        'forbidden': [], 'log': ''})
    return results


def test_signals_at_random_moments_exit_zero_without_traceback(tmp_path):
    seed = int(os.environ.get('MJ_SHUTDOWN_SEED', zlib.crc32(b'shutdown')))
    rng = np.random.default_rng(seed)
    load = _cpu_load(2)
    results = []
    try:
        for k, start in enumerate(ROUNDS):
            results += _one_round(tmp_path, k, start, rng)
    finally:
        for p in load:
            p.kill()
            p.wait()
    signals = [r for r in results if r['signal']]
    assert len(signals) >= 20
    assert {r['signal'] for r in signals} == {'SIGINT', 'SIGTERM'}
    summary = collections.Counter((r['signal'], r['phase']) for r in signals)
    print(f'seed {seed}: {dict(summary)}; simulated time at the signals '
          f'{sorted(round(r["sim_time"], 3) for r in signals)}')
    bad = [r for r in results if r['code'] != 0 or r['forbidden']]
    assert not bad, '\n\n'.join(
        f'{r["process"]} (round {r["round"]}, {r["signal"]} at {r.get("at_s", 0):.2f} s, '
        f'{r["phase"]}): exit {r["code"]}, found {r["forbidden"]}\n{r["log"]}' for r in bad)
