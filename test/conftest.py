"""Shared test set-up.  DDS stays on this machine whatever the caller's shell says."""
import fcntl
import os
import sys
import tempfile

import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
os.environ.setdefault('MPLBACKEND', 'Agg')

# Subprocesses (nodes started as separate executables) import the working tree too.
_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
os.environ['PYTHONPATH'] = os.pathsep.join(
    p for p in (_ROOT, os.environ.get('PYTHONPATH', '')) if p)

# Fast DDS binds every socket to the loopback interface (config/fastdds_localhost.xml, the
# profile of the demo); Fast DDS 2.x reads FASTRTPS_DEFAULT_PROFILES_FILE, 3.x FASTDDS_...
if not (os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE')
        or os.environ.get('FASTDDS_DEFAULT_PROFILES_FILE')):
    _PROFILE = os.path.join(_ROOT, 'config', 'fastdds_localhost.xml')
    os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = _PROFILE
    os.environ['FASTDDS_DEFAULT_PROFILES_FILE'] = _PROFILE
    os.environ['RMW_FASTRTPS_USE_QOS_FROM_XML'] = '1'     # its readers' memory policy


#: One test run per machine at a time: the modules' ROS domain ids are fixed, so two runs at
#: once (two checkouts, a CI clone beside a working tree) would discover each other's nodes.
#: A run holds an exclusive lock on this file; a second one waits for it (message on stderr).
DOMAIN_LOCK = os.path.join(tempfile.gettempdir(), 'modal_jump_test_domains.lock')


def pytest_configure(config):
    fd = os.open(DOMAIN_LOCK, os.O_RDONLY | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        print(f'waiting for another modal_jump test run on this machine (lock {DOMAIN_LOCK})',
              file=sys.stderr, flush=True)
        fcntl.flock(fd, fcntl.LOCK_EX)
    config._modal_jump_domain_lock = fd


def pytest_unconfigure(config):
    fd = getattr(config, '_modal_jump_domain_lock', None)
    if fd is not None:
        os.close(fd)                # releases the lock
        config._modal_jump_domain_lock = None


@pytest.fixture(scope='session', autouse=True)
def ros_log_dir(tmp_path_factory):
    """ROS logs of the test process and of every node it starts go to a directory of this
    session (``ROS_LOG_DIR``, read at the first ``rclpy.init`` of a process), never to
    ``~/.ros/log``.
    """
    path = tmp_path_factory.mktemp('ros_log')
    old = os.environ.get('ROS_LOG_DIR')
    os.environ['ROS_LOG_DIR'] = str(path)
    yield path
    if old is None:
        os.environ.pop('ROS_LOG_DIR', None)
    else:
        os.environ['ROS_LOG_DIR'] = old


@pytest.fixture
def fuzz_count() -> int:
    """Messages per fuzz test: ``MODAL_JUMP_FUZZ_COUNT`` (``make fuzz``: 10 000), else 1 000.

    1 000 random messages reach every rejection reason of the readers many times over (each
    of the nine malformation kinds about 110 times); the 10 000-message runs are for a
    longer search, outside ``make test``.
    """
    return int(os.environ.get('MODAL_JUMP_FUZZ_COUNT', '1000'))


#: [s] a test whose call takes longer than this belongs under the ``slow`` marker
SLOW_SECONDS = 10.0
_unmarked_slow: list = []


def pytest_runtest_logreport(report):
    """Note every test call longer than :data:`SLOW_SECONDS` that is not marked ``slow``."""
    if report.when == 'call' and report.duration > SLOW_SECONDS and 'slow' not in report.keywords:
        _unmarked_slow.append((report.nodeid, report.duration))


def pytest_terminal_summary(terminalreporter):
    """List the tests that took longer than :data:`SLOW_SECONDS` without the ``slow`` marker
    (``make test-fast`` would run them), so that they get it.
    """
    if _unmarked_slow:
        terminalreporter.write_sep('-', f'longer than {SLOW_SECONDS:g} s, not marked slow')
        for nodeid, duration in _unmarked_slow:
            terminalreporter.write_line(f'{duration:6.1f} s  {nodeid}')


@pytest.fixture
def ros_graph(request):
    """``(context, add, spin_until)``: an rclpy Context and a SingleThreadedExecutor of the
    test's own; ``add(node)`` puts a node on it (destroyed at the end), ``spin_until(cond,
    what)`` spins until ``cond()`` or fails after the module's ``DEADLINE`` [s].  The domain id
    is one of the module's ``ROS_GRAPH_DOMAINS`` (a range of its block in ros_domains.py),
    chosen by the test's id.
    """
    import time

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    import ros_domains
    deadline = request.module.DEADLINE
    domain = ros_domains.pick(request.module.__name__, request.node.nodeid,
                              request.module.ROS_GRAPH_DOMAINS)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    ex = SingleThreadedExecutor(context=ctx)
    nodes = []

    def add(node):
        nodes.append(node)
        ex.add_node(node)
        return node

    def spin_until(cond, what):
        end = time.monotonic() + deadline
        while not cond():
            if time.monotonic() > end:
                raise AssertionError(f'timed out waiting for {what}')
            ex.spin_once(timeout_sec=0.01)

    yield ctx, add, spin_until
    for n in nodes:
        ex.remove_node(n)
        n.destroy_node()
    ex.shutdown()
    rclpy.try_shutdown(context=ctx)


@pytest.fixture
def ros_context(request):
    """An rclpy Context of the test's own on one of the module's ``ROS_CONTEXT_DOMAINS`` (a
    range of its block in ros_domains.py, chosen by the test's id); ``ctx.make(cls,
    **overrides)`` builds a node class on it with those parameter overrides, destroyed at the
    end.
    """
    import rclpy
    from rclpy.parameter import Parameter

    import ros_domains
    c = rclpy.Context()
    rclpy.init(context=c, domain_id=ros_domains.pick(request.module.__name__, request.node.nodeid,
                                                     request.module.ROS_CONTEXT_DOMAINS))
    c.test_nodes = []

    def make(cls, **overrides):
        node = cls(context=c, parameter_overrides=[Parameter(k, value=v)
                                                   for k, v in overrides.items()])
        c.test_nodes.append(node)
        return node

    c.make = make
    yield c
    for n in c.test_nodes:
        n.destroy_node()
    rclpy.try_shutdown(context=c)
