"""``modal-jump run``: the ROS system of :mod:`modal_jump.nodes.system`, as separate processes
(default) or composed (``--composed``: every node in this one process on one executor, the
same parameters and start gates).

Runs until Ctrl-C (SIGINT) or ``--duration`` seconds of wall time.  ``--namespace /robot1``
puts every node and its topics into that namespace (``/robot1/joint_states``, ...,
``/robot1/clock``; :func:`modal_jump.nodes.system.namespace_arguments`), so several systems
share one ROS domain.  Processes log to
``<runs-dir>/<stamp>/<node>.log``, the recorder writes ``<run dir>/bag``.

``python -m modal_jump.cli.run --composed`` is also how the demo and the benchmarks start
the composed system as one child process.
"""
from __future__ import annotations

import argparse
import datetime
import os
import sys
import time
from pathlib import Path

from modal_jump.nodes import system

__all__ = ['register', 'run_composed', 'parse_settings', 'main']


def parse_settings(items) -> dict:
    """``['node:name:=value', ...]`` -> ``{node: ('-p', 'name:=value', ...)}``.

    Raises
    ------
    ValueError
        An entry without ``node:`` or ``:=``, or an unknown node (named).
    """
    out: dict = {}
    for item in items or ():
        node, sep, rest = item.partition(':')
        if not sep or ':=' not in rest:
            raise ValueError(f'--set {item!r}: expected NODE:PARAM:=VALUE')
        system.spec(node)
        out[node] = out.get(node, ()) + ('-p', rest)
    return out


def run_composed(names, params: str | None = None, extra: dict | None = None,
                 extra_subscriptions=(), duration: float | None = None,
                 namespace: str = '') -> int:
    """Every node of ``names`` in this process, on one executor, until SIGINT / ``duration``.

    Each node gets the ``--ros-args`` it would get as a process
    (:func:`modal_jump.nodes.system.ros_arguments`) as its own ``cli_args``.

    Returns
    -------
    int
        0 after SIGINT or the duration; 1 if the bridge stopped on a simulation error; 2 on
        an invalid start-up parameter (named on stderr).
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from modal_jump.nodes.params import ParameterError
    from modal_jump.nodes.startup import (close_executor, flush_publishers, init_process,
                                          make_executor, spin_until_shutdown)
    # SIGINT/SIGTERM are recorded (startup.ShutdownSignals): the loop ends after the current
    # spin_once, no KeyboardInterrupt lands inside a node's callback, the context stays valid
    # for the nodes' destroy_node (the recorder closes its bag there).
    stop = init_process()
    ex = make_executor()
    nodes = []
    status = 0
    try:
        for name in names:
            cls = system.node_factory(name)
            args = system.ros_arguments(name, names, params, (extra or {}).get(name, ()),
                                        extra_subscriptions, namespace)
            node = cls(cli_args=args)
            nodes.append(node)
            ex.add_node(node)
        deadline = None if duration is None else time.monotonic() + duration
        spin_until_shutdown(ex, stop=stop, deadline=deadline)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParameterError as exc:
        print(f'invalid parameter: {exc}', file=sys.stderr)
        status = 2
    finally:
        close_executor(ex)
        for node in reversed(nodes):       # bridge first, the recorder last (complete bag)
            if status == 0 and getattr(node, 'failed', ''):
                status = 1
            flush_publishers(node)
            node.destroy_node()
        rclpy.try_shutdown()
        stop.restore()
    return status


def _run_processes(names, run_dir: Path, params, extra, duration, namespace='') -> int:
    from modal_jump.cli import demo_system
    env = demo_system.demo_env(int(os.environ.get('ROS_DOMAIN_ID', '0')))
    procs = demo_system.start_processes(run_dir, env, run_dir / 'bag', params, extra,
                                        names=names, namespace=namespace)
    t_end = None if duration is None else time.monotonic() + duration
    try:
        while t_end is None or time.monotonic() < t_end:
            if any(p.poll() is not None for _, p, _ in procs):
                break
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        codes = demo_system.stop_processes(procs)
    print(f'exit codes {codes}; logs in {run_dir}', flush=True)
    return 0 if all(c == 0 for c in codes.values()) else 1


def _command(args) -> int:
    from modal_jump.nodes.startup import StartupError, check_params_file
    if args.params_file:
        try:
            check_params_file(args.params_file)
        except StartupError as exc:
            print(f'modal-jump run: {exc}', file=sys.stderr)
            return 2
    names = system.node_names(recorder=not args.no_recorder)
    try:
        extra = parse_settings(args.set)
        namespace = system.normalize_namespace(args.namespace)
    except (ValueError, KeyError) as exc:
        print(f'modal-jump run: {exc}', file=sys.stderr)
        return 2
    if args.free_running:
        for name, more in system.FREE_RUNNING_ARGS.items():
            extra[name] = more + extra.get(name, ())
    if args.bag and 'recorder_node' in names:
        extra['recorder_node'] = extra.get('recorder_node', ()) + ('-p', f'output:={args.bag}')
    subs = tuple(s for s in (args.extra_subscriptions or '').split(',') if s)
    if args.composed:
        return run_composed(names, args.params_file, extra, subs, args.duration, namespace)
    stamp = datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
    run_dir = Path(args.runs_dir) / stamp
    run_dir.mkdir(parents=True, exist_ok=True)
    if 'recorder_node' in names and not args.bag:
        extra['recorder_node'] = extra.get('recorder_node', ()) + (
            '-p', f'output:={run_dir / "bag"}')
    return _run_processes(names, run_dir, args.params_file, extra, args.duration, namespace)


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--composed', action='store_true',
                   help='all nodes in this process on one executor (default: one process '
                        'per node)')
    p.add_argument('--no-recorder', action='store_true', help='leave the recorder out')
    p.add_argument('--free-running', action='store_true',
                   help='bridge on the wall clock (lockstep:=false), as a hardware driver; '
                        'the stance node does not wait for targets (system.FREE_RUNNING_ARGS)')
    p.add_argument('--duration', type=float, default=None, help='wall time [s] (default: '
                   'until Ctrl-C)')
    p.add_argument('--params-file', default=None, help='default: config/nodes.yaml')
    p.add_argument('--bag', default='', help='recorder output (default: <run dir>/bag; '
                   'composed: the recorder parameter)')
    p.add_argument('--namespace', default='', metavar='NS',
                   help='ROS namespace of every node and topic, e.g. /robot1 (/clock is '
                        'remapped into it; default: the root namespace)')
    p.add_argument('--runs-dir', default='runs')
    p.add_argument('--set', action='append', metavar='NODE:PARAM:=VALUE',
                   help='one more parameter of one node (repeatable)')
    p.add_argument('--extra-subscriptions', default='',
                   help='topics a monitor outside the system subscribes (start gates), named '
                        'as in system.SYSTEM (phase_events, /clock)')
    p.add_argument('--json', action='store_true', help='(no JSON output; accepted for '
                   'uniformity)')


def register(sub) -> None:
    p = sub.add_parser('run', help='run the ROS system (separate processes or --composed)',
                       description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_arguments(p)
    p.set_defaults(func=_command)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog='python -m modal_jump.cli.run', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_arguments(p)
    return _command(p.parse_args(argv))


if __name__ == '__main__':
    sys.exit(main())
