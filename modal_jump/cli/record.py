"""``modal-jump record``: record ROS topics into an MCAP bag (recorder_node in-process)."""
from __future__ import annotations

import argparse
import os
import time


def register(subparsers) -> None:
    p = subparsers.add_parser(
        'record', help='record topics into an MCAP bag that rosbag2 reads',
        description='Record topics (default: the modal_jump graph) into <output>/<name>_0.mcap. '
                    'Stops after --duration seconds of wall time or on SIGINT/SIGTERM; the '
                    'file is complete in both cases.')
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
        close_executor, init_process, make_executor, spin_until_shutdown)

    if args.duration is not None and not args.duration > 0:
        print('modal-jump record: --duration must be > 0', flush=True)
        return 2
    out = args.output or default_output_dir()
    overrides = [Parameter('output', value=out)]
    if args.topics:
        overrides.append(Parameter('topics', value=list(args.topics)))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    # SIGINT/SIGTERM end the loop between callbacks (startup.ShutdownSignals), so the bag is
    # closed on a valid context.
    stop = init_process()
    node = ex = None
    try:
        try:
            node = RecorderNode(parameter_overrides=overrides)
        except ParameterError as exc:
            print(f'modal-jump record: invalid parameter: {exc}', flush=True)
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
    return 0
