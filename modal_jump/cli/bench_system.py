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
from modal_jump.nodes import system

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
    """``BridgeSim('quadruped').step`` with a fixed command; target RTF >= 20.  Also the
    hopper's RTF at ``ENERGY_SUBSTEPS`` (the setting of the energy figures; no target).
    """
    from sim_bridge.sim import ENERGY_SUBSTEPS, BridgeSim, measure_real_time_factor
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
    # the setting of the energy figures: the hopper at ENERGY_SUBSTEPS physics steps
    energy = measure_real_time_factor('hopper', seconds=steps * dt, substeps=ENERGY_SUBSTEPS)
    figs['energy_substeps'] = ENERGY_SUBSTEPS
    figs['rtf_hopper_energy_substeps'] = energy['rtf']
    figs['rtf_hopper_energy_substeps_from_median'] = energy['rtf_median']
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
        self.node.create_subscription(JointState, 'joint_states',
                                      lambda m, i: self._keep(self.states, m, i), qos)
        self.node.create_subscription(JointState, 'motor_commands',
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

#: figures of the sections run so far in this process (for :func:`bench_ratios`)
_RESULTS: dict = {}


def deadline_figures(states, commands, dt_ns: int = DT_NS) -> dict:
    """Free-running deadline figures from message timestamps.

    A state's command is in time when it is received (probe reception, as the bridge would
    receive it) before the next state is published (its DDS source timestamp): the 1 ms of
    a 1 kHz driver.  Latency = command received - state published.

    Returns
    -------
    dict
        ``states``, ``answered``, ``within_deadline_percent`` (of all states but the last),
        ``latency_{median,p99,p999,max}_us``.
    """
    first = {}
    for stamp, src, _ in states:
        if stamp not in first or src < first[stamp]:
            first[stamp] = src
    got = {}
    for stamp, _, recv in commands:
        if stamp in first and (stamp not in got or recv < got[stamp]):
            got[stamp] = recv
    stamps = sorted(first)[:-1]
    ok = sum(1 for t in stamps if t in got and t + dt_ns in first
             and got[t] < first[t + dt_ns])
    lat = np.asarray([got[t] - first[t] for t in stamps if t in got], dtype=float) * 1e-3
    out = {'states': len(stamps), 'answered': int(lat.size),
           'within_deadline_percent': 100.0 * ok / max(len(stamps), 1)}
    if lat.size:
        out.update({'latency_median_us': float(np.median(lat)),
                    'latency_p99_us': float(np.percentile(lat, 99)),
                    'latency_p999_us': float(np.percentile(lat, 99.9)),
                    'latency_max_us': float(np.max(lat))})
    return out


def _loop_run(names, composed: bool, cycles: int, max_wall: float, warmup_sim: float,
              start_timeout: float, extra: dict | None = None):
    """Start ``names`` (processes or composed), record states/commands for ``cycles`` cycles
    or ``max_wall`` s after ``warmup_sim`` s of sim time; ``(probe, wall, codes, run_dir,
    diag0)``.
    """
    domain = _domain(BENCH_DOMAIN_ID)
    probe = _LoopProbe(domain)
    run_dir = Path(tempfile.mkdtemp(prefix='modal_jump_bench_loop_'))
    procs, stop = [], None
    try:
        procs, stop = launch(names, run_dir, domain, extra=extra, composed=composed,
                             extra_subscriptions=('joint_states',))
        if not probe.spin_until(lambda: probe.last_stamp >= warmup_sim * 1e9, start_timeout,
                                procs):
            raise RuntimeError(f'no state beyond {warmup_sim} s sim time within '
                               f'{start_timeout} s (logs: {run_dir})')
        probe.recording = True
        diag0 = {k: dict(v) for k, v in probe.diag.items()}
        t0 = time.monotonic()
        k_end = probe.last_stamp + cycles * DT_NS
        probe.spin_until(lambda: probe.last_stamp >= k_end or time.monotonic() - t0 >= max_wall,
                         max_wall + 5.0, procs)
        probe.recording = False
        wall = time.monotonic() - t0
        probe.spin_until(lambda: False, 1.2, procs)     # one more diagnostics period
    finally:
        codes = stop() if stop is not None else {}
        probe.close()
    return probe, wall, codes, run_dir, diag0


def _finish(figs: dict, codes: dict, run_dir: Path) -> dict:
    bad = {k: v for k, v in codes.items() if v not in (0, None)}
    if bad:
        figs['nonzero_exit_codes'] = f'{bad} (logs: {run_dir})'
    else:
        shutil.rmtree(run_dir, ignore_errors=True)     # logs kept only when something failed
    return figs


def bench_closed_loop(n: int = 20000, warmup_sim: float = 0.3, start_timeout: float = 25.0,
                      max_wall: float = 15.0, composed: bool = False, recorder: bool = False):
    """Bridge + three nodes (+ recorder) in lockstep at 1 kHz, as separate processes or
    composed in one: RTF (target >= 2, with the recorder >= 1.5) and latency.

    Measures ``n`` control cycles (at least 500; ``--quick`` passes 50) after start-up and
    ``warmup_sim`` [s] of simulated time, or ``max_wall`` [s] wall, whichever ends first.
    """
    from modal_jump.cli.soak import missed_cycles
    names = (('recorder_node',) if recorder else ()) + LOOP_PROCESSES
    probe, wall, codes, run_dir, diag0 = _loop_run(names, composed, max(int(n), 500),
                                                   max_wall, warmup_sim, start_timeout)
    pub, rec = latency_from_records(probe.states, probe.commands)
    if pub.size == 0:
        raise RuntimeError(f'no answered state seen in {wall:.1f} s (logs: {run_dir})')
    rtf = rtf_from_records(probe.states)
    target = 1.5 if recorder else 2.0
    distinct = len({s for s, _, _ in probe.states})
    figs = {'wall_s': wall, 'states_seen': distinct, 'commands_seen': len(probe.commands),
            'rtf': rtf, 'target_rtf': target, 'rtf_over_target': rtf / target,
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
    figs['load_average_1min'] = os.getloadavg()[0]
    key = 'composed' if composed else ('separate_recorder' if recorder else 'separate')
    _RESULTS[key] = figs
    return _finish(figs, codes, run_dir)


def bench_closed_loop_composed(n: int = 20000):
    """:func:`bench_closed_loop` with every node in one process on one executor."""
    return bench_closed_loop(n, composed=True)


def bench_closed_loop_recorder(n: int = 20000):
    """:func:`bench_closed_loop`, separate processes with the recorder (target RTF >= 1.5)."""
    return bench_closed_loop(n, recorder=True)


#: ROS arguments of the free-running measurement (:mod:`modal_jump.nodes.system`)
FREE_RUNNING_ARGS = system.FREE_RUNNING_ARGS


def bench_free_running(n: int = 60000, warmup_sim: float = 2.0, start_timeout: float = 25.0,
                       composed: bool = False):
    """Free-running 1 kHz (bridge on the wall clock, as a hardware driver), separate
    processes with the recorder, ``n`` cycles (60 s; at least 2000): the share of commands
    received before the next state (deadline 1 ms; target >= 99.5 %), the latency
    distribution (target p99 < 1 ms), missed cycles, held commands, safe holds (target 0).
    """
    from modal_jump.cli.soak import missed_cycles
    cycles = max(int(n), 2000)
    names = ('recorder_node',) + LOOP_PROCESSES
    probe, wall, codes, run_dir, diag0 = _loop_run(
        names, composed, cycles, cycles * 1e-3 + 2.0, warmup_sim, start_timeout,
        extra=FREE_RUNNING_ARGS)
    figs = {'wall_s': wall}
    figs.update(deadline_figures(probe.states, probe.commands))
    figs['target_within_deadline_percent'] = 99.5
    figs['target_latency_p99_us'] = 1000.0
    miss = missed_cycles(diag0, probe.diag)
    figs.update(miss)
    bridge = probe.diag.get('sim_bridge_node', {})
    b0 = diag0.get('sim_bridge_node', {})
    for k in ('commands_on_time',):
        if k in bridge:
            figs[f'sim_bridge_node.{k}'] = int(float(bridge[k])) - int(float(b0.get(k, 0)))
    steps = miss.get('sim_bridge_node.steps', 0)
    if steps:
        figs['bridge_held_percent'] = 100.0 * miss.get('sim_bridge_node.held_commands', 0) / steps
        figs['bridge_step_rate_hz'] = steps / wall
    figs['rtf'] = rtf_from_records(probe.states)
    figs['load_average_1min'] = os.getloadavg()[0]
    _RESULTS['free_running_composed' if composed else 'free_running'] = figs
    return _finish(figs, codes, run_dir)


def bench_free_running_composed(n: int = 60000):
    """:func:`bench_free_running` with every node (and the recorder) in one process."""
    return bench_free_running(n, composed=True)


def _spin_process(name: str, setup) -> None:
    """Body of a bench side process: node ``name``, ``setup(node)`` adds its entities (and
    returns a cleanup callable or None); spins until SIGINT/SIGTERM with the nodes' shutdown
    mechanism (``startup.init_process``: the signal ends the loop between callbacks).
    """
    import rclpy

    from modal_jump.nodes.startup import (close_executor, init_process, make_executor,
                                          spin_until_shutdown)
    stop = init_process()
    node = rclpy.create_node(name)
    cleanup = setup(node)
    ex = make_executor()
    ex.add_node(node)
    try:
        spin_until_shutdown(ex, stop=stop)
    finally:
        close_executor(ex, node)
        if cleanup is not None:
            cleanup()
        node.destroy_node()
        rclpy.try_shutdown()
        stop.restore()


def bare_subscriber(period: float = 0.05) -> None:
    """Process body of the efficiency bench's floor: ``/joint_states`` read exactly as the
    efficiency node reads it (drained every ``period``), nothing done with it.  Ends on SIGINT.
    """
    from sensor_msgs.msg import JointState

    from modal_jump.nodes.drain import DrainedSubscriptions
    from modal_jump.nodes.qos import STATE_DRAIN_SUB_QOS

    def setup(node):
        inputs = DrainedSubscriptions(node, period)
        inputs.add(JointState, '/joint_states', STATE_DRAIN_SUB_QOS, lambda b: None)
        return inputs.destroy
    _spin_process('bench_bare_subscriber', setup)


def echo_answerer() -> None:
    """Process body of the DDS floor: answers every ``/joint_states`` (raw bytes) at once by
    publishing the same bytes on ``/motor_commands`` — the stance node with nothing computed.
    Ends on SIGINT.
    """
    from sensor_msgs.msg import JointState

    from modal_jump.nodes.qos import COMMAND_PUB_QOS, QUIET_PUB, QUIET_SUB, STATE_SUB_QOS

    def setup(node):
        pub = node.create_publisher(JointState, '/motor_commands', COMMAND_PUB_QOS,
                                    event_callbacks=QUIET_PUB)
        node.create_subscription(JointState, '/joint_states', pub.publish, STATE_SUB_QOS,
                                 event_callbacks=QUIET_SUB, raw=True)
    _spin_process('bench_echo_answerer', setup)


def bench_dds_floor(n: int = 10000, start_timeout: float = 20.0, max_wall: float = 10.0):
    """The floor of the lockstep topology with nothing computed: this process plays the
    bridge (publishes the robot state message of the quadruped, 11 joints, pre-encoded, and
    the next one as soon as the answer to the last one is in), an echo process plays the
    stance node (:func:`echo_answerer`), two bare drained subscribers play efficiency and
    mode matching (:func:`bare_subscriber`).  Cycles per second over ``n`` cycles (at least
    500) or ``max_wall`` s: the RTF no Python node code can beat in this process layout.
    """
    import rclpy
    from sensor_msgs.msg import JointState

    from modal_jump.cli.demo_system import stop_processes
    from modal_jump.nodes.qos import COMMAND_QOS, QUIET_PUB, QUIET_SUB, STATE_PUB_QOS
    from modal_jump.nodes.robot_setup import state_layout
    from modal_jump.nodes.startup import make_executor
    from modal_jump.nodes.wire import JointStateEncoder, decode_joint_state
    cycles = max(int(n), 500)
    domain = _domain(BENCH_DOMAIN_ID) + 1     # its own: no sample of it can reach the loop runs
    ros_env()
    layout = state_layout('quadruped', ['fore_thigh', 'fore_pulley', 'hind_thigh',
                                        'hind_pulley'])
    enc = JointStateEncoder(layout.names)
    fields = layout.message_fields([0.3, -0.3, 0.3, -0.3], [0.0] * 4, [0.0] * 4,
                                   [0.3, -0.3, 0.3, -0.3], [0.0] * 4, (0.0, 0.3, 0.0),
                                   (0.0, 0.0, 0.0))
    env = demo_env(domain)
    body = ('from modal_jump.cli.bench_system import {0}; {0}()')
    children = [(name, subprocess.Popen([sys.executable, '-c', body.format(fn)], env=env,
                                        cwd=str(ROOT), stdout=subprocess.DEVNULL,
                                        stderr=subprocess.DEVNULL), open(os.devnull, 'wb'))
                for name, fn in (('echo', 'echo_answerer'), ('bare1', 'bare_subscriber'),
                                 ('bare2', 'bare_subscriber'))]
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('bench_floor_bridge', context=ctx)
    state = {'k': 0, 'done': 0, 't0': None}
    try:
        pub = node.create_publisher(JointState, '/joint_states', STATE_PUB_QOS,
                                    event_callbacks=QUIET_PUB)

        def on_command(b):
            k = decode_joint_state(b).stamp_ns // DT_NS
            if k != state['k']:
                return
            state['k'] = k + 1
            if state['t0'] is None:
                state['t0'] = time.monotonic()
            else:
                state['done'] += 1
            pub.publish(enc.encode(state['k'] * DT_NS, *fields))

        node.create_subscription(JointState, '/motor_commands', on_command, COMMAND_QOS,
                                 event_callbacks=QUIET_SUB, raw=True)
        ex = make_executor(context=ctx)
        ex.add_node(node)
        end = time.monotonic() + start_timeout
        while pub.get_subscription_count() < 3 or state['t0'] is None:
            if time.monotonic() > end:
                raise RuntimeError(f'floor: echo and readers not matched in {start_timeout} s')
            if state['t0'] is None and pub.get_subscription_count() >= 3:
                pub.publish(enc.encode(0, *fields))          # state 0 until answered
            ex.spin_once(timeout_sec=0.02)
        t_end = state['t0'] + max_wall
        while state['done'] < cycles and time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.1)
        wall = time.monotonic() - state['t0']
        ex.shutdown()
    finally:
        stop_processes(children)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    rate = state['done'] / wall
    figs = {'cycles': state['done'], 'wall_s': wall, 'cycles_per_s': rate,
            'rtf_floor': rate * DT_NS * 1e-9, 'cycle_us': 1e6 / rate if rate else math.inf,
            'load_average_1min': os.getloadavg()[0]}
    _RESULTS['dds_floor'] = figs
    return figs


# --------------------------------------------------------------------------- 4. efficiency CPU
def bench_efficiency_cpu(n: int = 10000, rate: float = 1000.0, start_timeout: float = 20.0,
                         publish_clock: bool = True):
    """``efficiency_node`` process fed the 1 kHz robot state ``/joint_states`` (the quadruped's
    links, motors and base joints in one message; + ``/clock``, which the node does not
    subscribe, and a touchdown every 0.4 s); CPU share of one core from ``/proc/<pid>/stat``
    over ``n`` states (at least 2000, at most 15 s), next to a bare subscriber of the same
    stream read the same way (the floor).  Target < 5 %.
    """
    import rclpy
    from modal_jump_msgs.msg import PhaseEvent
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from modal_jump.nodes.qos import PHASE_EVENTS_QOS, STATE_PUB_QOS
    measure = min(max(int(n), 2000) / rate, 15.0)
    domain = _domain(EFFICIENCY_DOMAIN_ID)
    ros_env()
    from modal_jump.nodes.robot_setup import state_layout
    layout = state_layout('quadruped', ['fore_thigh', 'fore_pulley', 'hind_thigh',
                                        'hind_pulley'])
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('bench_efficiency_feeder', context=ctx)
    run_dir = Path(tempfile.mkdtemp(prefix='modal_jump_bench_eff_'))
    stop = None
    bare = None
    try:
        pub_j = node.create_publisher(JointState, '/joint_states', STATE_PUB_QOS)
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
        while pub_j.get_subscription_count() < 2:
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
        js = JointState(name=list(layout.names))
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
            js.header.stamp.sec, js.header.stamp.nanosec = sec, nsec
            clk.clock.sec, clk.clock.nanosec = sec, nsec
            q = [0.3 * s, -0.3 * s, 0.3 * s, -0.3 * s]
            pos, vel, eff = layout.message_fields(
                q, [0.3 * w * c, -0.3 * w * c, 0.3 * w * c, -0.3 * w * c],
                [0.2 * c, -0.2 * c, 0.2 * c, -0.2 * c], [1.15 * x for x in q],
                [0.35 * w * c, -0.35 * w * c, 0.35 * w * c, -0.35 * w * c],
                (0.01 * t, 0.3 + 0.05 * s, 0.0), (0.01, 0.05 * w * c, 0.0))
            js.position, js.velocity, js.effort = pos, vel, eff
            if publish_clock:
                pub_c.publish(clk)
            pub_j.publish(js)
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
    figs = {'window_s': wall, 'fed_rate_hz': fed, 'cpu_share_one_core': share,
            'cpu_share_percent': 100.0 * share, 'target_percent': 5.0,
            'share_over_target': 100.0 * share / 5.0,
            'cpu_us_per_state': (cpu1 - cpu0) / tick / max(k - k0, 1) * 1e6,
            'cpu_share_idle_percent': 100.0 * idle,
            # what receiving the same 1 kHz costs a subscriber that does nothing (DDS
            # threads + take): the part no node code can remove
            'receive_floor_percent': 100.0 * floor,
            'node_work_above_floor_percent': 100.0 * (share - floor),
            'node_over_floor': share / floor if floor > 0 else math.inf,
            'states_fed': k,
            'samples_integrated_by_node': int(float(diag.get('efficiency_node', {}).get(
                'samples', -1))),
            'load_average_1min': os.getloadavg()[0]}
    _RESULTS['efficiency'] = figs
    return figs


# --------------------------------------------------------------------------- plain loop
def bench_plain_loop(n: int = 3000):
    """The limit of the closed loop: bridge physics and the quadruped controller of the
    stance node (:class:`~modal_jump.nodes.robot_setup.RobotControl`, drop plan as target)
    called in one Python loop, no ROS; RTF over ``n`` steps (at least 500) after a 5 cm drop.
    """
    from modal_jump.core.leg_state import leg_measurements
    from modal_jump.nodes.robot_setup import RobotControl, load_setup
    from modal_jump.core.control import FootPlacementPlanner
    from sim_bridge.sim import BridgeSim
    steps = max(int(n), 500)
    setup = load_setup('quadruped')
    control = RobotControl(setup)
    for leg in setup.legs:
        planner = FootPlacementPlanner(setup.models[leg], setup.control.foot_placement)
        control.set_touchdown_target(leg, planner.initial_plan(0.0))
    pc = time.perf_counter
    with BridgeSim('quadruped') as sim:
        s = sim.reset(sim.drop_state(0.05))
        t_sim = t_ctl = 0.0
        t_start = pc()
        for _ in range(steps):
            t0 = pc()
            meas = leg_measurements(s.t, setup.legs, s.q, s.dq, s.theta, s.tau, s.base_pose,
                                    s.base_twist, setup.hip_offsets, setup.foot_radius)
            cmds = control.step(s.t, meas)
            theta = np.concatenate([cmds[leg].theta_des for leg in setup.legs])
            t1 = pc()
            s = sim.step(theta)
            t_sim += pc() - t1
            t_ctl += t1 - t0
        wall = pc() - t_start
        dt = sim.dt
    figs = {'steps': steps, 'rtf': steps * dt / wall,
            'physics_step_mean_us': 1e6 * t_sim / steps,
            'controller_step_mean_us': 1e6 * t_ctl / steps,
            'load_average_1min': os.getloadavg()[0]}
    _RESULTS['plain_loop'] = figs
    return figs


def bench_ratios(n: int = 0):
    """The sections above side by side (this run): RTF of the plain loop (the limit), the
    composed system, separate processes, separate processes with the recorder, each over the
    plain loop; efficiency node CPU over the bare subscriber's.  Missing ones: NaN.  ``n``
    is not used (the sections' common signature).
    """
    def rtf(key):
        figs = _RESULTS.get(key) or {}
        return float(figs.get('rtf', math.nan))
    limit = rtf('plain_loop')
    out = {'rtf_dds_floor_separate_processes': float(
        (_RESULTS.get('dds_floor') or {}).get('rtf_floor', math.nan))}
    for key in ('plain_loop', 'composed', 'separate', 'separate_recorder'):
        out[f'rtf_{key}'] = rtf(key)
        out[f'rtf_{key}_over_plain_loop'] = rtf(key) / limit if limit > 0 else math.nan
    fr = _RESULTS.get('free_running') or {}
    out['free_running_within_deadline_percent'] = float(fr.get('within_deadline_percent',
                                                               math.nan))
    out['free_running_latency_p99_us'] = float(fr.get('latency_p99_us', math.nan))
    frc = _RESULTS.get('free_running_composed') or {}
    out['free_running_composed_within_deadline_percent'] = float(frc.get(
        'within_deadline_percent', math.nan))
    out['free_running_composed_latency_p99_us'] = float(frc.get('latency_p99_us', math.nan))
    eff = _RESULTS.get('efficiency') or {}
    out['efficiency_cpu_percent'] = float(eff.get('cpu_share_percent', math.nan))
    out['bare_subscriber_cpu_percent'] = float(eff.get('receive_floor_percent', math.nan))
    out['efficiency_over_bare_subscriber'] = float(eff.get('node_over_floor', math.nan))
    sep, comp = rtf('separate'), rtf('composed')
    if sep > 0 and comp > 0:
        out['faster_lockstep_mode'] = 'composed' if comp > sep else 'separate processes'
    return out


SECTIONS = [
    ('controller step (contact + state machine + stance law)', bench_controller_step),
    ('bridge physics alone (quadruped, fixed command)', bench_bridge_physics),
    ('plain loop: physics + quadruped controller, no ROS (the limit)', bench_plain_loop),
    ('DDS floor: state -> echo answer, 2 bare readers, nothing computed', bench_dds_floor),
    ('closed loop: composed in one process, lockstep 1 kHz', bench_closed_loop_composed),
    ('closed loop: bridge + 3 nodes as processes, lockstep 1 kHz', bench_closed_loop),
    ('closed loop: processes + recorder, lockstep 1 kHz', bench_closed_loop_recorder),
    ('free-running 1 kHz: processes + recorder, deadline 1 ms', bench_free_running),
    ('free-running 1 kHz: composed + recorder, deadline 1 ms', bench_free_running_composed),
    ('efficiency node CPU share at 1 kHz input', bench_efficiency_cpu),
    ('side by side (this run)', bench_ratios),
]
