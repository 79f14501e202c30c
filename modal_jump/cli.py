"""modal-jump command line (placeholder until the subcommands land)."""
import sys


def main(argv=None):
    print('modal-jump: no subcommands yet', file=sys.stderr)
    return 2


if __name__ == '__main__':
    sys.exit(main())
