"""Starting, running and stopping a node: start gates, executors, the Jazzy ``main()`` idiom.

* :class:`StartGate` holds a node's first output until its own publishers have as many
  matched subscriptions as its ``start_when`` parameter asks (``'topic:N,...'``, names
  resolved in the node's namespace; lockstep determinism must not depend on how fast DDS
  discovery is).
* :func:`make_executor` and :func:`spin_until_shutdown`: the executor kind of a process
  (``'events'`` default, ``'single'``; node parameter ``executor``, env ``MJ_EXECUTOR``).
* :class:`ShutdownSignals` and :func:`init_process`: SIGINT/SIGTERM only *request* the
  shutdown; the spin loop carries it out between callbacks (see "Shutdown" below).
* :func:`check_ros_arguments`: the ``--params-file`` files of a command line exist, are
  readable YAML and have the params-file structure, checked before ``rclpy.init`` (whose
  ``RCLError`` would otherwise end the process with a traceback).
* :func:`run_node`: init, build the node, spin, clean up; exit status 0 after SIGINT/SIGTERM,
  2 on an invalid start-up parameter or command line (one line on stderr naming it).
* :func:`flush_publishers`: before ``destroy_node`` a stopping node's reliable writers wait
  (:data:`FLUSH_BUDGET` in all) until their readers acknowledged what they hold, so a
  recorder still catching up gets the end of the run.

Shutdown
--------
rclpy's own signal handlers (``rclpy.init()`` on the default context) shut the context down
from the signal, at any moment, and then raise ``KeyboardInterrupt`` wherever the main thread
is.  A timer or subscription callback that is running at that moment fails in ``publish`` or
``get_subscription_count`` (``RCLError: ... context is invalid``) or is interrupted, and the
events executor logs ``[FATAL] Exception in 'timers' callback``.  Here the process is
initialised without them (``SignalHandlerOptions.NO``) and a Python handler only records the
signal; :func:`spin_until_shutdown` sees it after the current ``spin_once`` (at most
``period`` later), so no callback ever runs against a shut-down context, and the clean-up
(executor, :func:`flush_publishers`, ``destroy_node``, ``rclpy.try_shutdown``) happens in that
order on a valid context.
"""
from __future__ import annotations

import os
import re
import signal
import sys
import threading
import time
from typing import Any, Callable, Mapping

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.qos import ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from modal_jump.core.config import ConfigError, load_yaml
from modal_jump.nodes.params import Param, ParameterError

__all__ = ['parse_start_when', 'StartGate', 'EXECUTORS', 'default_executor_kind',
           'make_executor', 'spin_until_shutdown', 'ShutdownSignals', 'init_process',
           'close_executor', 'flush_publishers', 'FLUSH_BUDGET', 'run_node', 'StartupError',
           'check_ros_arguments', 'check_params_file', 'rcl_reason']

#: executor kinds for :func:`make_executor` (node parameter / ``--executor`` / ``MJ_EXECUTOR``)
EXECUTORS = ('events', 'single')


# --------------------------------------------------------------------------- start gate
def parse_start_when(text: str, name: str = 'start_when') -> dict:
    """``"topic:N,/other:M"`` -> ``{'topic': N, '/other': M}`` (minimum matched subscriptions
    per own publisher before a node starts the loop); ``''`` -> ``{}``.  Names are kept as
    written: relative (``joint_states``), private (``~/commands``) or absolute (``/clock``);
    :class:`StartGate` resolves them in its node.  :class:`ParameterError` names the bad entry.
    """
    out = {}
    for item in (x.strip() for x in str(text).split(',')):
        if not item:
            continue
        topic, sep, count = item.rpartition(':')
        try:
            n = int(count)
        except ValueError:
            n = -1
        if not sep or not topic or n < 0:
            raise ParameterError(f"{name}: entries must look like 'topic:N' with N >= 0 "
                                 f'(got {item!r})')
        out[topic] = n
    return out


class StartGate:
    """A node's first output waits until each listed own publisher has enough subscriptions.

    Parameters
    ----------
    node : rclpy.node.Node
        Its logger reports the opening.
    spec : str
        ``'topic:N,...'`` (:func:`parse_start_when`); ``''``: no subscription count to wait for.
        Each name is resolved in the node (namespace, remaps: ``Node.resolve_topic_name``)
        and matched to the publisher of that resolved name.
    publishers : mapping of str to rclpy.publisher.Publisher
        The node's own publishers by topic; ``spec`` may name only these.
    delay : float
        [s] wall, after the counts are met, before the gate opens (a subscription matched on
        the publisher side may not be matched on the reader side yet).
    name : str
        Parameter name in error messages.

    Raises
    ------
    ParameterError
        A malformed entry, or a topic this node does not publish.
    """

    def __init__(self, node, spec: str, publishers: Mapping[str, Any], delay: float = 0.0,
                 name: str = 'start_when'):
        counts = parse_start_when(spec, name)
        own = {pub.topic_name: pub for pub in publishers.values()}
        self._waits = []
        for topic, n in counts.items():
            try:
                resolved = node.resolve_topic_name(topic)
            except RuntimeError as exc:      # rclpy's RCLError: not a valid name
                raise ParameterError(f'{name}: {topic!r} is not a valid topic name '
                                     f'({exc})') from None
            if resolved not in own:
                raise ParameterError(f'{name}: {topic!r} is not published by this node '
                                     f'(one of {sorted(own)})')
            self._waits.append((own[resolved], n))
        self._logger = node.get_logger()
        self._spec = str(spec)
        self.delay = float(delay)
        self._met_at: float | None = None
        #: True once the counts were met and the delay passed (it stays open)
        self.is_open = not self._waits and self.delay <= 0.0

    def poll(self) -> bool:
        """Check the subscription counts (and the delay) while closed; ``True`` once open."""
        if self.is_open:
            return True
        if all(pub.get_subscription_count() >= n for pub, n in self._waits):
            now = time.monotonic()
            if self._met_at is None:
                self._met_at = now
            if now - self._met_at >= self.delay:
                self.is_open = True
                self._waits = []
                self._logger.info(f'subscribers present ({self._spec or "none asked"}): '
                                  'starting')
        return self.is_open


# --------------------------------------------------------------------------- executors
def default_executor_kind() -> str:
    """``MJ_EXECUTOR`` if set to one of :data:`EXECUTORS`, else ``'events'``."""
    kind = os.environ.get('MJ_EXECUTOR', 'events').strip().lower()
    return kind if kind in EXECUTORS else 'events'


def make_executor(kind: str | None = None, context=None):
    """``'events'``: rclpy's ``experimental.EventsExecutor`` (C++ event queue: ~3x less CPU per
    1 kHz message than the ``SingleThreadedExecutor`` here, fewer lost samples);
    ``'single'``: ``SingleThreadedExecutor``.  Falls back to ``'single'`` if the events
    executor is not available.  Spin either with :func:`spin_until_shutdown`.
    """
    from rclpy.executors import SingleThreadedExecutor
    kind = kind or default_executor_kind()
    if kind not in EXECUTORS:
        raise ParameterError(f'executor: must be one of {", ".join(EXECUTORS)} (got {kind!r})')
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            kind = 'single'
        else:
            return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin_until_shutdown(executor, context=None, period: float = 0.1,
                        stop: 'ShutdownSignals | None' = None,
                        deadline: float | None = None) -> None:
    """Spin until the context shuts down, ``stop`` records a signal or ``deadline`` passes.

    Parameters
    ----------
    executor : rclpy executor
        From :func:`make_executor`.
    context : rclpy.context.Context, optional
        Default: the default context.
    period : float
        [s] wall, the ``spin_once`` timeout: how late a signal or the deadline is seen.
    stop : ShutdownSignals, optional
        Ends the loop once it has recorded SIGINT/SIGTERM (:func:`init_process`).
    deadline : float, optional
        [s] ``time.monotonic()`` at which to stop.

    Notes
    -----
    Why not ``executor.spin()``: rclpy 7.1.6's EventsExecutor ``spin()`` (no timeout)
    dispatched nothing and did not return on SIGINT here (timers never fired, SIGKILL needed;
    measured in a two-process experiment, see docs/notes/bench.md).  ``spin_once(timeout)``
    dispatches normally and returns at least every ``period`` s, so shutdown is seen.
    """
    ctx = context or rclpy.get_default_context()
    while ctx.ok() and not (stop is not None and stop.requested):
        if deadline is not None and time.monotonic() >= deadline:
            return
        executor.spin_once(timeout_sec=period)


def close_executor(executor, node=None) -> None:
    """Take ``node`` off ``executor`` and shut the executor down (before ``destroy_node``:
    no callback of the node can run once this returns).
    """
    if executor is None:
        return
    if node is not None:
        executor.remove_node(node)
    executor.shutdown()


#: [s] wall time a stopping node gives its reliable writers to deliver what they hold
#: (:func:`flush_publishers`); below the stance node's ``stale_timeout`` of the shipped system
#: (``config/nodes.yaml``, 0.5 s), which would otherwise see a stopping bridge fall silent
#: while it is still on the graph and hold the motors
FLUSH_BUDGET = 0.25


def flush_publishers(node, budget: float = FLUSH_BUDGET) -> bool:
    """Wait until every reliable writer of ``node`` has its samples acknowledged by all of
    its readers, ``budget`` [s] wall in all; True when all were.

    A destroyed writer takes the samples it has not delivered with it: a recorder that
    fell behind (or is still taking the last burst) loses the tail of the run.  The wait ends
    when the readers acknowledge, which they do when the writer asks with a heartbeat (Fast
    DDS: every ``heartbeatPeriod``, 3 s by default, 50 ms in ``config/fastdds_localhost.xml``).
    Best-effort writers are skipped.
    """
    deadline = time.monotonic() + max(0.0, float(budget))
    done = True
    for pub in list(getattr(node, 'publishers', ())):
        try:
            if pub.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
                continue
            left = deadline - time.monotonic()
            if left <= 0.0 or not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                done = False
        except Exception:      # a writer already gone, a context shutting down: nothing to wait for
            done = False
    return done


# --------------------------------------------------------------------------- signals
class ShutdownSignals:
    """SIGINT and SIGTERM recorded as a shutdown request instead of acting at once.

    The handler only stores the first signal number (later ones are counted and otherwise
    ignored: the shutdown is under way; SIGKILL still ends a process that hangs).  Python runs
    it in the main thread between byte codes, so it never interrupts a callback half-way and
    never invalidates a context under one.  Use as a context manager (handlers installed on
    entry, the previous ones restored on exit) or with :meth:`install` / :meth:`restore`.

    Attributes
    ----------
    signum : int or None
        The first signal received, ``None`` before.
    count : int
        Signals received in all.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.signum: int | None = None
        self.count = 0
        self._previous: dict = {}

    @property
    def requested(self) -> bool:
        """A signal asked for shutdown."""
        return self.signum is not None

    def _handle(self, signum, frame) -> None:
        self.count += 1
        if self.signum is None:
            self.signum = signum

    def install(self) -> 'ShutdownSignals':
        """Install the handler for :data:`SIGNALS` (main thread only; elsewhere a no-op:
        Python delivers signals to the main thread only).
        """
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def restore(self) -> None:
        """Put back the handlers found by :meth:`install`."""
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous = {}

    def __enter__(self) -> 'ShutdownSignals':
        return self.install()

    def __exit__(self, *exc) -> None:
        self.restore()


# --------------------------------------------------------------------------- command line
class StartupError(ValueError):
    """The command line cannot start the process: a ``--params-file`` missing, unreadable or
    not a ROS params file, or ROS arguments that rcl refuses.  The message is one line.
    """


_RCL_LOCATION = re.compile(r',? at /\S+:\d+')


def rcl_reason(exc: BaseException) -> str:
    """The text of an ``RCLError`` on one line, without rcl's source locations."""
    return ' '.join(_RCL_LOCATION.sub('', str(exc)).split()).rstrip(', ')


def _check_parameter_values(values, path: str, where: str) -> None:
    """``ros__parameters`` content: a mapping whose sequences hold one scalar type (rcl
    refuses ``[1, 2.0]`` and ``[1, 'a']``); nested mappings are parameter namespaces.
    """
    if values is None:
        return
    if not isinstance(values, dict):
        raise StartupError(f'--params-file {path}: {where}: must be a mapping of parameter '
                           f'names to values (got {type(values).__name__})')
    for name, value in values.items():
        here = f'{where}.{name}'
        if isinstance(value, dict):
            _check_parameter_values(value, path, here)
        elif isinstance(value, list):
            kinds = {type(v).__name__ for v in value}
            if len(kinds) > 1:
                raise StartupError(f'--params-file {path}: {here}: a list must hold one type '
                                   f'(got {", ".join(sorted(kinds))})')


def _check_node_sections(tree: dict, path: str, where: str) -> None:
    """Node (or namespace) names mapping to sections that end in ``ros__parameters``."""
    for key, value in tree.items():
        here = f'{where}.{key}' if where else str(key)
        if key == 'ros__parameters':
            if not where:
                raise StartupError(f'--params-file {path}: ros__parameters needs a node name '
                                   "above it ('<node>: {ros__parameters: {...}}' or '/**')")
            _check_parameter_values(value, path, here)
        elif isinstance(value, dict):
            _check_node_sections(value, path, here)
        else:
            raise StartupError(f'--params-file {path}: {here}: expected a node section with '
                               f'ros__parameters (got {type(value).__name__} {value!r})'[:300])


def check_params_file(path: str) -> None:
    """Raise :class:`StartupError` unless ``path`` is a readable ROS params file.

    The file must be YAML text whose top level maps node names (``node``, ``/ns/node``,
    ``/**``; namespaces may nest) to sections with a ``ros__parameters`` mapping; an empty
    file is accepted, as rcl does.
    """
    if not os.path.exists(path):
        raise StartupError(f'--params-file {path}: no such file')
    if not os.path.isfile(path):
        raise StartupError(f'--params-file {path}: not a file')
    try:
        data = load_yaml(path)
    except ConfigError as exc:
        raise StartupError(f'--params-file {exc}') from None
    _check_node_sections(data, path, '')


def check_ros_arguments(args) -> None:
    """Check every ``--params-file`` inside the ``--ros-args`` blocks of ``args`` (a full
    command line, ``sys.argv`` style) with :func:`check_params_file`.

    Raises
    ------
    StartupError
        A ``--params-file`` without a file name or a file that is not a ROS params file.
    """
    args = list(args or ())
    in_ros = False
    for i, tok in enumerate(args):
        if tok == '--ros-args':
            in_ros = True
        elif tok == '--':
            in_ros = False
        elif in_ros and tok == '--params-file':
            if i + 1 >= len(args) or args[i + 1].startswith('-'):
                raise StartupError('--params-file: needs a file name')
            check_params_file(args[i + 1])


def init_process(args=None) -> ShutdownSignals:
    """``rclpy.init`` of a process's default context without rclpy's signal handlers, and a
    :class:`ShutdownSignals` installed in their place (installed first, so a signal during
    ``rcl_init`` is recorded too).  Stop with :func:`spin_until_shutdown` (``stop=``), then
    :func:`close_executor`, ``destroy_node``, ``rclpy.try_shutdown()`` and
    :meth:`ShutdownSignals.restore`.

    Raises
    ------
    StartupError
        A ``--params-file`` of ``args`` (default ``sys.argv``) is not a ROS params file
        (:func:`check_ros_arguments`), or rcl refuses the ROS arguments; nothing is
        initialised then.
    """
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    check_ros_arguments(sys.argv if args is None else args)
    stop = ShutdownSignals().install()
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except _rclpy.RCLError as exc:
        stop.restore()
        raise StartupError(f'invalid ROS arguments: {rcl_reason(exc)}') from None
    except BaseException:
        stop.restore()
        raise
    return stop


# --------------------------------------------------------------------------- main
def _executor_parameter(node) -> str:
    """Declare ``executor`` on ``node`` (read-only, default :func:`default_executor_kind`)."""
    spec = Param('executor', default_executor_kind(), 'executor of this process: '
                 "'events' (rclpy experimental EventsExecutor) or 'single' "
                 '(SingleThreadedExecutor)', choices=EXECUTORS, read_only=True)
    if node.has_parameter('executor'):
        return spec.check(node.get_parameter('executor').value)
    return spec.check(node.declare_parameter('executor', spec.default,
                                             spec.descriptor()).value)


def run_node(factory: Callable[[], Any], args=None,
             exit_status: Callable[[Any], int] | None = None) -> int:
    """Jazzy ``main()``: init, build the node, spin, clean up; returns the exit status.

    ``rclpy.init()`` returns None on Jazzy (no context manager).  SIGINT/SIGTERM are recorded
    by :class:`ShutdownSignals` (:func:`init_process`), at any moment from here on, also
    while the factory still builds the node; the loop then ends after the current
    ``spin_once`` and the node is taken off the executor and destroyed on a valid context
    (``destroy_node`` may close files and log), then the context is shut down.  The
    executor is the node parameter ``executor`` ('events' default, 'single'; env
    ``MJ_EXECUTOR`` changes the default).

    Parameters
    ----------
    factory : callable
        ``() -> Node``, called after ``rclpy.init``.
    args : list of str, optional
        Command line for ``rclpy.init`` (``--ros-args ...``).
    exit_status : callable, optional
        ``(node) -> int``, the status after the node spun and shut down (e.g. 1 when it
        stopped on an error); default 0.

    Returns
    -------
    int
        0 after SIGINT/SIGTERM; 2 when a start-up parameter is invalid
        (:class:`ParameterError` from the factory: the message on stderr names the parameter
        and its allowed range, or the parameter the node does not declare) or the command
        line cannot start the process (:class:`StartupError`: a missing or malformed
        ``--params-file``, ROS arguments rcl refuses); else as ``exit_status`` says.
    """
    try:
        stop = init_process(args)
    except StartupError as exc:
        print(exc, file=sys.stderr)
        return 2
    node = ex = None
    status = 0
    try:
        node = factory()
        ex = make_executor(_executor_parameter(node))
        ex.add_node(node)
        spin_until_shutdown(ex, stop=stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParameterError as exc:
        print(f'invalid parameter: {exc}', file=sys.stderr)
        status = 2
    finally:
        close_executor(ex, node)
        if node is not None:
            if status == 0 and exit_status is not None:
                status = int(exit_status(node))
            flush_publishers(node)
            node.destroy_node()
        rclpy.try_shutdown()
        stop.restore()
    return status
