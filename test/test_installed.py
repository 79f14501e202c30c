"""The installed artifact: what a user runs after ``make``, from an empty directory.

The package is installed the way the Makefile does (``pip install --no-deps
--no-build-isolation .``) from a copy of the source tree into a temporary prefix
(``--ignore-installed`` so that the copy in ``.venv`` stays untouched).  Every console script
and every example of the README's "Command line" section then runs as a subprocess with
``PYTHONPATH`` = that prefix's ``site-packages`` only, from an empty working directory, so the
checkout is not importable; ``AMENT_PREFIX_PATH`` is the venv, as the Makefile sets it.
"""
import json
import os
import shutil
import signal
import subprocess
import sys
import sysconfig
import time
from pathlib import Path

import pytest

import ros_domains

ROOT = Path(__file__).resolve().parents[1]
#: what setup.py packages (the repository's top level that the build reads)
SOURCES = ('setup.py', 'setup.cfg', 'package.xml', 'resource', 'modal_jump', 'sim_bridge',
           'config')
NODES = ('stance_control_node', 'mode_matching_node', 'efficiency_node', 'recorder_node',
         'sim_bridge_node')
#: one DDS domain per process that starts rclpy (the module's block in ros_domains.py)
DOMAINS = dict(zip(('record',) + NODES, ros_domains.block(__name__), strict=False))


@pytest.fixture(scope='module')
def installed(tmp_path_factory):
    """``(prefix, site_packages, env, workdir)`` of a fresh install of the working tree."""
    src = tmp_path_factory.mktemp('src')
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name,
                            ignore=shutil.ignore_patterns('__pycache__', '*.pyc', '*.egg-info'))
        else:
            shutil.copy2(path, src / name)
    prefix = tmp_path_factory.mktemp('prefix')
    cmd = [sys.executable, '-m', 'pip', 'install', '--quiet', '--disable-pip-version-check',
           '--no-deps', '--no-build-isolation', '--ignore-installed', '--no-warn-script-location',
           '--prefix', str(prefix), str(src)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    site = Path(sysconfig.get_path('purelib', vars={'base': str(prefix),
                                                    'platbase': str(prefix)}))
    assert (site / 'modal_jump' / '__init__.py').is_file()
    env = {k: v for k, v in os.environ.items() if not k.startswith(('PYTHON', 'ROS_'))}
    env.update(PYTHONPATH=str(site), PYTHONNOUSERSITE='1', PYTHONSAFEPATH='1',
               PYTHONDONTWRITEBYTECODE='1', MPLBACKEND='Agg', AMENT_PREFIX_PATH=sys.prefix,
               PATH=os.pathsep.join((str(prefix / 'bin'), env.get('PATH', ''))),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    work = tmp_path_factory.mktemp('empty')
    return prefix, site, env, work


def run(installed, *argv, domain=None, timeout=300):
    """Run ``argv`` (a console script of the prefix) in the empty directory."""
    prefix, _, env, work = installed
    env = dict(env)
    if domain is not None:
        env['ROS_DOMAIN_ID'] = str(domain)
    exe = prefix / 'bin' / argv[0]
    assert exe.is_file(), f'console script {argv[0]} not installed'
    return subprocess.run([str(exe), *argv[1:]], cwd=work, env=env, capture_output=True,
                          text=True, timeout=timeout)


def run_json(installed, *argv, **kw) -> dict:
    p = run(installed, *argv, **kw)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout)


def test_the_installed_copy_is_imported_not_the_checkout(installed):
    prefix, site, env, work = installed
    code = ('import json, modal_jump, sim_bridge\n'
            'from modal_jump.core import package_data as P\n'
            'print(json.dumps({"modal_jump": modal_jump.__file__, "sim_bridge": sim_bridge.__file__,'
            ' "checkout": str(P.checkout_root()), "robot": str(P.config_path("robot_hopper.yaml")),'
            ' "urdf": str(P.urdf_path("quadruped.urdf"))}))')
    p = subprocess.run([sys.executable, '-c', code], cwd=work, env=env, capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert Path(d['modal_jump']).is_relative_to(site)
    assert Path(d['sim_bridge']).is_relative_to(site)
    assert d['checkout'] == 'None'
    share = prefix / 'share' / 'modal_jump'
    assert Path(d['robot']) == share / 'config' / 'robot_hopper.yaml'   # not .venv's copy
    assert Path(d['urdf']) == share / 'urdf' / 'quadruped.urdf'
    assert not (site / 'modal_jump' / 'urdf').exists()                 # one place for URDFs


def test_every_console_script_is_installed(installed):
    prefix = installed[0]
    for exe in ('modal-jump', *NODES):
        assert os.access(prefix / 'bin' / exe, os.X_OK), exe


def test_cli_help(installed):
    p = run(installed, 'modal-jump', '--help')
    assert p.returncode == 0
    for cmd in ('design', 'invariance', 'hop', 'poincare', 'record'):
        assert cmd in p.stdout


def test_design_two_segment(installed):
    d = run_json(installed, 'modal-jump', 'design', 'two-segment', '--json')
    assert d['converged'] is True
    assert abs(d['variables']['m_l']) < 1e-9 and abs(d['variables']['k2/k1'] - 1) < 1e-9
    assert Path(d['config']).is_relative_to(installed[0])


def test_design_pantograph(installed):
    p = run(installed, 'modal-jump', 'design', 'pantograph')
    assert p.returncode == 0, p.stderr
    assert 'matched' in p.stdout and 'eq. 20' in p.stdout
    d = run_json(installed, 'modal-jump', 'design', 'pantograph', '--json')
    assert abs(d['m3'] - d['paper']['m3']) <= 1e-12 * d['paper']['m3']        # eq. (24)


def test_invariance_with_plot(installed):
    d = run_json(installed, 'modal-jump', 'invariance', '--case', 'matched', '--plot',
                 'fig4a.png', '--json')
    assert d['max_off_mode_deviation_rad'] < 1e-7
    assert Path(d['plot']).name == 'fig4a.png' and (installed[3] / 'fig4a.png').is_file()


def test_hop_with_plot(installed):
    d = run_json(installed, 'modal-jump', 'hop', '--hops', '5', '--takeoff-angle', '2',
                 '--plot', 'hop.png', '--json')
    assert set(d) >= {'command', 'summary', 'per_hop', 'plot'}
    assert d['summary']['hops'] == 5 and d['summary']['fell'] is False
    assert (installed[3] / 'hop.png').is_file()


def test_bad_config_exits_2_naming_file_and_field(installed, tmp_path):
    bad = tmp_path / 'bad.yaml'
    text = (installed[0] / 'share' / 'modal_jump' / 'config' / 'two_segment.yaml').read_text()
    bad.write_text(text.replace('k1: 2.0', 'k1: -2.0'))
    p = run(installed, 'modal-jump', 'design', 'two-segment', '--config', str(bad), '--json')
    assert p.returncode == 2 and p.stdout == ''
    assert 'bad.yaml: leg.k1: must be > 0 [N m/rad]' in p.stderr


@pytest.mark.slow
@pytest.mark.long
def test_poincare(installed):
    d = run_json(installed, 'modal-jump', 'poincare', '--perturb', '0', '--json')
    assert d['command'] == 'poincare' and d['exponentially_stable'] is True
    assert max(d['cases'][0]['eigenvalue_magnitudes']) < 1.0


@pytest.mark.ros
def test_record(installed):
    d = run_json(installed, 'modal-jump', 'record', '--output', 'runs/manual', '--duration',
                 '1', '--json', domain=DOMAINS['record'], timeout=120)
    assert set(d) >= {'bag', 'messages', 'counts', 'complete'}
    assert d['complete'] is True
    assert (installed[3] / d['bag']).is_file()          # relative to the working directory


@pytest.mark.ros
@pytest.mark.parametrize('node', NODES)
def test_node_starts_with_packaged_parameters(installed, node):
    """Each node starts from its default (packaged) configuration, publishes ``/diagnostics``
    (its timers run only once construction has finished) and exits 0 on SIGINT.
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor

    prefix, _, env, work = installed
    env = dict(env, ROS_DOMAIN_ID=str(DOMAINS[node]))
    proc = subprocess.Popen([str(prefix / 'bin' / node)], cwd=work, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAINS[node])
    probe = rclpy.create_node('installed_probe', context=ctx)
    got = []
    probe.create_subscription(DiagnosticArray, '/diagnostics', got.append, 10)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(probe)
    try:
        deadline = time.monotonic() + 60.0
        while not got and proc.poll() is None and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.1)
    finally:
        ex.shutdown()
        probe.destroy_node()
        rclpy.try_shutdown(context=ctx)
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            out, err = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate()
    assert got, f'{node}: no /diagnostics (exit {proc.returncode}): {err[-2000:]}'
    assert proc.returncode == 0, err[-2000:]
