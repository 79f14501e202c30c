"""``modal-jump record``: record ROS topics into an MCAP bag (recorder_node in-process).

Exit status: 0 when the bag is written; 1 when the run lasted its ``--duration`` and a topic
named by ``--topics`` recorded no message in it (no publisher, or nothing published: the bag
is still written and the topics are named on stderr; with the default topic table absent
topics are normal, and a run ended by SIGINT/SIGTERM exits 0 as the user asked); 2 on
invalid arguments (``--duration``, a ``--topics`` entry that is not a valid topic name, an
``--output`` that is a file or cannot be created and written), named on one line on stderr.
"""
from __future__ import annotations

import argparse
import os
import sys
import time


def register(subparsers) -> None:
    p = subparsers.add_parser(
        'record', help='record topics into an MCAP bag that rosbag2 reads',
        description='Record topics (default: the modal_jump graph) into <output>/<name>_0.mcap. '
                    'Stops after --duration seconds of wall time or on SIGINT/SIGTERM; the '
                    'file is complete in both cases.  Exit status 1 if a topic named by --topics '
                    'recorded nothing in the --duration, 2 on invalid arguments.')
    p.add_argument('--topics', nargs='+', default=None, metavar='TOPIC',
                   help='topics to record (default: all topics of the TOPICS table)')
    p.add_argument('--output', default=None, metavar='DIR',
                   help='bag directory (default: runs/<timestamp>/bag)')
    p.add_argument('--duration', type=float, default=None, metavar='S',
                   help='stop after S seconds of wall time (default: until interrupted)')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.parameter import Parameter

    from modal_jump.cli import emit
    from modal_jump.nodes.params import ParameterError
    from modal_jump.nodes.recorder_node import RecorderNode, default_output_dir
    from modal_jump.nodes.recording import bag_summary
    from modal_jump.nodes.startup import (
        StartupError, close_executor, init_process, make_executor, spin_until_shutdown)

    if args.duration is not None and not args.duration > 0:
        print('modal-jump record: --duration must be > 0', file=sys.stderr, flush=True)
        return 2
    out = args.output or default_output_dir()
    overrides = [Parameter('output', value=out)]
    if args.topics:
        overrides.append(Parameter('topics', value=list(args.topics)))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    # SIGINT/SIGTERM end the loop between callbacks (startup.ShutdownSignals), so the bag is
    # closed on a valid context.
    try:
        stop = init_process()
    except StartupError as exc:
        print(f'modal-jump record: {exc}', file=sys.stderr, flush=True)
        return 2
    node = ex = None
    try:
        try:
            node = RecorderNode(parameter_overrides=overrides)
        except ParameterError as exc:
            print(f'modal-jump record: invalid argument: {exc}', file=sys.stderr, flush=True)
            return 2
        ex = make_executor('single')
        ex.add_node(node)
        deadline = None if args.duration is None else time.monotonic() + args.duration
        spin_until_shutdown(ex, stop=stop, deadline=deadline)
    finally:
        close_executor(ex, node)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        stop.restore()
    s = bag_summary(node.bag.path)
    lines = [f'bag: {s.path} ({s.message_count} messages, complete={s.complete})']
    lines += [f'  {t}: {n} ({s.types.get(t, "")})' for t, n in sorted(s.counts.items())]
    emit(args, {'bag': s.path, 'messages': s.message_count, 'counts': s.counts,
                'complete': s.complete}, '\n'.join(lines))
    empty = [t for t in (args.topics or ()) if not s.counts.get(t)]
    if empty and not stop.requested:
        why = [f'{t} ({_why_empty(node.records.get(t))})' for t in empty]
        print(f'modal-jump record: recorded nothing on {", ".join(why)}', file=sys.stderr,
              flush=True)
        return 1
    return 0


def _why_empty(rec) -> str:
    """Why a requested topic holds no message, in a few words."""
    if rec is None or not rec.publishers:
        return 'no publisher'
    if rec.skip_reason:
        return f'skipped: {rec.skip_reason}'
    return 'publishers, no message'
