"""The test run's machine-wide lock (conftest.DOMAIN_LOCK): while this run holds it, a
second run cannot take it, so two runs never share the modules' fixed ROS domain ids.
"""
import os
import subprocess
import sys

from conftest import DOMAIN_LOCK

TAKE = ('import fcntl, os, sys\n'
        'fd = os.open(sys.argv[1], os.O_RDONLY)\n'
        'fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)\n')


def test_a_second_run_cannot_take_the_domain_lock():
    assert os.path.exists(DOMAIN_LOCK)
    r = subprocess.run([sys.executable, '-c', TAKE, DOMAIN_LOCK], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode != 0
    assert 'BlockingIOError' in r.stderr
