"""Console-script entry points: a Ctrl-C while a node module is still importing exits 0
without a traceback (the handlers of ``run_node`` are not installed yet at that time).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

# A node module stand-in that interrupts itself in the middle of its imports.
SELF_INTERRUPTING = textwrap.dedent('''
    import os, signal, time
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(0.1)           # the handler runs here, at the next bytecode (main must not run)

    def main():
        print('main ran')
''')


def _python(tmp_path, code):
    (tmp_path / 'interrupted_node.py').write_text(SELF_INTERRUPTING)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), *sys.path]))
    return subprocess.run([sys.executable, '-c', code], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=60)


def test_interrupt_during_the_import_exits_0_quietly(tmp_path):
    p = _python(tmp_path, 'from modal_jump.nodes.entry import run_module_main; '
                          'run_module_main("interrupted_node")')
    assert p.returncode == 0, p.stderr
    assert 'Traceback' not in p.stderr and 'KeyboardInterrupt' not in p.stderr
    assert 'main ran' not in p.stdout


def test_without_the_entry_the_same_import_ends_in_a_traceback(tmp_path):
    """The control: the stand-in does hit the window the entry covers.  Python's own
    SIGINT handler is installed first: a process started in the background of a
    non-interactive shell (as CI may run the tests) inherits SIGINT ignored.
    """
    p = _python(tmp_path, 'import signal; signal.signal(signal.SIGINT, signal.default_int_handler); '
                          'import interrupted_node')
    assert p.returncode != 0 and 'KeyboardInterrupt' in p.stderr


@pytest.mark.parametrize('exe', ['stance_control_node', 'mode_matching_node', 'efficiency_node',
                                 'recorder_node', 'sim_bridge_node'])
def test_every_node_script_enters_through_the_entry_module(exe):
    from importlib.metadata import entry_points
    (ep,) = [e for e in entry_points(group='console_scripts') if e.name == exe]
    assert ep.value == f'modal_jump.nodes.entry:{exe}'
    from modal_jump.nodes import entry
    assert callable(getattr(entry, exe))
