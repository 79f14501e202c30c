"""The whole tree passes the linter that ROS packages run as ``test_flake8`` / ``test_pep257``.

``ruff`` (pinned in ``requirements.txt``) with ``ruff.toml`` at the repository root checks
pyflakes, pycodestyle and pep257-style docstrings (numpydoc convention).
"""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _ruff():
    exe = Path(sys.executable).with_name('ruff')
    if exe.is_file():
        return str(exe)
    return shutil.which('ruff')


def test_ruff_clean_on_the_whole_tree():
    ruff = _ruff()
    if ruff is None:
        pytest.skip('ruff is not installed (make test installs it from requirements.txt)')
    r = subprocess.run([ruff, 'check', '--no-cache', '--config', str(ROOT / 'ruff.toml'), str(ROOT)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
