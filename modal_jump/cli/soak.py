"""``make soak``: the full closed-loop system hopping for a long time, watched for leaks and misses.

``python -m modal_jump.cli.soak [--duration 600] [--report-every 30] [--no-recorder] [--keep]``

Starts the same processes as the demo (:mod:`modal_jump.cli.demo_system`: bridge in lockstep,
stance control, mode matching, efficiency, recorder), lets the robot hop for ``--duration``
seconds of **wall** time and reports every ``--report-every`` seconds and at the end:

* resident memory (``VmRSS`` of ``/proc/<pid>/status``) of every process, its growth since
  the first sample after the warm-up and the fitted growth rate [MiB/min];
* CPU share of one core per process (``utime + stime`` of ``/proc/<pid>/stat``);
* missed cycles of the lockstep loop, from the diagnostics the nodes publish: the bridge's
  ``republished`` (a state re-sent after ``command_timeout`` without its command),
  ``commands_rejected`` (e.g. a second answer to a re-published state), the stance node's
  ``safe_commands`` / ``stale_trips``;
* hops (distinct ``hop_index`` of the ``takeoff`` events on ``/phase_events``) and safe holds.

Not part of ``make test``.  The pure helpers (``/proc`` parsing, report arithmetic) are
tested in ``test/test_bench_system.py`` on synthetic samples.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ['read_rss_bytes', 'read_cpu_ticks', 'parse_status_rss', 'parse_stat_ticks',
           'RssSummary', 'summarize_rss', 'missed_cycles', 'diagnostic_values', 'ros_env',
           'launch', 'SystemMonitor', 'run_soak', 'main']

SOAK_DOMAIN_ID = 154
MIB = 1024.0 * 1024.0


# --------------------------------------------------------------------------- /proc
def parse_status_rss(text: str) -> int:
    """``VmRSS`` of a ``/proc/<pid>/status`` text [bytes].

    Raises
    ------
    ValueError
        No ``VmRSS`` line (kernel thread, zombie) or a malformed one.
    """
    for line in text.splitlines():
        if line.startswith('VmRSS:'):
            parts = line.split()
            if len(parts) != 3 or parts[2] != 'kB':
                raise ValueError(f'VmRSS: unexpected line {line!r}')
            return int(parts[1]) * 1024
    raise ValueError('VmRSS: not in the status text (process ended?)')


def parse_stat_ticks(text: str) -> int:
    """``utime + stime`` of a ``/proc/<pid>/stat`` line [clock ticks].

    The command name (field 2) is in parentheses and may hold spaces or ')' itself, so the
    fields are counted after the *last* ')': utime and stime are fields 14 and 15 (proc(5)).
    """
    head, sep, rest = text.rpartition(')')
    if not sep:
        raise ValueError('stat: no command name in parentheses')
    fields = rest.split()
    # rest starts at field 3 (state); utime = field 14 -> index 11, stime -> 12
    if len(fields) < 13:
        raise ValueError(f'stat: {len(fields) + 2} fields, need at least 15')
    return int(fields[11]) + int(fields[12])


def read_rss_bytes(pid: int, proc_root: str = '/proc') -> int:
    """Resident set size of ``pid`` [bytes] (``ValueError`` / ``OSError`` if it is gone)."""
    with open(os.path.join(proc_root, str(pid), 'status'), encoding='utf-8') as fh:
        return parse_status_rss(fh.read())


def read_cpu_ticks(pid: int, proc_root: str = '/proc') -> int:
    """User + system CPU time of ``pid`` [clock ticks, ``os.sysconf('SC_CLK_TCK')`` per s]."""
    with open(os.path.join(proc_root, str(pid), 'stat'), encoding='utf-8') as fh:
        return parse_stat_ticks(fh.read())


# --------------------------------------------------------------------------- report arithmetic
@dataclasses.dataclass(frozen=True)
class RssSummary:
    """Memory of one process over the soak (bytes; rate in MiB per minute)."""

    first: int            # first sample at or after the warm-up
    last: int
    peak: int
    growth: int           # last - first
    rate_mib_per_min: float   # least-squares slope over the samples after the warm-up
    samples: int


def summarize_rss(times, rss, warmup: float = 0.0) -> RssSummary:
    """Growth of a memory series ``rss`` [bytes] sampled at ``times`` [s].

    Samples before ``warmup`` [s] (start-up: imports, DDS discovery, first allocations) are
    ignored for ``first``, ``growth`` and the slope, but count for ``peak``.  With a single
    usable sample the slope is 0.

    Raises
    ------
    ValueError
        Mismatched lengths, no samples, or no sample at or after ``warmup``.
    """
    t = np.asarray(times, dtype=float)
    r = np.asarray(rss, dtype=float)
    if t.shape != r.shape or t.ndim != 1:
        raise ValueError(f'rss: {t.shape} times but {r.shape} samples')
    if t.size == 0:
        raise ValueError('rss: no samples')
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(r))):
        raise ValueError('rss: non-finite sample')
    use = t >= warmup
    if not np.any(use):
        raise ValueError(f'rss: no sample at or after the warm-up ({warmup} s)')
    tu, ru = t[use], r[use]
    if tu.size >= 2 and np.ptp(tu) > 0.0:
        slope = float(np.polyfit(tu, ru, 1)[0])     # [bytes/s]
    else:
        slope = 0.0
    return RssSummary(first=int(ru[0]), last=int(ru[-1]), peak=int(r.max()),
                      growth=int(ru[-1] - ru[0]), rate_mib_per_min=slope * 60.0 / MIB,
                      samples=int(tu.size))


#: counters of the lockstep loop that mean "a cycle was not answered in time"
MISS_KEYS = {
    'sim_bridge_node': ('republished', 'commands_rejected', 'held_commands', 'late_commands',
                        'missed_cycles'),
    'stance_control_node': ('republished_answers', 'safe_commands', 'stale_trips'),
}


def missed_cycles(first: dict, last: dict) -> dict:
    """Increase of the miss counters between two diagnostics snapshots.

    ``first`` / ``last`` map a node (diagnostic status name, prefix before ':') to its
    key -> value strings (:func:`diagnostic_values`).  Returns ``{'<node>.<key>': increase}``
    for every counter of :data:`MISS_KEYS` present in ``last`` (0 before the first snapshot),
    plus ``'sim_bridge_node.steps'`` (cycles stepped) when known.
    """
    out = {}
    for node, keys in MISS_KEYS.items():
        end = last.get(node, {})
        start = first.get(node, {})
        for key in keys + (('steps',) if node == 'sim_bridge_node' else ()):
            if key in end:
                out[f'{node}.{key}'] = int(float(end[key])) - int(float(start.get(key, 0)))
    return out


def diagnostic_values(msg) -> dict:
    """``DiagnosticArray`` -> ``{node: {key: value}}`` (node = status name before ':')."""
    out = {}
    for st in msg.status:
        node = st.name.split(':', 1)[0].strip().lstrip('/')
        out[node] = {kv.key: kv.value for kv in st.values}
    return out


# --------------------------------------------------------------------------- processes
def ros_env() -> None:
    """This process's ROS environment: DDS on this machine, share/ of the venv found.

    ``make`` exports these; a direct ``python -m`` call may not have them.
    """
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    if not os.environ.get('AMENT_PREFIX_PATH'):
        os.environ['AMENT_PREFIX_PATH'] = sys.prefix


def launch(names, run_dir: Path, domain_id: int, extra: dict | None = None,
           composed: bool = False, extra_subscriptions=()):
    """Start the nodes called ``names`` (:mod:`modal_jump.nodes.system`) with the demo's own
    launcher, one process each or with ``composed`` all in one.

    Returns ``(procs, stop)``: the ``(name, Popen, log)`` list of
    :func:`modal_jump.cli.demo_system.start_processes` and a function that stops them (SIGINT,
    wait, SIGTERM, SIGKILL; :func:`modal_jump.cli.demo_system.stop_processes`).
    """
    from modal_jump.cli import demo_system as ds
    ros_env()
    known = [p[0] for p in ds.PROCESSES]
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f'launch: unknown process(es) {unknown} (demo has {known})')
    env = ds.demo_env(domain_id)
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    ordered = [p[0] for p in ds.PROCESSES if p[0] in names]
    procs = ds.start_processes(run_dir, env, run_dir / 'bag', extra=extra, names=ordered,
                               composed=composed, extra_subscriptions=extra_subscriptions)
    return procs, (lambda: ds.stop_processes(procs))


class SystemMonitor:
    """Subscriber in its own context: ``/clock``, ``/phase_events``, ``/diagnostics``."""

    def __init__(self, domain_id: int, name: str = 'soak_monitor'):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from modal_jump_msgs.msg import PhaseEvent
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock

        from modal_jump.nodes.qos import DIAGNOSTICS_QOS, PHASE_EVENTS_QOS, STATE_SUB_QOS
        ros_env()
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.sim_time = 0.0
        self.hops = set()           # distinct hop_index of takeoffs (the demo's count)
        self.leg_hops = {}          # leg (PhaseEvent.leg) -> distinct hop_index of takeoffs
        self.events = {}
        self.diag = {}
        self.node.create_subscription(Clock, '/clock', self._clock, STATE_SUB_QOS)
        self.node.create_subscription(PhaseEvent, 'phase_events', self._event,
                                      PHASE_EVENTS_QOS)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._diag,
                                      DIAGNOSTICS_QOS)

    def _clock(self, msg):
        self.sim_time = msg.clock.sec + 1e-9 * msg.clock.nanosec

    def _event(self, msg):
        self.events[msg.event] = self.events.get(msg.event, 0) + 1
        if msg.event == 'takeoff':
            self.hops.add(int(msg.hop_index))
            self.leg_hops.setdefault(msg.leg or '?', set()).add(int(msg.hop_index))

    def _diag(self, msg):
        self.diag.update(diagnostic_values(msg))

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while True:
            left = end - time.monotonic()
            if left <= 0.0:
                return
            self.ex.spin_once(timeout_sec=min(left, 0.1))

    def close(self) -> None:
        import rclpy
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


# --------------------------------------------------------------------------- soak
def _fmt_mib(b: float) -> str:
    return f'{b / MIB:7.1f}'


def _per_leg(mon) -> dict:
    return {leg: len(h) for leg, h in sorted(mon.leg_hops.items())}


def _report(t, names, rss_series, cpu_first, cpu_now, t_cpu0, mon, diag0, warmup, say) -> dict:
    tick = os.sysconf('SC_CLK_TCK')
    lines = [f'[{t:6.0f} s wall] sim time {mon.sim_time:8.2f} s (RTF {mon.sim_time / max(t, 1e-9):.2f}), '
             f'hops {len(mon.hops)} (per leg {_per_leg(mon)}), '
             f'events {dict(sorted(mon.events.items()))}']
    mem = {}
    for name in names:
        ts, rs = rss_series[name]
        if not rs:
            continue
        try:
            s = summarize_rss(ts, rs, warmup if ts[-1] >= warmup else ts[0])
        except ValueError:
            continue
        mem[name] = dataclasses.asdict(s)
        cpu = ((cpu_now.get(name, 0) - cpu_first.get(name, 0)) / tick
               / max(t - t_cpu0, 1e-9))
        mem[name]['cpu_share'] = cpu
        lines.append(f'  {name:22s} RSS {_fmt_mib(s.last)} MiB  growth {s.growth / MIB:+6.2f} '
                     f'MiB ({s.rate_mib_per_min:+.3f} MiB/min)  peak {_fmt_mib(s.peak)} MiB  '
                     f'CPU {100 * cpu:5.1f} %')
    miss = missed_cycles(diag0, mon.diag)
    lines.append('  lockstep: ' + (', '.join(f'{k} {v}' for k, v in miss.items())
                                   or 'no diagnostics yet'))
    say('\n'.join(lines))
    return {'wall': t, 'sim_time': mon.sim_time, 'hops': len(mon.hops),
            'hops_per_leg': _per_leg(mon),
            'events': dict(mon.events), 'memory': mem, 'lockstep': miss}


def run_soak(duration: float = 600.0, report_every: float = 30.0, warmup: float = 30.0,
             domain_id: int = SOAK_DOMAIN_ID, recorder: bool = True, keep: bool = False,
             say=print) -> dict:
    """Run the system for ``duration`` [s wall]; returns the final report (module notes)."""
    from modal_jump.cli import demo_system as ds
    if not (duration > 0 and report_every > 0):
        raise ValueError('duration, report_every: must be > 0')
    names = [p[0] for p in ds.PROCESSES if recorder or p[0] != 'recorder_node']
    run_dir = Path(tempfile.mkdtemp(prefix='modal_jump_soak_'))
    say(f'soak: {duration:.0f} s wall, processes {names}, ROS_DOMAIN_ID={domain_id}, '
        f'logs in {run_dir}')
    mon = SystemMonitor(domain_id)
    procs, stop = launch(names, run_dir, domain_id)
    pids = {name: p.pid for name, p, _ in procs}
    rss_series = {name: ([], []) for name in names}
    cpu_first, cpu_now = {}, {}
    t0 = time.monotonic()
    t_cpu0 = None
    diag0 = {}
    outcome = 'done'
    report = {}
    next_report = report_every
    try:
        while True:
            t = time.monotonic() - t0
            dead = [name for name, p, _ in procs if p.poll() is not None]
            if dead:
                outcome = f'process ended early: {", ".join(dead)}'
                break
            for name, pid in pids.items():
                try:
                    rss_series[name][0].append(t)
                    rss_series[name][1].append(read_rss_bytes(pid))
                    cpu_now[name] = read_cpu_ticks(pid)
                except (OSError, ValueError):
                    rss_series[name][0].pop()
            if t_cpu0 is None and t >= min(warmup, duration / 2):
                # CPU and miss counters from the end of the warm-up on
                t_cpu0, cpu_first, diag0 = t, dict(cpu_now), {k: dict(v) for k, v in
                                                                mon.diag.items()}
            final = t >= duration
            if final or (t >= next_report and duration - t > 0.25 * report_every):
                report = _report(t, names, rss_series, cpu_first or cpu_now, cpu_now,
                                 t_cpu0 if t_cpu0 is not None else 0.0, mon, diag0,
                                 min(warmup, duration / 2), say)
                next_report += report_every
            if t >= duration:
                break
            mon.spin_for(min(1.0, max(duration - t, 0.01)))
    finally:
        codes = stop()
        mon.close()
    report.update({'outcome': outcome, 'exit_codes': codes, 'run_dir': str(run_dir)})
    say(f'soak ended: {outcome}; exit codes {codes}')
    if not keep and outcome == 'done':
        shutil.rmtree(run_dir, ignore_errors=True)     # logs stay when something failed
    return report


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog='python -m modal_jump.cli.soak', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--duration', type=float, default=600.0, help='wall-clock seconds [s]')
    p.add_argument('--report-every', type=float, default=30.0, help='[s] wall')
    p.add_argument('--warmup', type=float, default=30.0,
                   help='[s] wall; memory growth and CPU are counted from here on')
    p.add_argument('--domain-id', type=int,
                   default=int(os.environ.get('MODAL_JUMP_SOAK_DOMAIN_ID', SOAK_DOMAIN_ID)))
    p.add_argument('--no-recorder', action='store_true', help='without the bag recorder')
    p.add_argument('--keep', action='store_true', help='keep the logs and the bag')
    args = p.parse_args(argv)
    if not (args.duration > 0 and args.report_every > 0 and args.warmup >= 0):
        p.error('--duration, --report-every: must be > 0; --warmup: >= 0')
    rep = run_soak(args.duration, args.report_every, args.warmup, args.domain_id,
                   not args.no_recorder, args.keep, say=lambda s: print(s, flush=True))
    return 0 if rep['outcome'] == 'done' else 1


if __name__ == '__main__':
    sys.exit(main())
