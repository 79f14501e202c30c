"""``python -m modal_jump.cli``: the ``modal-jump`` command line."""
import sys

from modal_jump.cli import main

sys.exit(main())
