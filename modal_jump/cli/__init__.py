"""``modal-jump`` command line.

Each group of subcommands lives in its own module with a ``register(subparsers)``
function; ``register`` adds sub-parsers whose ``func(args) -> int`` runs the command.
Every subcommand offers ``--json`` (one JSON object on stdout) and a human-readable
default.  Errors in arguments or configuration exit with status 2 and a message that
names the offending field.
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
import sys

from modal_jump.core.config import ConfigError

#: modules contributing subcommands, in help order
SUBCOMMAND_MODULES = (
    'modal_jump.cli.design',    # design, invariance            (000)
    'modal_jump.cli.control',   # hop, poincare                 (001)
    'modal_jump.cli.record',    # record                        (ROS bags)
    'modal_jump.cli.bag',       # bag info | recover            (MCAP files)
    'modal_jump.cli.report',    # report BAG --out DIR          (figures of a run)
    'modal_jump.cli.run',       # run [--composed]              (the ROS system)
    'modal_jump.cli.compare',   # compare [--json] [--quick]    (modal vs non-modal vs Raibert)
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='modal-jump',
        description='Nonlinear eigenmodes and modal-matching jumping control '
                    '(Lakatos et al., DLR).')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    sub.required = True
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def output_file(path: str) -> str:
    """Check an output file argument (``--plot FILE.png``), as an argparse ``type``.

    Its directory must exist and be writable, checked before any work; no directory is
    created.
    """
    parent = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise argparse.ArgumentTypeError(f'{path} is a directory, not a file')
    if not os.path.isdir(parent):
        raise argparse.ArgumentTypeError(f'{path}: directory {parent} does not exist')
    if not os.access(parent, os.W_OK):
        raise argparse.ArgumentTypeError(f'{path}: directory {parent} is not writable')
    return path


def emit(args: argparse.Namespace, payload: dict, human: str) -> None:
    """Print ``payload`` as one JSON object (``--json``) or ``human`` text."""
    if getattr(args, 'json', False):
        json.dump(payload, sys.stdout, allow_nan=True, default=_to_jsonable)
        sys.stdout.write('\n')
    else:
        sys.stdout.write(human.rstrip('\n') + '\n')
    sys.stdout.flush()


def _to_jsonable(obj):
    try:
        import numpy as np
        if isinstance(obj, np.ndarray):
            return obj.tolist()
        if isinstance(obj, np.generic):
            return obj.item()
    except ImportError:  # pragma: no cover
        pass
    raise TypeError(f'not JSON serialisable: {type(obj).__name__}')


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        print(f'modal-jump {args.command}: invalid configuration: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
