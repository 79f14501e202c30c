"""The core room never imports rclpy (docs/ARCHITECTURE.md): import all of it in a fresh process."""
import subprocess
import sys

_SCRIPT = r'''
import importlib, pkgutil, sys
import modal_jump.core as core
names = sorted(m.name for m in pkgutil.walk_packages(core.__path__, core.__name__ + '.'))
for name in names:
    importlib.import_module(name)
bad = sorted(m for m in sys.modules if m == 'rclpy' or m.startswith('rclpy.'))
print(len(names))
if bad:
    sys.exit('rclpy loaded by modal_jump.core: ' + ', '.join(bad[:5]))
'''


def test_core_imports_without_rclpy():
    proc = subprocess.run([sys.executable, '-c', _SCRIPT], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert int(proc.stdout.split()[-1]) >= 4      # modal, matching, stance, legs at least
