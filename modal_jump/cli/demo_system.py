"""Closed-loop demo: the quadruped bridge in lockstep and the four nodes with the recorder.

``python -m modal_jump.cli.demo_system [--separate]`` (``make demo`` calls :func:`run_demo`
through ``modal_jump.cli.demo``):

1. starts ``recorder_node``, ``efficiency_node``, ``mode_matching_node``,
   ``stance_control_node`` and ``sim_bridge_node`` (quadruped, lockstep; the system of
   :mod:`modal_jump.nodes.system`) composed in one process on one executor
   (``python -m modal_jump.cli.run --composed``, the faster mode in ``make bench``:
   :data:`DEMO_COMPOSED`), or with ``--separate`` one process each
   (``sys.executable -m <module>``); parameters from ``config/nodes.yaml``, DDS confined to
   this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and the loopback-only Fast DDS
   profile ``config/fastdds_localhost.xml``) on a demo domain, ROS log files in
   ``runs/<timestamp>/ros_log``;
2. lets the robot hop for ``--sim-time`` seconds of simulated time (watching ``/clock``);
3. stops everything (SIGINT, wait, then SIGTERM, then SIGKILL), the recorder last so the
   bag is complete;
4. prints a summary read back from the bag ``runs/<timestamp>/bag``: hops, apex height,
   forward speed, takeoff-angle error, eta per cycle (median), maximum pitch.
"""
from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from modal_jump.nodes import system

ROOT = Path(__file__).resolve().parents[2]
DEMO_DOMAIN_ID = 88
#: the demo's default mode: composed (one process, one executor) ran the lockstep loop
#: faster than separate processes in ``make bench`` (docs/notes/bench.md); both record the
#: same messages (test_system_composed.py)
DEMO_COMPOSED = True

# The system (nodes, parameters, subscriptions, start gates): modal_jump.nodes.system
PROCESSES = system.PROCESSES
SUBSCRIPTIONS = system.SUBSCRIPTIONS
GATED = system.GATED
START_DELAY = system.START_DELAY
MONITOR_SUBSCRIPTIONS = system.MONITOR_SUBSCRIPTIONS
start_gates = system.start_gates


def _params_file() -> str:
    return system.params_file()


#: the Fast DDS profile of the demo and the tests: every DDS socket on the loopback interface
DDS_PROFILE = 'fastdds_localhost.xml'
#: the variables naming a Fast DDS profiles file: Fast DDS 2.x (Jazzy) reads the first, 3.x the
#: second
DDS_PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


def dds_profile_env(environ=None) -> dict:
    """``{variable: path}`` selecting :data:`DDS_PROFILE` for Fast DDS, or ``{}`` when
    ``environ`` (default ``os.environ``) already names a profiles file (the caller's own wins).

    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` only limits whom discovery talks to; without
    the profile Fast DDS binds its UDP sockets to 0.0.0.0 and to every interface address.
    """
    environ = os.environ if environ is None else environ
    if any(environ.get(v) for v in DDS_PROFILE_VARIABLES):
        return {}
    from modal_jump.core.package_data import config_path
    path = str(config_path(DDS_PROFILE))
    # rmw_fastrtps reads the profile's history memory policy and publication mode only with
    # this set (the profile's comment)
    return dict(dict.fromkeys(DDS_PROFILE_VARIABLES, path), RMW_FASTRTPS_USE_QOS_FROM_XML='1')


def demo_env(domain_id: int, log_dir: str | os.PathLike | None = None) -> dict:
    """The environment of the demo's processes: DDS on this machine (LOCALHOST discovery,
    :data:`DDS_PROFILE`) on ``domain_id``; ROS logs into ``log_dir`` (``ROS_LOG_DIR``) when
    given.
    """
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env.update(dds_profile_env(env))
    if log_dir is not None:
        env['ROS_LOG_DIR'] = str(log_dir)
    # The working tree first, so `python -m modal_jump.cli.demo_system` from a checkout runs it.
    env['PYTHONPATH'] = os.pathsep.join(p for p in (str(ROOT), env.get('PYTHONPATH', '')) if p)
    env['PYTHONUNBUFFERED'] = '1'
    return env


def start_processes(run_dir: Path, env: dict, bag_dir: Path, params: str | None = None,
                    extra: dict | None = None, extra_subscriptions=(), names=None,
                    composed: bool = False, namespace: str = ''):
    """Start the nodes ``names`` (default: all of :data:`modal_jump.nodes.system.SYSTEM`) as
    one process each, or with ``composed`` as one process (``python -m modal_jump.cli.run
    --composed``, entry name ``composed``); output goes to ``run_dir/<name>.log``, the ROS
    log files to ``run_dir/ros_log`` (``ROS_LOG_DIR``).  ``extra``: ``{node: ROS arguments}``
    appended to the node's own.  ``namespace``: every node in it
    (:func:`modal_jump.nodes.system.namespace_arguments`; ``''`` the default namespace).
    """
    params = params or _params_file()
    env = dict(env, ROS_LOG_DIR=str(Path(run_dir) / 'ros_log'))
    names = list(names) if names is not None else system.node_names()
    extra = {k: tuple(v) for k, v in (extra or {}).items()}
    if 'recorder_node' in names:
        extra['recorder_node'] = ('-p', f'output:={bag_dir}') + extra.get('recorder_node', ())
    if composed:
        cmd = [sys.executable, '-m', 'modal_jump.cli.run', '--composed', '--params-file',
               params, '--extra-subscriptions', ','.join(extra_subscriptions),
               '--namespace', namespace or '']
        if 'recorder_node' not in names:
            cmd.append('--no-recorder')
        for name, args in extra.items():
            cmd += [f'--set={name}:{a}' for a in args[1::2]]
        runs = [('composed', cmd)]
    else:
        runs = [(name, [sys.executable, '-m', system.spec(name).module]
                 + system.ros_arguments(name, names, params, extra.get(name, ()),
                                        extra_subscriptions, namespace)) for name in names]
    procs = []
    for name, cmd in runs:
        log = open(run_dir / f'{name}.log', 'wb')
        procs.append((name, subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                             cwd=str(ROOT)), log))
    return procs


def stop_processes(procs, timeout: float = 10.0) -> dict:
    """SIGINT in reverse start order (bridge first, recorder last), then SIGTERM, SIGKILL."""
    codes = {}
    for name, proc, log in reversed(procs):
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
            if proc.poll() is not None:
                break
            proc.send_signal(sig)
            try:
                proc.wait(timeout=wait)
            except subprocess.TimeoutExpired:
                continue
        codes[name] = proc.poll()
        log.close()
    return codes


@contextlib.contextmanager
def _environ(updates: dict):
    """``os.environ`` with ``updates`` inside the block, as before after it."""
    old = {k: os.environ.get(k) for k in updates}
    os.environ.update(updates)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class _Monitor:
    """Watches /clock and phase_events from the demo process (its own context), in
    ``namespace`` as the system it watches.
    """

    def __init__(self, domain_id: int, namespace: str = ''):
        import rclpy
        from modal_jump_msgs.msg import PhaseEvent
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock
        from modal_jump.nodes.qos import PHASE_EVENTS_QOS, STATE_SUB_QOS
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node(
            'demo_monitor', context=self.ctx,
            cli_args=['--ros-args', *system.namespace_arguments(namespace)])
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.sim_time = 0.0
        self.takeoffs = set()
        self.node.create_subscription(Clock, '/clock', self._clock, STATE_SUB_QOS)
        self.node.create_subscription(PhaseEvent, 'phase_events', self._event, PHASE_EVENTS_QOS)

    def _clock(self, msg):
        self.sim_time = msg.clock.sec + 1e-9 * msg.clock.nanosec

    def _event(self, msg):
        if msg.event == 'takeoff':
            self.takeoffs.add(msg.hop_index)

    def spin_until(self, sim_time: float, wall_timeout: float, procs, progress=None) -> str:
        t0 = time.monotonic()
        last_report = t0
        while self.sim_time < sim_time:
            if time.monotonic() - t0 > wall_timeout:
                return 'wall-clock limit'
            dead = [name for name, p, _ in procs if p.poll() is not None]
            if dead:
                return f'process ended early: {", ".join(dead)}'
            self.ex.spin_once(timeout_sec=0.1)
            if progress and time.monotonic() - last_report > 5.0:
                last_report = time.monotonic()
                progress(f'  sim time {self.sim_time:6.2f} s, hops {len(self.takeoffs)}, '
                         f'wall {last_report - t0:5.1f} s')
        return 'done'

    def close(self):
        import rclpy
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


# --------------------------------------------------------------------------- summary
def _stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def _mean_speed(t, x, takeoffs) -> float:
    """Trunk x travelled between the first and the last of ``takeoffs`` over their time (whole
    hops; nan with fewer than two).
    """
    if len(takeoffs) < 2:
        return math.nan
    i0, i1 = np.searchsorted(t, [takeoffs[0], takeoffs[-1]])
    i1 = min(i1, t.size - 1)
    return float((x[i1] - x[i0]) / (t[i1] - t[i0])) if t[i1] > t[i0] else math.nan


def summarize_bag(bag: str, takeoff_angle_des: float = 0.0, ramp_hops: float = 0.0) -> dict:
    """Hopping figures read back from a recorded bag (see module notes).  With
    ``ramp_hops > 0`` the takeoff-angle target of the k-th plan (k = 1, 2, ..) is
    ``min(1, (k - 1) / ramp_hops) * takeoff_angle_des`` (mode-matching node's ramp).  A bag
    of a namespaced system is read in its namespace (``/robot1/phase_events``, ...).
    """
    from modal_jump.cli.report import read_run
    from modal_jump.nodes.recording import bag_namespace, bag_summary, in_namespace, read_messages
    info = bag_summary(bag)
    ns = bag_namespace(info.types)
    # the trunk, one row per stamp: base joints of /joint_states, else /odom (report.read_run)
    run = read_run(bag, ns)
    t, x, z = run.odom_t, run.odom[:, 0], run.odom[:, 1]
    pitch = np.arctan2(np.sin(run.odom[:, 2]), np.cos(run.odom[:, 2]))
    events, targets, effs = [], [], []
    names = {in_namespace(t, ns): t for t in ('/phase_events', '/touchdown_target', '/efficiency')}
    for m in read_messages(bag, names):
        msg = m.message
        if names[m.topic] == '/phase_events':
            events.append((_stamp(msg), msg.event, msg.hop_index, msg.leg))
        elif names[m.topic] == '/touchdown_target':
            targets.append(msg)
        else:
            effs.append(msg)
    # Hops of the robot: takeoffs of the reference leg (the first leg that reported any;
    # 'fore' for the quadruped); the other legs are counted in hops_per_leg.
    legs = sorted({leg for _, _, _, leg in events})
    ref = 'fore' if 'fore' in legs else (legs[0] if legs else '')
    hops_per_leg = {leg: len({h for _, e, h, lg in events if e == 'takeoff' and lg == leg})
                    for leg in legs}
    takeoff_t = sorted(tt for tt, e, _, lg in events if e == 'takeoff' and lg == ref)
    touchdown_t = sorted(tt for tt, e, _, lg in events if e == 'touchdown' and lg == ref)
    hops = takeoff_t
    apexes = []
    for t0 in takeoff_t:
        later = [tt for tt in touchdown_t if tt > t0]
        t1 = later[0] if later else (t[-1] if t.size else t0)
        sel = (t >= t0) & (t <= t1)
        if np.any(sel):
            apexes.append(float(np.max(z[sel])))
    speed = _mean_speed(t, x, takeoff_t)
    # after the ramp: from the takeoff of the first plan at the full target on
    speed_steady = (_mean_speed(t, x, takeoff_t[int(math.ceil(ramp_hops)):])
                    if ramp_hops > 0 else speed)
    # Acceptance figure: consecutive hops before the trunk pitch first leaves +-20 deg.
    fall = np.nonzero(np.abs(pitch) > math.radians(20.0))[0]
    t_fall = float(t[fall[0]]) if fall.size else math.inf
    hops_before_fall = sum(1 for tt in takeoff_t if tt < t_fall)
    from modal_jump.nodes.robot_setup import ramp_fraction
    alpha_err = [float(m.takeoff_velocity_angle) - ramp_fraction(k, ramp_hops) * takeoff_angle_des
                 for k, m in enumerate(mm for mm in targets if mm.hop_index > 0)]
    cycles = {}
    for e in effs:
        if e.cycle_duration > 0:
            cycles[int(e.cycle_index)] = float(e.eta_cycle)
    etas = [v for v in cycles.values() if math.isfinite(v)]
    return {
        'bag': info.path, 'complete': info.complete, 'messages': info.message_count,
        'counts': info.counts,
        'sim_time': float(t[-1]) if t.size else 0.0,
        'hops': len(hops), 'hops_per_leg': hops_per_leg,
        'hops_before_fall': hops_before_fall, 'fall_time': t_fall,
        'apex_height_median': float(np.median(apexes)) if apexes else math.nan,
        'forward_speed': speed,
        'forward_speed_after_ramp': speed_steady,
        'takeoff_angle_error_first': alpha_err[0] if alpha_err else math.nan,
        'takeoff_angle_error_last5': (float(np.mean(np.abs(alpha_err[-5:])))
                                      if alpha_err else math.nan),
        'eta_cycles': len(etas),
        'eta_median': float(np.median(etas)) if etas else math.nan,
        'eta_max': float(np.max(etas)) if etas else math.nan,
        'max_abs_pitch_deg': float(np.degrees(np.max(np.abs(pitch)))) if pitch.size else math.nan,
        'safe_holds': sum(1 for _, e, _, _ in events if e == 'safe_hold'),
    }


def format_summary(s: dict, wall: float) -> str:
    return '\n'.join([
        'modal_jump closed-loop demo (quadruped, lockstep, nodes '
        + ('composed in one process' if s.get('composed') else 'as separate processes')
        + (f', {s["substeps"]} physics substeps' if s.get('substeps') else '')
        + (f', gains {s["control_config"]}' if s.get('control_config') else '') + ')',
        f'  simulated time        {s["sim_time"]:.2f} s   (wall {wall:.1f} s)',
        f'  hops                  {s["hops"]}   (per leg {s["hops_per_leg"]})',
        f'  apex height (median)  {s["apex_height_median"]:.3f} m   (trunk COM)',
        f'  forward speed         {s["forward_speed"]:.3f} m/s over the run, '
        f'{s["forward_speed_after_ramp"]:.3f} m/s after the ramp',
        f'  takeoff-angle error   first {math.degrees(s["takeoff_angle_error_first"]):.2f} deg, '
        f'last 5 mean |.| {math.degrees(s["takeoff_angle_error_last5"]):.2f} deg',
        f'  eta per cycle         median {s["eta_median"]:.3f}, max {s["eta_max"]:.3f} '
        f'({s["eta_cycles"]} cycles; 000 eq. 25)',
        f'  max |pitch|           {s["max_abs_pitch_deg"]:.1f} deg; hops before |pitch| > 20 deg: '
        f'{s["hops_before_fall"]} '
        + (f'(at t = {s["fall_time"]:.2f} s)' if math.isfinite(s['fall_time']) else '(never exceeded)'),
        f'  safe holds            {s["safe_holds"]}',
        f'  bag                   {s["bag"]} ({s["messages"]} messages, '
        f'complete={s["complete"]})',
    ])


def run_demo(sim_time: float = 40.0, wall_timeout: float = 240.0, runs_dir: str = 'runs',
             domain_id: int = DEMO_DOMAIN_ID, params_file: str | None = None,
             quiet: bool = False, composed: bool = DEMO_COMPOSED, substeps: int = 0,
             control_config: str = '') -> dict:
    """Run the demo; returns the summary dict (also written to ``run_dir/summary.json``).
    ``composed``: every node in one process on one executor (``modal-jump run --composed``).
    ``substeps``: the bridge's physics steps per control period (its parameter ``substeps``;
    0 = the bridge's default).  ``control_config``: the gains file of the two controller nodes
    and of the bridge's command limits (their parameter ``control_config``, e.g.
    ``quadruped_control_fine_step.yaml``; ``''`` = the params file's).
    """
    if isinstance(substeps, bool) or not isinstance(substeps, int) or not 0 <= substeps <= 100:
        raise ValueError(f'substeps: must be an integer in [0, 100] (got {substeps!r})')
    say = (lambda s: None) if quiet else (lambda s: print(s, flush=True))
    stamp = datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
    run_dir = Path(runs_dir) / stamp
    n = 1
    while run_dir.exists():
        run_dir = Path(runs_dir) / f'{stamp}-{n}'
        n += 1
    run_dir.mkdir(parents=True)
    bag_dir = run_dir / 'bag'
    env = demo_env(domain_id)
    params_file = params_file or _params_file()
    takeoff_angle_des, ramp = _takeoff_angle_from_params(params_file, control_config)
    how = 'composed in one process' if composed else f'{len(PROCESSES)} processes'
    say(f'starting {how} (ROS_DOMAIN_ID={domain_id}), logs in {run_dir}')
    t_wall = time.monotonic()
    # The monitor's participant in this process: the same DDS profile and log folder
    # (both read at the first rclpy.init / participant of a process).
    with _environ({**dds_profile_env(), 'ROS_LOG_DIR': str(run_dir / 'ros_log')}):
        monitor = _Monitor(domain_id)
    extra = {'sim_bridge_node': ('-p', f'substeps:={substeps}')} if substeps else {}
    if control_config:                 # the controllers' gains, the bridge's command limits
        for name in ('mode_matching_node', 'stance_control_node', 'sim_bridge_node'):
            extra[name] = extra.get(name, ()) + ('-p', f'control_config:={control_config}')
    procs = start_processes(run_dir, env, bag_dir, params_file, extra=extra,
                            extra_subscriptions=MONITOR_SUBSCRIPTIONS, composed=composed)
    try:
        outcome = monitor.spin_until(sim_time, wall_timeout, procs, say)
    finally:
        codes = stop_processes(procs)
        monitor.close()
    wall = time.monotonic() - t_wall
    say(f'run ended: {outcome}; exit codes {codes}')
    summary = summarize_bag(str(bag_dir), takeoff_angle_des, ramp)
    summary.update({'outcome': outcome, 'exit_codes': codes, 'wall_time': wall,
                    'run_dir': str(run_dir), 'composed': composed, 'substeps': substeps,
                    'control_config': control_config})
    with open(run_dir / 'summary.json', 'w', encoding='utf-8') as fh:
        json.dump(summary, fh, indent=2, default=str)
    say(format_summary(summary, wall))
    return summary


def _takeoff_angle_from_params(path: str, control_config: str = '') -> tuple:
    """``(takeoff_angle_des [rad], ramp_hops)`` the mode-matching node runs with: the
    parameter if the file gives it, else with a forward-gait ramp (common plan,
    ``quadruped.ramp_hops``) the control file's target reached over ``ramp_hops`` plans
    (``control_config``, if given, instead of the params file's).
    """
    import yaml
    from modal_jump.nodes.robot_setup import load_setup, ramp_hops
    with open(path, encoding='utf-8') as fh:
        data = yaml.safe_load(fh)
    par = system.params_section(data, 'mode_matching_node')
    alpha = float(par.get('takeoff_angle_des', 0.0))
    if par.get('takeoff_set_point', 'angle') == 'speed' or 'takeoff_angle_des' in par:
        return alpha, 0.0
    setup = load_setup(par.get('robot', 'quadruped'), par.get('robot_config', '') or '',
                       control_config or par.get('control_config', '') or '')
    hops = ramp_hops(setup)
    if hops > 0:
        return float(setup.control.foot_placement.takeoff_angle_des), hops
    return alpha, 0.0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog='python -m modal_jump.cli.demo_system', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--sim-time', type=float, default=40.0, help='simulated seconds [s]')
    p.add_argument('--wall-timeout', type=float, default=240.0, help='wall-clock bound [s]')
    p.add_argument('--runs-dir', default='runs')
    p.add_argument('--domain-id', type=int,
                   default=int(os.environ.get('MODAL_JUMP_DEMO_DOMAIN_ID', DEMO_DOMAIN_ID)))
    p.add_argument('--params-file', default=None,
                   help='node parameters (default: config/nodes.yaml)')
    p.add_argument('--separate', action='store_true',
                   help='one process per node (default: composed in one process)')
    p.add_argument('--substeps', type=int, default=0, choices=range(0, 101), metavar='N',
                   help="the bridge's physics steps per 1 ms control period (0: its default, 1; "
                        'the converged physics: 8, with --control-config '
                        'quadruped_control_fine_step.yaml)')
    p.add_argument('--control-config', default='',
                   help="the controller nodes' gains file (a path, or the name of a packaged "
                        "one; default: the params file's)")
    args = p.parse_args(argv)
    s = run_demo(args.sim_time, args.wall_timeout, args.runs_dir, args.domain_id,
                 args.params_file, composed=not args.separate, substeps=args.substeps,
                 control_config=args.control_config)
    ok = s['outcome'] == 'done' and s['complete']
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
