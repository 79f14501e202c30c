"""``sim_bridge_node``: the pybullet robot (:class:`sim_bridge.sim.BridgeSim`) on ROS 2 topics.

Publishes (docs/ARCHITECTURE.md, TOPICS table; every header stamped with *simulated* time;
names relative to the node's namespace, written here as they resolve in the root namespace,
except the absolute ``/clock`` and ``/diagnostics`` — a namespaced system remaps ``/clock``
into its namespace, :func:`modal_jump.nodes.system.namespace_arguments`):

* ``/joint_states`` (sensor_msgs/JointState), one message per control step with every joint
  the controller needs (:class:`modal_jump.nodes.inputs.StateLayout`): ``<leg>_thigh``,
  ``<leg>_pulley`` = paper ``(q1, q2)`` (position [rad], velocity [rad/s], effort = spring
  torque [Nm]); the motors ``<leg>_thigh_motor``, ``<leg>_pulley_motor`` (theta [rad],
  theta-dot [rad/s], effort = the same spring torque); the planar base joints of the URDF
  ``base_x``, ``base_z`` (, ``base_pitch``): trunk position and velocity, world frame;
* at ``tools_rate`` (0 = off), for tools: ``/motor_states`` (sensor_msgs/JointState, the motors
  under the link names), ``/odom`` (nav_msgs/Odometry: trunk pose in ``odom``, twist in the
  ``trunk`` frame, REP 105), ``/ground_truth/contacts`` (modal_jump_msgs/ContactState,
  validation only, while somebody subscribes);
* ``/clock`` (rosgraph_msgs/Clock), ``/diagnostics`` (diagnostic_msgs/DiagnosticArray).

Subscribes ``/motor_commands`` (sensor_msgs/JointState): motor positions ``theta_des`` [rad]
matched *by name* (any order).  Mis-sized arrays, unknown / missing / duplicate names,
non-finite values and stale stamps are rejected (rate-limited error, counted per reason in
the diagnostics); the last good command stays.  Out-of-limit positions are clamped by the
simulation and counted.

Lockstep (default): the bridge publishes the state of step k (stamp ``t_k = k dt``) and
advances physics, inside the subscription callback, only when a command with
``header.stamp == t_k`` arrives; a wall-clock watchdog re-publishes state k when no such
command came within ``command_timeout``, so a lost message cannot deadlock the loop.
Free-running (``lockstep:=false``, as a hardware driver): a thread of its own steps at the
wall-clock instants ``t0 + k control_period`` with the latest command, whatever the executor
is doing (composed with the nodes or not).  A tick that finds no answer to the state it
published last holds the previous command (``held_commands``); answers that come after the
next tick are applied late (``late_commands``); a tick more than one period late skips the
lost instants and counts them (``missed_cycles``).  All counted on ``/diagnostics``.
"""
from __future__ import annotations

import dataclasses
import math
import sys
import threading
import time

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from modal_jump_msgs.msg import ContactState
from modal_jump.nodes.diagnostics import DiagnosticsPublisher
from modal_jump.nodes.inputs import state_size_bound
from modal_jump.nodes.params import Param, ParameterError, declare_config, parameter_errors
from modal_jump.nodes.qos import (
    CLOCK_QOS, COMMAND_QOS, CONTACTS_QOS, QUIET_PUB, QUIET_SUB, STATE_PUB_QOS)
from modal_jump.nodes.robot_setup import state_layout
from modal_jump.nodes.stamps import stamp_to_ns
from modal_jump.nodes.startup import StartGate, run_node
from modal_jump.nodes.wire import (ContactStateEncoder, JointStateEncoder, OdometryEncoder,
                                   WireError, decode_joint_state, encode_time)
from sim_bridge.sim import LEGS, BridgeSim, SimState, SimulationError, load_robot_params

__all__ = ['BridgeConfig', 'PARAMS', 'CommandError', 'parse_motor_command', 'SimBridgeNode',
           'main', 'planar_odometry']


class CommandError(ValueError):
    """A motor command message is malformed; ``reason`` is a short counter key."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


def parse_motor_command(names, positions, velocities, efforts,
                        expected: tuple[str, ...]) -> np.ndarray:
    """Motor positions in ``expected`` order from a JointState's fields, matched by name.

    Raises
    ------
    CommandError
        ``size`` (position/velocity/effort length differs from names), ``unknown_name``,
        ``duplicate_name``, ``missing_name`` or ``non_finite``.
    """
    names = list(names)
    n = len(names)
    if len(positions) != n:
        raise CommandError('size', f'motor command: {n} names but {len(positions)} positions')
    for field, values in (('velocity', velocities), ('effort', efforts)):
        if len(values) not in (0, n):
            raise CommandError('size', f'motor command: {n} names but {len(values)} {field} '
                                       'values (must be 0 or equal)')
    index = {name: i for i, name in enumerate(expected)}
    theta = np.full(len(expected), np.nan)
    seen = set()
    for name, value in zip(names, positions):
        i = index.get(name)
        if i is None:
            raise CommandError('unknown_name', f'motor command: unknown joint {name!r} '
                                               f'(expected {list(expected)})')
        if name in seen:
            raise CommandError('duplicate_name', f'motor command: joint {name!r} given twice')
        seen.add(name)
        theta[i] = value
    missing = [name for name in expected if name not in seen]
    if missing:
        raise CommandError('missing_name', f'motor command: joints {missing} missing')
    if not np.all(np.isfinite(theta)):
        bad = expected[int(np.flatnonzero(~np.isfinite(theta))[0])]
        raise CommandError('non_finite', f'motor command: {bad!r} is not finite')
    return theta


def planar_odometry(pose: np.ndarray, twist: np.ndarray):
    """Quaternion and child-frame twist of the planar trunk.

    Parameters
    ----------
    pose : (x, z, pitch) [m, m, rad], world frame, pitch about +y.
    twist : (vx, vz, pitch_rate) [m/s, m/s, rad/s], world frame.

    Returns
    -------
    quat : (x, y, z, w)
        Rotation about +y by ``pitch``.
    v_body : (vx, vy, vz)
        Linear velocity in the trunk frame, ``R(pitch)^T v`` (nav_msgs twist convention).
    """
    pitch = float(pose[2])
    c, s = math.cos(pitch), math.sin(pitch)
    vx, vz = float(twist[0]), float(twist[1])
    # R_y(p) = [[c, 0, s], [0, 1, 0], [-s, 0, c]];  v_body = R^T v_world.
    v_body = (c * vx - s * vz, 0.0, s * vx + c * vz)
    return (0.0, math.sin(0.5 * pitch), 0.0, math.cos(0.5 * pitch)), v_body


@dataclasses.dataclass(frozen=True)
class BridgeConfig:
    """Typed node parameters (see :data:`PARAMS` for meaning and ranges)."""

    robot: str
    robot_config: str
    lockstep: bool
    control_period: float       # [s]
    gui: bool
    seed: int
    drop_height: float          # [m] lowest foot above ground at start
    command_timeout: float      # [s] wall time before a lockstep state is re-published
    substeps: int               # physics steps per control period (0 = from the config)
    diagnostics_period: float   # [s] wall
    clock_period: float         # [s] sim time between /clock messages (0 = every step)
    tools_rate: float           # [Hz] sim time: /motor_states, /odom, contacts (0 = off)
    start_when: str             # '/topic:N,...' subscriptions before the first state
    command_source: str         # node name of the one commanding publisher ('' = any)
    control_config: str         # controller YAML whose limits box the commands
    control_limits: bool        # enforce the controller's box and rate limit
    command_watchdog: float     # [s] wall, free-running: no valid command -> safe posture


PARAMS = (
    Param('robot', 'quadruped', "robot model: 'quadruped' (000 Fig. 5) or 'hopper'",
          choices=tuple(sorted(LEGS)), read_only=True),
    Param('robot_config', '', 'robot parameter YAML; empty = config/robot_<robot>.yaml of the '
          'package', read_only=True),
    Param('lockstep', True, 'step physics only on the command answering the last state',
          read_only=True),
    Param('control_period', 1e-3, 'control period = one physics step of the bridge [s]',
          low=1e-4, high=1e-2, read_only=True),
    Param('gui', False, 'open the pybullet GUI instead of DIRECT', read_only=True),
    Param('seed', 0, 'seed of the simulation random generator', low=0, high=2**31 - 1,
          read_only=True),
    Param('drop_height', 0.05, 'initial height of the lowest foot above the ground [m]',
          low=0.0, high=1.0, read_only=True),
    Param('command_timeout', 0.1, 'lockstep: wall time without the awaited command before the '
          'state is re-published [s]', low=1e-3, high=10.0),
    Param('substeps', 0, 'physics substeps per control period (0 = from robot_config)',
          low=0, high=100, read_only=True),
    Param('diagnostics_period', 1.0, 'wall period of /diagnostics [s]', low=0.05, high=60.0,
          read_only=True),
    Param('clock_period', 0.01, 'simulated time between /clock messages [s]; 0 = every '
          'control step (message stamps always carry the exact step time)', low=0.0,
          high=1.0, read_only=True),
    Param('tools_rate', 0.0, 'rate of /motor_states, /odom and /ground_truth/contacts for '
          'tools, by simulated time [Hz]; 0 = off (the controller reads /joint_states only)',
          low=0.0, high=10000.0, read_only=True),
    Param('start_when', '', "publish the first state only once each listed state topic has "
          "this many subscriptions, e.g. '/joint_states:4,/clock:1' (lockstep determinism "
          'must not depend on DDS discovery); empty: at once', read_only=True),
    Param('command_source', 'stance_control_node', 'node name of the one publisher whose '
          '/motor_commands are applied; while another node publishes there, no command can be '
          "attributed and all are rejected ('foreign_source'); empty: any publisher",
          read_only=True),
    Param('control_config', '', 'controller YAML whose limits (box, rate) the commands must '
          'keep (a path, or the name of a packaged file; empty: config/<robot>_control.yaml, '
          'else config/hopper_control.yaml)', read_only=True),
    Param('control_limits', True, "enforce the controller's motor box and rate limit on every "
          'command (clamped, counted in commands_limited); false: the simulation\'s wider '
          'motor limits only', read_only=True),
    Param('command_watchdog', 0.25, 'free-running: no valid command for this wall time -> the '
          "motors go to the controller's safe posture at its rate limit (counted) [s]",
          low=1e-3, high=60.0, read_only=True),
)


def _free_running_timeout(old: BridgeConfig, new: BridgeConfig, names) -> str | None:
    """Reason to refuse ``command_timeout`` without lockstep, where nothing is re-published."""
    if 'command_timeout' in names and not new.lockstep:
        return 'command_timeout: not used without lockstep (lockstep is false)'
    return None


class SimBridgeNode(Node):
    """The simulated robot as a ROS 2 node.  ``kwargs`` go to :class:`rclpy.node.Node`.

    Raises
    ------
    ParameterError
        A start-up parameter is out of range or the robot configuration is invalid (the
        message names the parameter and the allowed range).
    """

    def __init__(self, **kwargs):
        super().__init__('sim_bridge_node', **kwargs)
        self.sim = None
        try:
            self.config = cfg = declare_config(self, PARAMS, BridgeConfig, self._on_config,
                                               _free_running_timeout)
            with parameter_errors('robot_config'):
                #: the validated robot parameters the simulation was built from
                self.params = load_robot_params(cfg.robot, cfg.robot_config or None)
            with parameter_errors(''):          # the message names gui / substeps / height
                self.sim = BridgeSim(cfg.robot, self.params, dt=cfg.control_period,
                                     substeps=cfg.substeps or None, gui=cfg.gui, seed=cfg.seed)
                self._state: SimState = self.sim.reset(self.sim.drop_state(cfg.drop_height))
        except Exception:
            self.destroy_node()             # leave no half-built node in the context
            raise
        self.names = self.sim.motor_names
        self.layout = state_layout(cfg.robot, self.names)
        self._dt_ns = int(round(cfg.control_period * 1e9))
        # tools' topics every _tools_every steps (0 = never), by step index: deterministic
        self._tools_every = (max(int(round(1.0 / (cfg.tools_rate * cfg.control_period))), 1)
                             if cfg.tools_rate > 0 else 0)
        # /clock at clock_period (100 Hz default, as simulators publish it): every rclpy node
        # with use_sim_time pays for each /clock message; the state stamps stay exact.
        self._clock_ns = max(int(round(cfg.clock_period * 1e9)), 1)
        self._last_clock_ns = None
        self.counters = {'steps': 0, 'commands_accepted': 0, 'commands_rejected': 0,
                         'commands_clamped': 0, 'republished': 0, 'duplicate_answers': 0}
        self.counters['commands_limited'] = 0
        if not cfg.lockstep:
            self.counters.update({'commands_on_time': 0, 'held_commands': 0,
                                  'late_commands': 0, 'missed_cycles': 0,
                                  'watchdog_trips': 0, 'watchdog_ticks': 0})
        self.rejections: dict[str, int] = {}
        # a longer command is not one for these motors: rejected on its length, not decoded
        self._max_command_bytes = state_size_bound(self.names)
        self._log_after = -math.inf      # wall time [s] of the next rejection error log
        self.last_error = ''
        self.failed = ''                     # SimulationError text; the bridge stops
        self._last_cmd_ns = -1
        self._setup_command_limits(cfg)
        self._wall_start = time.monotonic()
        self._diag_last = (self._wall_start, 0, 0)      # wall, steps, rejections
        self._prealloc_messages()

        # The per-step endpoints go without rclpy's default QoS-event handlers (QUIET_*):
        # their waitables in every executor wait cost more than the physics at 1 kHz.
        self.pub_joints = self.create_publisher(JointState, 'joint_states', STATE_PUB_QOS,
                                                event_callbacks=QUIET_PUB)
        self.pub_motors = self.create_publisher(JointState, 'motor_states', STATE_PUB_QOS,
                                                event_callbacks=QUIET_PUB)
        self.pub_odom = self.create_publisher(Odometry, 'odom', STATE_PUB_QOS,
                                              event_callbacks=QUIET_PUB)
        self.pub_clock = self.create_publisher(Clock, '/clock', CLOCK_QOS,
                                               event_callbacks=QUIET_PUB)
        self.pub_contacts = self.create_publisher(ContactState, 'ground_truth/contacts',
                                                  CONTACTS_QOS, event_callbacks=QUIET_PUB)
        self.sub_cmd = self.create_subscription(
            JointState, 'motor_commands', self._on_command, COMMAND_QOS,
            event_callbacks=QUIET_SUB, raw=True)
        try:
            self.gate = StartGate(self, cfg.start_when, {
                'joint_states': self.pub_joints, 'motor_states': self.pub_motors,
                'odom': self.pub_odom, '/clock': self.pub_clock,
                'ground_truth/contacts': self.pub_contacts})
        except ParameterError:
            self.destroy_node()
            raise
        if cfg.lockstep:
            # Watchdog only: stepping happens in _on_command.  Checks wall time since the
            # last publish, so a late timer never causes an early re-publish.
            self._timer = self.create_timer(min(cfg.command_timeout, 0.01) / 2,
                                            self._on_watchdog)
        else:
            self._timer = None
        # free-running: the driver thread (started at the end of __init__); the lock orders
        # its steps with the command callback of the executor thread
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._driver = None
        # Stamped with wall time as every node's (diagnostics.py); the simulated time of the
        # current state is the value sim_time.
        self.diagnostics = DiagnosticsPublisher(self, self._status, cfg.diagnostics_period,
                                                hardware_id=cfg.robot)
        self._last_publish_wall = time.monotonic()
        if self.gate.poll():
            self._publish_state()
        if not cfg.lockstep:
            self._driver = threading.Thread(target=self._drive, name='sim_bridge_driver',
                                            daemon=True)
            self._driver.start()
        self.get_logger().info(
            f'{cfg.robot} bridge up: lockstep={cfg.lockstep}, dt={cfg.control_period} s, '
            f'substeps={self.sim.substeps}, joints={list(self.names)}')

    def _setup_command_limits(self, cfg: BridgeConfig) -> None:
        """The controller's box and rate limit per motor (``control_config``), the source
        check's cache and the command watchdog's clock.
        """
        from modal_jump.core.control import load_control_config
        from modal_jump.core.control.limits import MotorLimits
        from modal_jump.nodes.robot_setup import control_file
        with parameter_errors('control_config'):
            lim = load_control_config(control_file(cfg.robot, cfg.control_config)).limits
        idx = [0 if n.endswith('_thigh') else 1 for n in self.names]
        self.command_limits = MotorLimits(lim.lower[idx], lim.upper[idx], lim.max_rate[idx],
                                          lim.safe_posture[idx])
        self._source_cache = (None, ())      # (publisher count, foreign node names)
        self._last_valid_wall = time.monotonic()
        self._watchdog_holding = False

    def _foreign_sources(self) -> tuple:
        """Node names other than ``command_source`` publishing ``motor_commands`` (the graph
        is queried again only when the number of publishers changed).
        """
        topic = self.sub_cmd.topic_name     # resolved: namespace and remaps applied
        n = self.count_publishers(topic)
        if n != self._source_cache[0]:
            names = [i.node_name for i in self.get_publishers_info_by_topic(topic)]
            self._source_cache = (n, tuple(sorted({x for x in names
                                                   if x != self.config.command_source})))
        return self._source_cache[1]

    def _limited(self, theta: np.ndarray, stamp: int) -> np.ndarray:
        """``theta`` inside the controller's box and within its rate limit of the command in
        force (the measured motor position before the first one), over the stamp interval;
        a margin of 1e-9 relative keeps the controller's own limited commands unchanged.
        """
        if self._last_cmd_ns < 0:
            prev, dt = self._state.theta, 0.0
        else:
            prev = self.sim.state.theta_des
            dt = max(stamp - self._last_cmd_ns, 0) * 1e-9 * (1.0 + 1e-9)
        out, _ = self.command_limits.apply(theta, prev, dt)
        if not np.array_equal(out, theta):
            self.counters['commands_limited'] += 1
        return out

    def _on_config(self, new: BridgeConfig) -> None:
        """An accepted runtime change (``command_timeout``, lockstep only; the others are
        read-only): the re-publish check runs at half the timeout (at most 5 ms).
        """
        self.config = new
        if self._timer is not None:
            self._timer.timer_period_ns = int(round(min(new.command_timeout, 0.01) / 2 * 1e9))

    # -- state out -------------------------------------------------------------------
    def _prealloc_messages(self) -> None:
        # The state messages go out pre-encoded (modal_jump.nodes.wire): at 1 kHz rclpy's
        # message conversion costs more than the physics step.
        self._enc_state = JointStateEncoder(self.layout.names)
        self._enc_joints = JointStateEncoder(self.names)
        self._enc_odom = OdometryEncoder('odom', 'trunk')
        self._enc_contacts = ContactStateEncoder(self.sim.foot_names)

    @property
    def stamp_ns(self) -> int:
        """Stamp of the current state, ``k dt`` [ns] (sim time)."""
        return self._state.k * self._dt_ns

    def _publish_state(self) -> None:
        s = self._state
        stamp_ns = self.stamp_ns
        last = self._last_clock_ns
        if last is None or stamp_ns - last >= self._clock_ns or stamp_ns < last:
            self._last_clock_ns = stamp_ns
            self.pub_clock.publish(encode_time(stamp_ns))
        pose, twist = s.base_pose.tolist(), s.base_twist.tolist()
        self.pub_joints.publish(self._enc_state.encode(stamp_ns, *self.layout.message_fields(
            s.q.tolist(), s.dq.tolist(), s.tau.tolist(), s.theta.tolist(), s.dtheta.tolist(),
            pose, twist)))
        self._last_publish_wall = time.monotonic()
        every = self._tools_every
        if every and s.k % every == 0:
            self._publish_tools(s, stamp_ns, pose, twist)

    def _publish_tools(self, s: SimState, stamp_ns: int, pose: list, twist: list) -> None:
        """``/motor_states``, ``/odom``, contacts: for tools, off the control path."""
        self.pub_motors.publish(self._enc_joints.encode(stamp_ns, s.theta.tolist(),
                                                        s.dtheta.tolist()))
        quat, v_body = planar_odometry(pose, twist)
        self.pub_odom.publish(self._enc_odom.encode(
            stamp_ns, (pose[0], 0.0, pose[1]), quat, v_body, (0.0, twist[2], 0.0)))
        if self.pub_contacts.get_subscription_count():   # validation only; ~10 µs a publish
            self.pub_contacts.publish(self._enc_contacts.encode(
                stamp_ns, s.foot_contact.tolist(), s.normal_force.tolist()))

    # -- commands in -----------------------------------------------------------------
    def _reject(self, reason: str, message: str, expected: bool = False) -> None:
        self.counters['commands_rejected'] += 1
        self.rejections[reason] = self.rejections.get(reason, 0) + 1
        if expected:     # a second answer to a re-published state: counted, not an error
            self.counters['duplicate_answers'] += 1
            self.get_logger().debug(f'rejected motor command: {message}')
            return
        self.last_error = message
        # throttled here: rclpy's throttled call inspects the caller's frame (~80 µs) even
        # when it logs nothing, too much per message of a flood
        now = time.monotonic()
        if now >= self._log_after:
            self._log_after = now + 1.0
            self.get_logger().error(f'rejected motor command: {message}')

    def _on_command(self, msg: JointState | bytes) -> None:
        """A motor command: the message, or its CDR bytes (the subscription is raw)."""
        if self.failed:
            return
        try:
            if isinstance(msg, bytes):
                if len(msg) > self._max_command_bytes:
                    raise CommandError('oversized', f'motor command: {len(msg)} bytes, more than '
                                       f'the {self._max_command_bytes} of these motors')
                try:
                    f = decode_joint_state(msg)
                except WireError as exc:
                    raise CommandError('malformed', f'motor command: {exc}') from None
                stamp, names, pos, vel, eff = f.stamp_ns, f.name, f.position, f.velocity, \
                    f.effort
            else:
                stamp = stamp_to_ns(msg.header.stamp)
                names, pos, vel, eff = msg.name, msg.position, msg.velocity, msg.effort
            theta = parse_motor_command(names, pos, vel, eff, self.names)
            if self.config.command_source:
                foreign = self._foreign_sources()
                if foreign:
                    raise CommandError('foreign_source', f'motor command while {list(foreign)} '
                                       f'publish besides {self.config.command_source!r}')
        except CommandError as exc:
            self._reject(exc.reason, str(exc))
            return
        now = self.stamp_ns
        if stamp > now:
            self._reject('future_stamp', f'motor command: stamp {stamp} ns is ahead of the '
                                         f'simulation ({now} ns)')
            return
        if self.config.lockstep:
            if stamp != now:
                self._reject('stale_stamp', f'motor command: stamp {stamp} ns does not answer '
                                            f'the current state ({now} ns)',
                             expected=stamp == self._last_cmd_ns)
                return
        elif stamp <= self._last_cmd_ns:
            self._reject('stale_stamp', f'motor command: stamp {stamp} ns not newer than the '
                                        f'last accepted one ({self._last_cmd_ns} ns)')
            return
        if self.config.lockstep:
            self._apply(theta, stamp)
            self._advance()
            return
        with self._lock:
            if stamp <= self._last_cmd_ns:      # a newer one got in meanwhile
                return
            self._apply(theta, stamp)
            self.counters['commands_on_time' if stamp == self.stamp_ns
                          else 'late_commands'] += 1

    def _apply(self, theta: np.ndarray, stamp: int) -> None:
        if self.config.control_limits:
            theta = self._limited(theta, stamp)
        self._last_valid_wall = time.monotonic()
        self._watchdog_holding = False
        clamped_before = self.sim.stats.clamped
        if not self.sim.accept_command(theta):     # validated above; cannot normally fail
            self._reject('invalid', self.sim.stats.last_error)
            return
        self.counters['commands_accepted'] += 1
        if self.sim.stats.clamped != clamped_before:
            self.counters['commands_clamped'] += 1
        self._last_cmd_ns = stamp

    def _advance(self) -> None:
        try:
            self._state = self.sim.step(None)
        except SimulationError as exc:
            self.failed = str(exc)
            self.get_logger().fatal(f'simulation stopped: {exc}')
            self.diagnostics.publish()
            return
        self.counters['steps'] += 1
        self._publish_state()

    def _on_watchdog(self) -> None:
        if self.failed:
            return
        if not self.gate.is_open:
            if self.gate.poll():
                self._publish_state()       # state 0
            return
        if time.monotonic() - self._last_publish_wall >= self.config.command_timeout:
            self.counters['republished'] += 1
            self._publish_state()

    def _drive(self) -> None:
        """Free-running driver thread: one step at each instant ``t0 + k period``."""
        period = self.config.control_period
        next_t = time.monotonic()
        while not self._stop.is_set() and not self.failed:
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
            elif -delay >= period:              # late by whole periods: those are lost
                lost = int(-delay // period)
                self.counters['missed_cycles'] += lost
                next_t += lost * period
            if self._stop.is_set():
                return
            try:
                with self._lock:
                    self._on_free_running_tick()
            except Exception as exc:           # context shut down under us: stop driving
                if self._stop.is_set() or not self.context.ok():
                    return
                self.failed = f'driver thread: {type(exc).__name__}: {exc}'
                self.get_logger().fatal(f'simulation stopped: {self.failed}')
                return

    def _on_free_running_tick(self) -> None:
        if self.failed or not self.gate.poll():
            return
        if self._last_cmd_ns != self.stamp_ns and self._state.k > 0:
            self.counters['held_commands'] += 1     # no answer in time: previous command holds
            if time.monotonic() - self._last_valid_wall > self.config.command_watchdog:
                self._watchdog_hold()
        self._advance()

    def _watchdog_hold(self) -> None:
        """Free-running, no valid command for ``command_watchdog``: the motors move to the
        controller's safe posture at its rate limit (one control period per tick).
        """
        if not self._watchdog_holding:
            self._watchdog_holding = True
            self.counters['watchdog_trips'] += 1
            self.get_logger().error(f'no valid motor command for {self.config.command_watchdog}'
                                    ' s: motors go to the safe posture')
        self.counters['watchdog_ticks'] += 1
        lim = self.command_limits
        theta, _ = lim.apply(lim.safe_posture, self.sim.state.theta_des,
                             self.config.control_period)
        self.sim.accept_command(theta)

    # -- diagnostics -----------------------------------------------------------------
    def _status(self) -> tuple:
        """``(level, message, values)`` of :class:`DiagnosticsPublisher`: rates since the last
        status, counters, rejections per reason, the last error.
        """
        now = time.monotonic()
        wall = max(now - self._wall_start, 1e-9)
        last_wall, last_steps, last_rejected = self._diag_last
        period = max(now - last_wall, 1e-9)
        unexpected = self.counters['commands_rejected'] - self.counters['duplicate_answers']
        new_rejections = unexpected - last_rejected
        self._diag_last = (now, self.counters['steps'], unexpected)
        if self.failed:
            level, message = DiagnosticsPublisher.ERROR, self.failed
        elif new_rejections:
            level = DiagnosticsPublisher.WARN
            message = f'{new_rejections} motor commands rejected: {self.last_error}'
        else:
            level, message = DiagnosticsPublisher.OK, 'running'
        values = {'sim_time': f'{self._state.t:.6f}',
                  'real_time_factor': f'{self._state.t / wall:.3f}',
                  'step_rate_hz': f'{(self.counters["steps"] - last_steps) / period:.1f}',
                  'waiting_for_command_s': f'{now - self._last_publish_wall:.3f}',
                  'lockstep': str(self.config.lockstep), 'substeps': str(self.sim.substeps),
                  **self.counters,
                  **{f'rejected.{k}': v for k, v in sorted(self.rejections.items())},
                  'last_error': self.last_error}
        return level, message, values

    def destroy_node(self):
        stop, driver = getattr(self, '_stop', None), getattr(self, '_driver', None)
        if stop is not None:
            stop.set()
        if driver is not None:
            driver.join(timeout=5.0)
        if getattr(self, 'sim', None) is not None:
            self.sim.close()
            self.sim = None
        return super().destroy_node()


def main(args=None) -> int:
    """Entry point of ``ros2 run modal_jump sim_bridge_node``.

    Returns
    -------
    int
        0 after SIGINT/SIGTERM, 1 when the simulation stopped on an error, 2 on an invalid
        start-up parameter (named on stderr with its allowed range).
    """
    return run_node(SimBridgeNode, args, exit_status=lambda node: 1 if node.failed else 0)


if __name__ == '__main__':
    sys.exit(main())
