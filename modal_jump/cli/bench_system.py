"""System-level figures of ``make bench``: controller, bridge, ROS loop.

:data:`SECTIONS` is picked up by :mod:`modal_jump.cli.bench`; each function returns a dict of
figures (name -> value) with the issue's target and the ratio to it where the issue names one.
A section whose component is missing raises with the reason (bench prints "not measured").

1. one controller step (contact estimate + state machine + stance law): measurements
   recorded from the core analysis hopper (drop + hopping), replayed into a fresh
   :class:`~modal_jump.core.control.LegController` (ROS split: no planner inside);
2. bridge physics alone (:class:`sim_bridge.sim.BridgeSim`, quadruped, fixed command);
3. the closed loop, bridge + stance control + mode matching + efficiency as separate
   processes over DDS in lockstep at 1 kHz (the demo's launcher), with a probe subscriber
   timestamping ``/joint_states`` and ``/motor_commands``; latencies come from the DDS
   source / reception timestamps of the messages (``MessageInfo``), not from when the probe's
   Python callback ran;
4. the efficiency node's CPU share of one core at 1 kHz input (``/proc/<pid>/stat``).

Every section that starts processes stops them in ``finally`` (SIGINT, wait, SIGTERM,
SIGKILL) and is bounded in wall time.
"""
from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from modal_jump.cli.demo_system import ROOT, demo_env
from modal_jump.cli.soak import launch, read_cpu_ticks, ros_env

__all__ = ['SECTIONS', 'bench_controller_step', 'bench_bridge_physics', 'bench_closed_loop',
           'bench_efficiency_cpu', 'latency_from_records', 'bridge_side_from_records',
           'rtf_from_records', 'record_hopper_measurements']

BENCH_DOMAIN_ID = 152
EFFICIENCY_DOMAIN_ID = 153
DT_NS = 1_000_000            # [ns] control period (1 kHz)


def _domain(default: int) -> int:
    return int(os.environ.get('MODAL_JUMP_BENCH_DOMAIN_ID', default))


def _us(samples_s):
    a = np.asarray(samples_s, dtype=float) * 1e6
    return float(np.median(a)), float(np.percentile(a, 99))


# --------------------------------------------------------------------------- 1. controller
def _hopper_controller():
    from modal_jump.core.control import FootPlacementPlanner, load_control_config
    from modal_jump.core.robots import load_robot
    from modal_jump.core.stance import StanceModalModel
    from modal_jump.core.package_data import config_path
    robot = load_robot('hopper')
    config = load_control_config(config_path('hopper_control.yaml'))
    leg = robot.two_segment_leg()
    model = StanceModalModel(leg)
    planner = FootPlacementPlanner(model, config.foot_placement)
    return robot, leg, model, config, planner


def record_hopper_measurements(sim_time: float = 2.0):
    """``LegMeasurement`` stream of the analysis hopper (drop, then hopping) [1 kHz].

    Returns ``(measurements, first_plan, n_hops)``.
    """
    from modal_jump.core.control import LegController
    from modal_jump.core.hopper import drop_state, make_hopper_sim
    robot, leg, model, config, planner = _hopper_controller()
    ctl = LegController(model, config, planner)
    plan = planner.initial_plan()
    recorded = []

    class _Recorder:
        """The controller, with every measurement kept (the simulator also reads
        ``controller.target``, hence the delegation).
        """

        def step(self, t, meas):
            recorded.append(meas)
            return ctl.step(t, meas)

        def __getattr__(self, name):
            return getattr(ctl, name)

    sim = make_hopper_sim(robot, _Recorder())
    sim.run(drop_state(leg, plan.q_td, 0.05), t_end=sim_time)
    return recorded, plan, len(sim.hops['leg'])


def bench_controller_step(n: int = 2000):
    """One ``LegController.step`` on ``n`` recorded hopper measurements (at least 1000, so
    that every phase occurs); target <= 50 us median.
    """
    from modal_jump.core.control import LegController, Phase
    meas, plan, hops = record_hopper_measurements(max(n, 1000) * 1e-3)
    _, _, model, config, _ = _hopper_controller()
    pc = time.perf_counter
    times = np.empty(len(meas))
    phases = np.empty(len(meas), dtype=int)
    safe = 0
    for rep in range(2):         # first pass warms caches / lazy imports, second is timed
        ctl = LegController(model, config)          # ROS split: target from outside
        ctl.set_touchdown_target(plan)
        for i, m in enumerate(meas):
            t0 = pc()
            cmd = ctl.step(m.t, m)
            times[i] = pc() - t0
            phases[i] = int(cmd.phase)
            safe += rep * bool(cmd.safe)
    med, p99 = _us(times)
    figs = {'samples': len(meas), 'hops_in_recording': hops,
            'step_median_us': med, 'step_p99_us': p99, 'target_median_us': 50.0,
            'median_over_target': med / 50.0}
    for ph in (Phase.FLIGHT, Phase.STANCE, Phase.PUSH_OFF):
        sel = phases == int(ph)
        if np.any(sel):
            figs[f'step_median_us_{ph.name.lower()}'] = _us(times[sel])[0]
            figs[f'samples_{ph.name.lower()}'] = int(np.sum(sel))
    figs['safe_commands'] = safe
    return figs


# --------------------------------------------------------------------------- 2. bridge physics
def bench_bridge_physics(n: int = 3000):
    """``BridgeSim('quadruped').step`` with a fixed command; target RTF >= 20."""
    from sim_bridge.sim import BridgeSim, measure_real_time_factor
    steps = max(n, 200)
    pc = time.perf_counter
    with BridgeSim('quadruped') as sim:
        s = sim.reset(sim.drop_state(0.05))
        cmd = s.theta.copy()                # hold the initial motor positions
        for _ in range(50):
            sim.step(cmd)
        times = np.empty(steps)
        t_start = pc()
        for i in range(steps):
            t0 = pc()
            sim.step(cmd)
            times[i] = pc() - t0
        wall = pc() - t_start
        dt = sim.dt
    rtf = steps * dt / wall
    rtf_med = dt / float(np.median(times))
    figs = {'dt_s': dt, 'steps': steps, 'step_median_us': _us(times)[0],
            'step_p99_us': _us(times)[1], 'rtf_fixed_command': rtf,
            'rtf_fixed_command_from_median': rtf_med, 'target_rtf': 20.0,
            'rtf_over_target': rtf / 20.0}
    # the bridge's own figure: drop + 3 Hz leg drive (contacts open and close)
    drive = measure_real_time_factor('quadruped', seconds=steps * dt)
    figs['rtf_3hz_drive'] = drive['rtf']
    figs['rtf_3hz_drive_from_median'] = drive['rtf_median']
    return figs


# --------------------------------------------------------------------------- 3. closed loop
def latency_from_records(states, commands):
    """State -> command latencies from message timestamps.

    Parameters
    ----------
    states : iterable of (stamp_ns, source_ns, received_ns)
        ``/joint_states`` as seen by the probe (``source_ns``: DDS source timestamp at the
        bridge's publish; a re-published state repeats its stamp, the first publish counts).
    commands : iterable of (stamp_ns, source_ns, received_ns)
        ``/motor_commands`` (``header.stamp`` = stamp of the state it answers).

    Returns
    -------
    (publish_to_publish_ns, publish_to_receive_ns) : two int arrays
        Per answered stamp: command source time minus the state's first source time (the
        controller side of the loop) and command reception minus state source (the loop as
        the bridge sees it, up to the probe's own reception delay).  Commands whose state
        was not seen are skipped.
    """
    first = {}
    for stamp, src, _ in states:
        if stamp not in first or src < first[stamp]:
            first[stamp] = src
    pub, rec = [], []
    answered = set()
    for stamp, src, recv in commands:
        if stamp in answered or stamp not in first:
            continue
        answered.add(stamp)
        pub.append(src - first[stamp])
        rec.append(recv - first[stamp])
    return np.asarray(pub, dtype=np.int64), np.asarray(rec, dtype=np.int64)


def bridge_side_from_records(states, commands, dt_ns: int = DT_NS):
    """Bridge side of the loop: first source time of state ``s + dt`` minus the source time of
    the command answering ``s`` [ns] (delivery, one physics step, five publishes).
    """
    first = {}
    for stamp, src, _ in states:
        if stamp not in first or src < first[stamp]:
            first[stamp] = src
    out, seen = [], set()
    for stamp, src, _ in commands:
        nxt = first.get(stamp + dt_ns)
        if stamp in seen or nxt is None:
            continue
        seen.add(stamp)
        out.append(nxt - src)
    return np.asarray(out, dtype=np.int64)


def rtf_from_records(states, skip: int = 0) -> float:
    """Real-time factor = simulated time / wall time between the first and last distinct
    state stamps (after ``skip`` of them), wall from the DDS source timestamps.
    """
    first = {}
    for stamp, src, _ in states:
        if stamp not in first or src < first[stamp]:
            first[stamp] = src
    stamps = sorted(first)[skip:]
    if len(stamps) < 2:
        raise ValueError(f'rtf: {len(stamps)} distinct state stamps, need 2')
    wall = first[stamps[-1]] - first[stamps[0]]
    if wall <= 0:
        raise ValueError('rtf: source timestamps do not increase')
    return (stamps[-1] - stamps[0]) / wall


class _LoopProbe:
    """Own-context subscriber recording ``(stamp, source, received)`` of states and commands,
    and the latest ``/diagnostics`` per node.
    """

    def __init__(self, domain_id: int):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        from modal_jump.nodes.qos import DIAGNOSTICS_QOS
        from modal_jump.cli.soak import diagnostic_values
        self._diag_values = diagnostic_values
        ros_env()
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node('bench_loop_probe', context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        # best effort and deep: the probe must not slow the reliable loop down, and a
        # dropped sample only costs one latency figure
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200,
                         reliability=ReliabilityPolicy.BEST_EFFORT)
        self.states, self.commands = [], []
        self.diag = {}
        self.recording = False
        self.node.create_subscription(JointState, '/joint_states',
                                      lambda m, i: self._keep(self.states, m, i), qos)
        self.node.create_subscription(JointState, '/motor_commands',
                                      lambda m, i: self._keep(self.commands, m, i), qos)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag,
                                      DIAGNOSTICS_QOS)
        self.last_stamp = -1

    def _keep(self, out, msg, info):
        st = msg.header.stamp
        stamp = st.sec * 1_000_000_000 + st.nanosec
        if out is self.states:
            self.last_stamp = max(self.last_stamp, stamp)
        if self.recording:
            out.append((stamp, int(info['source_timestamp']), int(info['received_timestamp'])))

    def _on_diag(self, msg):
        self.diag.update(self._diag_values(msg))

    def spin_until(self, cond, timeout: float, procs=()):
        end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > end:
                return False
            dead = [name for name, p, _ in procs if p.poll() is not None]
            if dead:
                raise RuntimeError(f'process ended early: {", ".join(dead)} (exit '
                                   f'{[p.poll() for _, p, _ in procs]})')
            self.ex.spin_once(timeout_sec=0.05)
        return True

    def close(self):
        import rclpy
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


LOOP_PROCESSES = ('efficiency_node', 'mode_matching_node', 'stance_control_node',
                  'sim_bridge_node')


def bench_closed_loop(n: int = 20000, warmup_sim: float = 0.3, start_timeout: float = 25.0,
                      max_wall: float = 20.0):
    """Bridge + three nodes as processes, lockstep 1 kHz: RTF (target >= 2) and latency.

    Measures ``n`` control cycles (at least 500; ``--quick`` passes 50) after start-up and
    ``warmup_sim`` [s] of simulated time, or ``max_wall`` [s] wall, whichever ends first.
    """
    cycles = max(int(n), 500)
    measure = float(max_wall)
    domain = _domain(BENCH_DOMAIN_ID)
    probe = _LoopProbe(domain)
    run_dir = Path(tempfile.mkdtemp(prefix='modal_jump_bench_loop_'))
    procs, stop = [], None
    try:
        procs, stop = launch(LOOP_PROCESSES, run_dir, domain)
        if not probe.spin_until(lambda: probe.last_stamp >= warmup_sim * 1e9, start_timeout,
                                procs):
            raise RuntimeError(f'no lockstep state beyond {warmup_sim} s sim time within '
                               f'{start_timeout} s (logs: {run_dir})')
        probe.recording = True
        diag0 = {k: dict(v) for k, v in probe.diag.items()}
        t0 = time.monotonic()
        k_end = probe.last_stamp + cycles * DT_NS
        probe.spin_until(lambda: probe.last_stamp >= k_end or time.monotonic() - t0 >= measure,
                         measure + 5.0, procs)
        probe.recording = False
        wall = time.monotonic() - t0
        probe.spin_until(lambda: False, 1.2, procs)     # one more diagnostics period
    finally:
        codes = stop() if stop is not None else {}
        probe.close()
    from modal_jump.cli.soak import missed_cycles
    pub, rec = latency_from_records(probe.states, probe.commands)
    if pub.size == 0:
        raise RuntimeError(f'no answered state seen in {wall:.1f} s (logs: {run_dir})')
    rtf = rtf_from_records(probe.states)
    distinct = len({s for s, _, _ in probe.states})
    figs = {'wall_s': wall, 'states_seen': distinct, 'commands_seen': len(probe.commands),
            'rtf': rtf, 'target_rtf': 2.0, 'rtf_over_target': rtf / 2.0,
            'state_to_command_publish_median_us': float(np.median(pub)) * 1e-3,
            'state_to_command_publish_p99_us': float(np.percentile(pub, 99)) * 1e-3,
            'state_to_command_received_median_us': float(np.median(rec)) * 1e-3,
            'state_to_command_received_p99_us': float(np.percentile(rec, 99)) * 1e-3,
            'cycle_wall_mean_us': 1e3 / rtf if rtf > 0 else math.inf}
    back = bridge_side_from_records(probe.states, probe.commands)
    if back.size:
        figs['command_to_next_state_publish_median_us'] = float(np.median(back)) * 1e-3
        figs['command_to_next_state_publish_p99_us'] = float(np.percentile(back, 99)) * 1e-3
    for key, val in missed_cycles(diag0, probe.diag).items():
        figs[key] = val
    bad = {k: v for k, v in codes.items() if v not in (0, None)}
    if bad:
        figs['nonzero_exit_codes'] = f'{bad} (logs: {run_dir})'
    else:
        shutil.rmtree(run_dir, ignore_errors=True)     # logs kept only when something failed
    return figs


def bare_subscriber(period: float = 0.05) -> None:
    """Process body of the efficiency bench's floor: ``/joint_states`` and ``/motor_states``
    read exactly as the efficiency node reads them (drained every ``period``), nothing done
    with them.  Ends on SIGINT.
    """
    import rclpy
    from sensor_msgs.msg import JointState

    from modal_jump.nodes.drain import DrainedSubscriptions
    from modal_jump.nodes.qos import STATE_DRAIN_SUB_QOS
    from modal_jump.nodes.startup import make_executor, spin_until_shutdown
    rclpy.init()
    node = rclpy.create_node('bench_bare_subscriber')
    inputs = DrainedSubscriptions(node, period)
    for topic in ('/joint_states', '/motor_states'):
        inputs.add(JointState, topic, STATE_DRAIN_SUB_QOS, lambda b: None)
    ex = make_executor()
    ex.add_node(node)
    try:
        spin_until_shutdown(ex)
    except KeyboardInterrupt:
        pass
    finally:
        inputs.destroy()
        node.destroy_node()
        rclpy.try_shutdown()


# --------------------------------------------------------------------------- 4. efficiency CPU
def bench_efficiency_cpu(n: int = 10000, rate: float = 1000.0, start_timeout: float = 20.0,
                         publish_clock: bool = True):
    """``efficiency_node`` process fed 1 kHz ``/joint_states`` + ``/motor_states`` (+ ``/clock``,
    which the node no longer subscribes: wall clock as in the demo, and a touchdown every
    0.4 s); CPU share of one core
    from ``/proc/<pid>/stat`` over ``n`` state pairs (at least 2000, at most 15 s).
    Target < 5 %.
    """
    import rclpy
    from modal_jump_msgs.msg import PhaseEvent
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from modal_jump.nodes.qos import PHASE_EVENTS_QOS, STATE_PUB_QOS
    measure = min(max(int(n), 2000) / rate, 15.0)
    domain = _domain(EFFICIENCY_DOMAIN_ID)
    ros_env()
    names = ['fore_thigh', 'fore_pulley', 'hind_thigh', 'hind_pulley']
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('bench_efficiency_feeder', context=ctx)
    run_dir = Path(tempfile.mkdtemp(prefix='modal_jump_bench_eff_'))
    stop = None
    bare = None
    try:
        pub_j = node.create_publisher(JointState, '/joint_states', STATE_PUB_QOS)
        pub_m = node.create_publisher(JointState, '/motor_states', STATE_PUB_QOS)
        pub_c = node.create_publisher(Clock, '/clock', 10)
        pub_e = node.create_publisher(PhaseEvent, '/phase_events', PHASE_EVENTS_QOS)
        procs, stop = launch(('efficiency_node',), run_dir, domain)
        proc = procs[0][1]
        # The floor: a subscriber of the same streams, read the same way, doing nothing.
        bare = subprocess.Popen(
            [sys.executable, '-c', 'from modal_jump.cli.bench_system import bare_subscriber; '
             'bare_subscriber()'], env=demo_env(domain), cwd=str(ROOT),
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        tick = os.sysconf('SC_CLK_TCK')
        end = time.monotonic() + start_timeout
        while pub_j.get_subscription_count() < 2 or pub_m.get_subscription_count() < 2:
            if proc.poll() is not None:
                raise RuntimeError(f'efficiency_node exited {proc.poll()} (log: {run_dir})')
            if bare.poll() is not None:
                raise RuntimeError(f'bare subscriber exited {bare.poll()}')
            if time.monotonic() > end:
                raise RuntimeError(f'efficiency_node did not subscribe within {start_timeout} s')
            time.sleep(0.05)
        # idle share first (timers, executor, sim-time clock without /clock messages)
        time.sleep(0.5)
        idle0, t_idle0 = read_cpu_ticks(proc.pid), time.monotonic()
        time.sleep(2.0)
        idle = (read_cpu_ticks(proc.pid) - idle0) / tick / (time.monotonic() - t_idle0)
        diag = {}
        from diagnostic_msgs.msg import DiagnosticArray

        from modal_jump.nodes.qos import DIAGNOSTICS_QOS
        from modal_jump.cli.soak import diagnostic_values
        node.create_subscription(DiagnosticArray, '/diagnostics',
                                 lambda m: diag.update(diagnostic_values(m)), DIAGNOSTICS_QOS)
        js = JointState(name=list(names))
        ms = JointState(name=list(names))
        clk = Clock()
        ev = PhaseEvent(event='touchdown')
        w = 2.0 * math.pi * 2.5                     # [rad/s] a 2.5 Hz "hop"
        period = 1.0 / rate
        k = 0
        hop = 0
        warmup_steps = int(rate)                    # 1 s before the CPU window opens

        def publish(k):
            nonlocal hop
            sec, nsec = divmod(k * DT_NS, 1_000_000_000)
            t = k * 1e-3
            s, c = math.sin(w * t), math.cos(w * t)
            for m in (js, ms):
                m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
            clk.clock.sec, clk.clock.nanosec = sec, nsec
            js.position = [0.3 * s, -0.3 * s, 0.3 * s, -0.3 * s]
            js.velocity = [0.3 * w * c, -0.3 * w * c, 0.3 * w * c, -0.3 * w * c]
            js.effort = [0.2 * c, -0.2 * c, 0.2 * c, -0.2 * c]
            ms.position = [0.35 * s, -0.35 * s, 0.35 * s, -0.35 * s]
            ms.velocity = [0.35 * w * c, -0.35 * w * c, 0.35 * w * c, -0.35 * w * c]
            if publish_clock:
                pub_c.publish(clk)
            pub_j.publish(js)
            pub_m.publish(ms)
            if k % 400 == 0:
                ev.header.stamp.sec, ev.header.stamp.nanosec = sec, nsec
                ev.hop_index = hop
                hop += 1
                pub_e.publish(ev)

        t_next = time.monotonic()
        cpu0 = t_cpu0 = None
        k0 = 0
        while True:
            now = time.monotonic()
            if now < t_next:
                time.sleep(t_next - now)     # pacing of the 1 kHz feeder (no test waits here)
            publish(k)
            k += 1
            t_next += period
            if k == warmup_steps:
                cpu0, t_cpu0, k0 = read_cpu_ticks(proc.pid), time.monotonic(), k
                bare0 = read_cpu_ticks(bare.pid)
            if cpu0 is not None and time.monotonic() - t_cpu0 >= measure:
                break
            if proc.poll() is not None:
                raise RuntimeError(f'efficiency_node exited {proc.poll()} (log: {run_dir})')
        cpu1, t_cpu1 = read_cpu_ticks(proc.pid), time.monotonic()
        bare1 = read_cpu_ticks(bare.pid)
        # the node's own count of integrated samples (next diagnostics period)
        from rclpy.executors import SingleThreadedExecutor
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        end = time.monotonic() + 1.5        # queued older reports first, then a new one
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.1)
        ex.shutdown()
    finally:
        if stop is not None:
            stop()
        if bare is not None:
            from modal_jump.cli.demo_system import stop_processes
            stop_processes([('bare_subscriber', bare, open(os.devnull, 'wb'))])
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    shutil.rmtree(run_dir, ignore_errors=True)
    wall = t_cpu1 - t_cpu0
    share = (cpu1 - cpu0) / tick / wall
    floor = (bare1 - bare0) / tick / wall
    fed = (k - k0) / wall
    return {'window_s': wall, 'fed_rate_hz': fed, 'cpu_share_one_core': share,
            'cpu_share_percent': 100.0 * share, 'target_percent': 5.0,
            'share_over_target': 100.0 * share / 5.0,
            'cpu_us_per_state_pair': (cpu1 - cpu0) / tick / max(k - k0, 1) * 1e6,
            'cpu_share_idle_percent': 100.0 * idle,
            # what receiving the same 2 kHz costs a subscriber that does nothing (DDS
            # threads + take): the part no node code can remove
            'receive_floor_percent': 100.0 * floor,
            'node_work_above_floor_percent': 100.0 * (share - floor),
            'state_pairs_fed': k,
            'samples_integrated_by_node': int(float(diag.get('efficiency_node', {}).get(
                'samples', -1)))}


SECTIONS = [
    ('controller step (contact + state machine + stance law)', bench_controller_step),
    ('bridge physics alone (quadruped, fixed command)', bench_bridge_physics),
    ('closed loop: bridge + 3 nodes as processes, lockstep 1 kHz', bench_closed_loop),
    ('efficiency node CPU share at 1 kHz input', bench_efficiency_cpu),
]
