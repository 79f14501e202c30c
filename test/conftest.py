"""Shared test set-up.  DDS stays on this machine whatever the caller's shell says."""
import os

import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
os.environ.setdefault('MPLBACKEND', 'Agg')

# Subprocesses (nodes started as separate executables) import the working tree too.
_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
os.environ['PYTHONPATH'] = os.pathsep.join(
    p for p in (_ROOT, os.environ.get('PYTHONPATH', '')) if p)


@pytest.fixture
def fuzz_count() -> int:
    """Messages per fuzz test: ``MODAL_JUMP_FUZZ_COUNT`` (``make fuzz``: 10 000), else 1 000.

    1 000 random messages reach every rejection reason of the readers many times over (each
    of the nine malformation kinds about 110 times); the 10 000-message runs are for a
    longer search, outside ``make test``.
    """
    return int(os.environ.get('MODAL_JUMP_FUZZ_COUNT', '1000'))
