"""``modal-jump bag``: inspect and repair MCAP bags (no ROS graph needed)."""
from __future__ import annotations

import argparse
import sys


def register(subparsers) -> None:
    """Add the ``bag`` subcommand with ``info`` and ``recover``."""
    p = subparsers.add_parser('bag', help='inspect or repair a recorded MCAP bag',
                              description='Inspect or repair a bag of the recorder or of ros2 bag record.')
    sub = p.add_subparsers(dest='bag_command', metavar='ACTION')
    sub.required = True
    info = sub.add_parser('info', help='topics, types, counts, undecodable messages',
                          description='Read the whole bag (streaming) and report per topic how '
                                      'many messages it holds and how many could not be decoded.')
    info.add_argument('bag', metavar='BAG', help='bag directory or .mcap file')
    info.add_argument('--json', action='store_true', help='print one JSON object')
    info.set_defaults(func=run_info)
    rec = sub.add_parser('recover', help='rewrite a bag cut short (SIGKILL) with summary and metadata',
                         description='Rewrite a truncated bag as a complete one (summary, footer, '
                                     'metadata.yaml); the original bytes stay as <file>.truncated.')
    rec.add_argument('bag', metavar='BAG', help='bag directory or .mcap file')
    rec.add_argument('--json', action='store_true', help='print one JSON object')
    rec.set_defaults(func=run_recover)


def _fail(args, msg: str) -> int:
    print(f'modal-jump bag {args.bag_command}: {msg}', file=sys.stderr)
    return 2


def run_info(args: argparse.Namespace) -> int:
    from modal_jump.cli import emit
    from modal_jump.nodes.recording import ReadStats, bag_summary, read_messages

    try:
        summary = bag_summary(args.bag)
        stats = ReadStats()
        decoded: dict[str, int] = {}
        for m in read_messages(args.bag, stats=stats):
            decoded[m.topic] = decoded.get(m.topic, 0) + 1
    except (OSError, ValueError) as exc:
        return _fail(args, str(exc))
    payload = {'path': summary.path, 'complete': summary.complete, 'types': summary.types,
               'counts': summary.counts, 'decoded': decoded, 'undecodable': stats.undecodable,
               'message_count': summary.message_count, 'read_error': stats.error}
    lines = [f'{summary.path}: {summary.message_count} messages, '
             f'{"complete" if summary.complete else "NO SUMMARY (truncated; try: modal-jump bag recover)"}']
    for topic in sorted(summary.counts):
        bad = stats.undecodable.get(topic, 0)
        lines.append(f'  {topic:28s} {summary.types.get(topic, ""):36s} {summary.counts[topic]:8d}'
                     + (f'  ({bad} undecodable)' if bad else ''))
    emit(args, payload, '\n'.join(lines))
    return 0


def run_recover(args: argparse.Namespace) -> int:
    from modal_jump.cli import emit
    from modal_jump.nodes.recording import recover_bag

    try:
        res = recover_bag(args.bag)
    except (OSError, ValueError) as exc:
        return _fail(args, str(exc))
    payload = {'path': res.path, 'recovered': res.recovered, 'original': res.original,
               'counts': res.counts, 'message_count': sum(res.counts.values()),
               'read_error': res.error}
    if res.recovered:
        human = (f'{res.path}: rewritten with {payload["message_count"]} messages and a summary; '
                 f'original kept as {res.original}')
    else:
        human = f'{res.path}: complete already, nothing to do'
    emit(args, payload, human)
    return 0
