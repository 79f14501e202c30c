"""``stance_control_node``: state machine, stance law (001 eq. 22), push-off (eq. 23), flight
posture; the single publisher of the motor commands.

Inputs (validated by name, :class:`~modal_jump.nodes.inputs.RobotStateReader`):
``/joint_states``, one message per control step with the links (q, qdot, tau), the motors
(theta, ``<joint>_motor``) and the trunk (planar base joints), and ``/touchdown_target``
(latest ``q_TD`` per leg, from the mode-matching node).

Input validation beyond the form of a message: a state stamped more than ``max_stamp_step``
after the last accepted one is rejected (``rejected.stamp_ahead``), a source whose time jumped
or restarted is re-synced to after ``resync_count`` consistent states
and ``resync_quiet`` of wall time without an accepted one
(:class:`~modal_jump.nodes.inputs.StampWindow`; back in time = a restarted bridge: the
controller starts afresh); a touchdown target with a non-finite value or a ``q_TD`` outside
the controller's motor box (``limits`` of the control config) is rejected
(``rejected_target.<reason>``).  Every published command is within ``limits.max_rate`` of
the previous published one, holds included; the first one (start, restarted source) equals
the measured motor position.

Each state (stamp t_k) is answered by one controller step and one ``motor_commands`` with
``header.stamp = t_k`` (and the same values on the private ``~/commands``).  A state that
was answered already (the lockstep bridge re-publishes it if our command got lost) is answered
again with the same command, without stepping.

Stale input: if no valid state has arrived for ``stale_timeout`` of wall time (steady clock:
a stalled bridge stops simulated time too) since the last state or the last answer, the
node publishes ``safe_hold``, answers states with the hold command (last command, or the
configured safe posture) and publishes ``resume`` when states come again.  "Stale" means the
bridge owes the next state: while the node itself withholds its answer (the start gate, a
touchdown target awaited) the loop waits for the node, and the watchdog does not trip.  In
lockstep a lost command makes the bridge re-publish after its ``command_timeout`` (0.1 s),
so ``stale_timeout`` in ``config/nodes.yaml`` is longer than that.

Phase events go to ``/phase_events`` with the leg name in ``PhaseEvent.leg`` ('' for the
whole-robot events ``safe_hold`` and ``resume``).

Deterministic targets (``target_timeout`` > 0, set in ``config/nodes.yaml``): the touchdown
target of hop h is computed by the mode-matching node from the state of the takeoff step.
After publishing a ``takeoff`` event with a new hop index (the same rule the mode-matching
node uses to plan) the node does not answer the next state until the ``/touchdown_target``
with the takeoff's stamp has arrived; likewise the first state waits for the drop plan.  In
lockstep the bridge waits with it, so every run applies the target at the same step.  If the
target does not come within ``target_timeout`` seconds of wall time the node continues with
the previous target and counts ``target_timeouts`` (error logged).  The first (drop) target
is waited for up to ``drop_plan_timeout`` (10 s): the mode-matching node may still be in DDS
discovery.
"""
from __future__ import annotations

import collections
import math
import time
from dataclasses import dataclass

import numpy as np
from modal_jump_msgs.msg import PhaseEvent, TouchdownTarget
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from modal_jump.core.control import Phase, TouchdownPlan
from modal_jump.core.control.limits import MotorLimits
from modal_jump.core.leg_state import leg_measurements
from modal_jump.nodes.diagnostics import DiagnosticsPublisher
from modal_jump.nodes.inputs import RobotStateReader, SourcePin, graph_publishers
from modal_jump.nodes.params import (
    STAMP_WINDOW_PARAMS, Param, declare_config, parameter_errors)
from modal_jump.nodes.qos import (
    COMMAND_PUB_QOS, CONTROL_STATE_SUB_QOS, LATCHED_QOS, PHASE_EVENTS_QOS, QUIET_PUB, QUIET_SUB)
from modal_jump.nodes.stamps import ns_to_stamp, stamp_to_ns
from modal_jump.nodes.startup import StartGate, run_node
from modal_jump.nodes.watchdog import StaleWatchdog
from modal_jump.nodes.wire import Float64ArrayEncoder, JointStateEncoder
from modal_jump.nodes.robot_setup import RobotControl, TakeoffPlanRule, load_setup


class _RaibertControl:
    """``RobotControl``'s interface over Raibert's controller (``controller: raibert``): one
    ``RaibertController`` per leg, the pronk coordination of ``RaibertQuadrupedController``
    for fore/hind; touchdown targets and the forward-gait ramp do not apply.
    """

    def __init__(self, setup, path: str):
        from modal_jump.core.control.raibert import RaibertController, load_raibert_config
        from modal_jump.core.control.raibert_quadruped import RaibertQuadrupedController
        from modal_jump.core.package_data import config_path
        quad = set(setup.legs) == {'fore', 'hind'}
        cfg = load_raibert_config(path or config_path(
            'raibert_quadruped_control.yaml' if quad else 'raibert_control.yaml'))
        self.legs = setup.legs
        self.leg_controllers = {leg: RaibertController(setup.models[leg], cfg)
                                for leg in setup.legs}
        self._multi = (RaibertQuadrupedController(self.leg_controllers,
                                                  abs(float(setup.hip_offsets['fore'])))
                       if quad else None)

    def step(self, t: float, meas: dict) -> dict:
        if self._multi is not None:
            return self._multi.step(t, meas)
        return {leg: self.leg_controllers[leg].step(t, meas[leg]) for leg in self.legs}

    def set_touchdown_target(self, leg: str, plan) -> None:
        """Raibert places its feet from the measured speed: the target is not used."""

    def event_modal_force(self, leg: str, ev, meas) -> float:
        """0: Raibert's stance has no modal force (its phase guard is the leg-extension
        rate, which the event carries in ``modal_force``).
        """
        return 0.0

    #: the ground normal force estimate at the event's sample, as for the modal controller
    #: (the same ``ContactEstimator`` in each leg controller)
    event_normal_force = RobotControl.event_normal_force

    def advance_ramp(self) -> None:
        """No forward-gait ramp."""

    def phases(self) -> dict:
        return {leg: c.phase for leg, c in self.leg_controllers.items()}


def _robot_control(setup, c):
    """The per-leg controllers of parameter ``controller`` (``c`` the node's config)."""
    if c.controller == 'raibert':
        return _RaibertControl(setup, c.raibert_config)
    return RobotControl(setup, c.coordination)


class _TargetError(ValueError):
    """A rejected ``/touchdown_target`` with its counted reason."""

    def __init__(self, reason: str, detail: str):
        super().__init__(detail)
        self.reason = reason


def _optional_value(values, name: str, bound: float):
    """The value of an optional ``float64[<=1]`` field of ``/touchdown_target`` [rad]: None
    when empty; finite and within ``[-bound, bound]``, else :class:`_TargetError`.
    """
    values = list(values)
    if len(values) > 1:
        raise ValueError(f'{name}: at most one value (got {len(values)})')
    if not values:
        return None
    x = float(values[0])
    if not math.isfinite(x):
        raise _TargetError('non_finite', f'non-finite {name}')
    if abs(x) > bound:
        raise _TargetError('range', f'{name} {x} outside [-{bound}, {bound}] rad')
    return x


@dataclass(frozen=True)
class StanceControlConfig:
    robot: str
    robot_config: str
    control_config: str
    stale_timeout: float        # [s] wall (steady clock)
    watchdog_period: float      # [s]
    max_abs_position: float     # [rad]
    max_abs_velocity: float     # [rad/s]
    max_abs_effort: float       # [Nm]
    max_abs_trunk_speed: float  # [m/s]
    max_stamp_step: float       # [s] stamp window after the last accepted state
    resync_count: int           # consistent out-of-window states that re-sync
    resync_quiet: float         # [s] wall without an accepted state before a re-sync
    diagnostics_period: float   # [s]
    target_timeout: float       # [s] wall; 0 = never wait for the touchdown target
    drop_plan_timeout: float    # [s] wall: the wait for the first (drop) target
    coordination: str           # 'quadruped' (QuadrupedController) | 'independent'
    start_when: str             # '/topic:N,...' subscribers before the first answer
    start_delay: float          # [s] wall, after start_when is met, before the first answer
    controller: str             # 'modal' (LegController) | 'raibert' (RaibertController)
    raibert_config: str         # Raibert gains YAML ('' = the packaged one of the robot)


PARAMS = (
    Param('robot', 'quadruped', 'robot model', choices=('quadruped', 'hopper'), read_only=True),
    Param('robot_config', '', 'robot parameter YAML (empty: config/robot_<robot>.yaml)',
          read_only=True),
    Param('control_config', '', 'controller YAML (a path, or the name of a packaged file; '
          'empty: config/<robot>_control.yaml, else config/hopper_control.yaml)', read_only=True),
    Param('stale_timeout', 0.02, 'no state for this wall time since the last state or answer '
          'triggers the safe hold [s] (steady clock)', low=1e-3, high=10.0),
    Param('watchdog_period', 0.005, 'period of the stale-input check [s]', low=1e-4, high=1.0,
          read_only=True),
    Param('max_abs_position', 2 * math.pi, 'joint/motor positions beyond this are rejected '
          '[rad]', low=0.1, high=100.0, read_only=True),
    Param('max_abs_velocity', 500.0, 'joint/motor velocities beyond this are rejected [rad/s]',
          low=1.0, high=1e5, read_only=True),
    Param('max_abs_effort', 500.0, 'spring torques beyond this are rejected [Nm]', low=1e-3,
          high=1e6, read_only=True),
    Param('max_abs_trunk_speed', 50.0, 'trunk speeds beyond this are rejected [m/s]',
          low=0.1, high=1e3, read_only=True),
    Param('diagnostics_period', 1.0, 'period of /diagnostics [s]', low=0.05, high=60.0,
          read_only=True),
    Param('target_timeout', 0.0, 'after a takeoff (and before the first step) wait up to this '
          'wall time for the touchdown target of the hop before answering the next state '
          '[s]; 0 = do not wait (deterministic lockstep needs > 0)', low=0.0, high=60.0),
    Param('drop_plan_timeout', 10.0, 'with target_timeout > 0: wait up to this wall time for '
          'the first (drop) touchdown target before answering the first state [s] (longer '
          'than target_timeout: the mode-matching node may still be in DDS discovery, which '
          'takes a discovery period of a few seconds when start-up announcements are missed)',
          low=0.0, high=600.0, read_only=True),
    Param('coordination', 'quadruped', "two legs: 'quadruped' = QuadrupedController (001 "
          "V-E, pitch + tension), 'independent' = one LegController per leg",
          choices=('quadruped', 'independent'), read_only=True),
    Param('start_when', '', "before answering the first state, wait until each listed own "
          "publisher has this many subscriptions, e.g. '/phase_events:3,/motor_commands:2' "
          '(DDS discovery must not decide which messages a late node misses); empty: no wait',
          read_only=True),
    *STAMP_WINDOW_PARAMS,
    Param('start_delay', 0.0, 'after start_when is met, wait this wall time more before '
          'answering the first state [s]: a subscription matched on the publisher side may '
          'not be matched on the reader side yet; the lockstep bridge re-publishes state 0 '
          'meanwhile, so every node gets it', low=0.0, high=10.0, read_only=True),
    Param('controller', 'modal', "per-leg controller: 'modal' = LegController (001), "
          "'raibert' = RaibertController (Raibert 1986; plans its own foot placement, "
          'touchdown_target is ignored)', choices=('modal', 'raibert'), read_only=True),
    Param('raibert_config', '', 'Raibert gains YAML (empty: config/raibert_control.yaml, '
          'config/raibert_quadruped_control.yaml for the quadruped)', read_only=True),
)


class StanceControlNode(Node):
    def __init__(self, **kwargs):
        super().__init__('stance_control_node', **kwargs)
        self.config = c = declare_config(self, PARAMS, StanceControlConfig, self._on_config)
        with parameter_errors('robot_config/control_config'):
            self.setup = load_setup(c.robot, c.robot_config, c.control_config)
        with parameter_errors('coordination/control_config/raibert_config',
                              (ValueError, OSError)):
            self.control = _robot_control(self.setup, c)
        names = self.setup.joint_names
        self.reader = RobotStateReader(
            self.setup.layout, max_abs_position=c.max_abs_position,
            max_abs_velocity=c.max_abs_velocity, max_abs_effort=c.max_abs_effort,
            max_abs_trunk_speed=c.max_abs_trunk_speed, logger=self.get_logger(),
            label=self.resolve_topic_name('joint_states'), max_stamp_step=c.max_stamp_step,
            resync_count=c.resync_count, resync_quiet=c.resync_quiet,
            on_resync=self._on_resync,
            source=SourcePin(graph_publishers(self, 'joint_states')))
        self.watchdog = StaleWatchdog(c.stale_timeout)
        limits = self.setup.control.limits
        n_legs = len(self.setup.legs)
        # The per-leg limits of the core, tiled over the legs (joint order of `names`).
        self._lower = np.tile(limits.lower, n_legs)
        self._upper = np.tile(limits.upper, n_legs)
        self._hold = np.tile(limits.safe_posture, n_legs)
        # The rate limit over everything published (holds, restarts included): the core
        # limits its own output; this one starts from the measured motor position.
        self._limits = MotorLimits(self._lower, self._upper, np.tile(limits.max_rate, n_legs),
                                   self._hold)
        self._last_cmd_ns = None     # stamp of the last published command
        self._state = None           # the latest valid RobotState
        self._answered_ns = None
        self._last_cmd = None        # ndarray, last published theta_des
        self.safe_hold = False
        self.counts = {'commands': 0, 'republished_answers': 0, 'safe_commands': 0,
                       'rejected_targets': 0, 'guard_replaced': 0,
                       'controller_safe': 0, 'stale_trips': 0, 'target_waits': 0,
                       'target_timeouts': 0, 'source_resyncs': 0, 'source_restarts': 0,
                       'rate_limited': 0}
        self._plans = {}             # latest accepted touchdown target per leg
        self.target_rejections = collections.Counter()   # /touchdown_target, by reason
        # Awaited touchdown target: None, or [stamp_ns of the takeoff (None = any target,
        # the drop plan), wall deadline (set at the first state that has to wait), hop].
        self._await = [None, None, None] if c.target_timeout > 0 else None
        self.plan_rule = TakeoffPlanRule.for_setup(self.setup)
        self._now_ns = time.monotonic_ns     # the watchdog's clock: wall (steady) time

        # 1 kHz endpoints without rclpy's default QoS-event handlers (qos.QUIET_*).
        self.pub_cmd = self.create_publisher(JointState, 'motor_commands', COMMAND_PUB_QOS,
                                             event_callbacks=QUIET_PUB)
        self.pub_array = self.create_publisher(Float64MultiArray, '~/commands',
                                               COMMAND_PUB_QOS, event_callbacks=QUIET_PUB)
        self.pub_events = self.create_publisher(PhaseEvent, 'phase_events', PHASE_EVENTS_QOS)
        # The 1 kHz state stream arrives as CDR bytes (raw): modal_jump.nodes.wire decodes it
        # in a fraction of rclpy's message conversion (the callback accepts messages too).
        self.create_subscription(JointState, 'joint_states', self.on_state, CONTROL_STATE_SUB_QOS,
                                 event_callbacks=QUIET_SUB, raw=True)
        self.create_subscription(TouchdownTarget, 'touchdown_target', self.on_target,
                                 LATCHED_QOS)
        self.gate = StartGate(self, c.start_when, {
            'motor_commands': self.pub_cmd, '~/commands': self.pub_array,
            'phase_events': self.pub_events}, delay=c.start_delay)
        # /motor_commands (JointState, positions only) and ~/commands
        # (Float64MultiArray, one dimension 'joints') pre-encoded: modal_jump.nodes.wire
        self._cmd_encoder = JointStateEncoder(names)
        self._array_encoder = Float64ArrayEncoder('joints', len(names))
        self.watchdog_timer = self.create_timer(c.watchdog_period, self.check_stale,
                                                clock=Clock(clock_type=ClockType.STEADY_TIME))
        # Wall (steady) timer: the awaited-target deadline must pass even while sim time
        # stands still (lockstep: the bridge waits for us).
        self.target_timer = self.create_timer(0.01, self._check_target_wait,
                                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.diagnostics = DiagnosticsPublisher(self, self._status, c.diagnostics_period)

    def _on_config(self, c: StanceControlConfig) -> None:
        self.config = c
        self.watchdog.timeout_ns = int(round(c.stale_timeout * 1e9))

    # ------------------------------------------------------------------ inputs
    def on_state(self, msg: JointState | bytes) -> None:
        """One robot state (message or CDR bytes): validated, then answered."""
        s = self.reader.read(msg)
        if s is not None:
            self._state = s
            self._fed()
            self._maybe_step()

    def _on_resync(self, previous_ns: int, new_ns: int) -> None:
        """The state source's time jumped (reader re-synced).  Back in time: the source
        restarted (a new bridge), so the controller starts afresh (with the latest touchdown
        targets) and the rate limit from the measured motor position.
        """
        self.counts['source_resyncs'] += 1
        if new_ns >= previous_ns:
            return
        self.counts['source_restarts'] += 1
        self.get_logger().warn(f'/joint_states time went back from {previous_ns} ns to '
                               f'{new_ns} ns: source restarted, controller reset')
        self.control = _robot_control(self.setup, self.config)
        for leg, plan in self._plans.items():
            self.control.set_touchdown_target(leg, plan)
        self.plan_rule = TakeoffPlanRule.for_setup(self.setup)
        self._answered_ns = None
        self._last_cmd = self._last_cmd_ns = None

    def on_target(self, msg: TouchdownTarget) -> None:
        try:
            names = list(msg.joint_names)
            pos = np.asarray(msg.joint_positions, dtype=float)
            if len(names) != len(pos) or len(set(names)) != len(names):
                raise ValueError('joint_names and joint_positions differ in length or repeat')
            if not np.all(np.isfinite(pos)):
                raise _TargetError('non_finite', 'non-finite joint position')
            angles = (msg.touchdown_velocity_angle, msg.takeoff_velocity_angle,
                      msg.angle_of_attack, msg.mode_angle)
            if not all(map(math.isfinite, angles)):
                raise _TargetError('non_finite', 'non-finite angle')
            alpha_des = _optional_value(msg.takeoff_angle_des, 'takeoff_angle_des', math.pi / 2)
            theta_hat = _optional_value(msg.push_off_amplitude, 'push_off_amplitude',
                                        self.setup.control.foot_placement.theta_hat_max)
            index = {n: i for i, n in enumerate(names)}
            plans = {}
            limits = self.setup.control.limits
            for leg in self.setup.legs:
                keys = (f'{leg}_thigh', f'{leg}_pulley')
                if not all(k in index for k in keys):
                    raise ValueError(f'missing joints of leg {leg!r}')
                q_td = np.array([pos[index[k]] for k in keys])
                # flight drives the motors to q_TD: outside the controller's box it would
                # pin the commands at the limits
                if np.any(q_td < limits.lower) or np.any(q_td > limits.upper):
                    raise _TargetError('range', f'leg {leg!r}: q_td {q_td.tolist()} outside '
                                       f'[{limits.lower.tolist()}, {limits.upper.tolist()}] rad')
                plans[leg] = TouchdownPlan(
                    hop_index=int(msg.hop_index), q_td=q_td,
                    alpha_td=float(msg.touchdown_velocity_angle),
                    alpha_to=float(msg.takeoff_velocity_angle), beta=float(msg.angle_of_attack),
                    y=float(msg.mode_angle), iterations=int(msg.iterations),
                    residual=float(msg.residual), converged=bool(msg.converged),
                    t=stamp_to_ns(msg.header.stamp) * 1e-9, theta_hat=theta_hat,
                    alpha_des=alpha_des)
            for leg, plan in plans.items():
                self.control.set_touchdown_target(leg, plan)
            self._plans = plans
        except (ValueError, TypeError, AttributeError) as exc:
            self.counts['rejected_targets'] += 1
            self.target_rejections[getattr(exc, 'reason', 'malformed')] += 1
            self.get_logger().error(f'/touchdown_target: rejected message: {exc}',
                                    throttle_duration_sec=1.0)
            return
        w = self._await
        if (w is not None and w[0] is not None and stamp_to_ns(msg.header.stamp) == w[0]
                and int(msg.hop_index) == w[2]):
            self._await = None
            self._maybe_step(new_input=False)   # answer the state that waited for it
        elif w is not None and w[0] is None:
            self._await = None          # the drop plan (any first target)
            self._maybe_step(new_input=False)

    def _check_target_wait(self) -> None:
        w = self._await
        if not self.gate.is_open or (w is not None and w[1] is not None
                                     and time.monotonic() >= w[1]):
            self._maybe_step(new_input=False)

    # ------------------------------------------------------------------ watchdog
    def _fed(self) -> None:
        self.watchdog.feed(self._now_ns())
        if self.safe_hold and not self.watchdog.stale:
            self.safe_hold = False
            self.get_logger().info('input fresh again: resuming control')
            self._publish_event('resume', self._latest_stamp_ns())

    def check_stale(self) -> None:
        now = self._now_ns()
        st = self._state
        if (st is not None and not self.watchdog.stale
                and (self._answered_ns is None or st.stamp_ns > self._answered_ns)):
            self.watchdog.feed(now)     # the loop waits for our answer, not for input
            return
        if self.watchdog.check(now) == 'stale' and not self.safe_hold:
            self.safe_hold = True
            self.counts['stale_trips'] += 1
            self.get_logger().warn(f'stale input (/joint_states) for more than '
                                   f'{self.config.stale_timeout} s: motors hold')
            stamp = self._latest_stamp_ns()
            self._publish_event('safe_hold', stamp)
            self._publish_command(self._hold_command(), stamp)

    def _latest_stamp_ns(self) -> int:
        return self._state.stamp_ns if self._state is not None else 0

    def _hold_command(self) -> np.ndarray:
        return self._last_cmd if self._last_cmd is not None else self._hold

    # ------------------------------------------------------------------ control step
    def _maybe_step(self, new_input: bool = True) -> None:
        """Step on a complete state.  ``new_input`` False (target arrived, timers): only a
        state still waiting is answered, an answered one is not re-answered.
        """
        st = self._state
        if st is None:
            return
        t_ns = st.stamp_ns
        if self._answered_ns is not None and t_ns <= self._answered_ns:
            if (new_input and t_ns == self._answered_ns and self._last_cmd is not None):
                self.counts['republished_answers'] += 1
                self._publish_command(self._last_cmd, t_ns)
            return
        if not self.gate.poll():
            return                      # retried by the steady timer
        if self._await is not None and not self.safe_hold:
            w = self._await
            if w[1] is None:
                wait = (self.config.target_timeout if w[0] is not None
                        else max(self.config.target_timeout, self.config.drop_plan_timeout))
                w[1] = time.monotonic() + wait
                self.counts['target_waits'] += 1
            if time.monotonic() < w[1]:
                return                  # answered when the target arrives (on_target)
            self._await = None
            self.counts['target_timeouts'] += 1
            self.get_logger().error(
                f'no touchdown target for the takeoff at {w[0]} ns in time: continuing with '
                'the previous target' if w[0] is not None else
                'no drop target (mode_matching_node) in time: starting without one',
                throttle_duration_sec=1.0)
        if self.safe_hold:
            self.counts['safe_commands'] += 1
            theta = self._hold_command()
        else:
            meas = leg_measurements(t_ns * 1e-9, self.setup.legs, st.q, st.dq, st.theta,
                                    st.tau, st.pose, st.twist, self.setup.hip_offsets,
                                    self.setup.foot_radius)
            cmds = self.control.step(t_ns * 1e-9, meas)
            theta = np.concatenate([cmds[leg].theta_des for leg in self.setup.legs])
            for leg in self.setup.legs:
                cmd = cmds[leg]
                if cmd.safe:
                    self.counts['controller_safe'] += 1
                for ev in cmd.events:
                    self._publish_event(ev.event, t_ns, leg, ev, meas[leg])
                    if self.plan_rule.feed(leg, ev.event, int(ev.phase),
                                           int(ev.hop_index)) is not None:
                        # The mode-matching node plans on exactly these events (same rule)
                        # and ramps its takeoff-angle target by the same count.
                        if self.plan_rule.common:
                            self.control.advance_ramp()
                        if self.config.target_timeout > 0:
                            self._await = [t_ns, None, int(ev.hop_index)]
        self._answered_ns = t_ns
        self._publish_command(theta, t_ns)
        if not self.safe_hold:
            self.watchdog.feed(self._now_ns())   # the next state is due from now

    def _publish_command(self, theta: np.ndarray, stamp_ns: int) -> None:
        theta = np.asarray(theta, dtype=float)
        # Last line of defence: the core enforces the limits; a violation here is a bug,
        # replaced by the hold command and counted rather than sent to the motors.
        if (theta.shape != self._lower.shape or not np.all(np.isfinite(theta))
                or np.any(theta < self._lower) or np.any(theta > self._upper)):
            self.counts['guard_replaced'] += 1
            theta = self._hold_command()
        theta = self._rate_limited(theta, stamp_ns)
        self._last_cmd, self._last_cmd_ns = theta, stamp_ns
        values = theta.tolist()
        self.pub_cmd.publish(self._cmd_encoder.encode(stamp_ns, values))
        if self.pub_array.get_subscription_count():     # each publish costs ~10 µs
            self.pub_array.publish(self._array_encoder.encode(values))
        self.counts['commands'] += 1

    def _rate_limited(self, theta: np.ndarray, stamp_ns: int) -> np.ndarray:
        """``theta`` within ``max_rate`` of the last published command (stamp interval; the
        same float arithmetic as the core's limiter, so the core's own limited output passes
        unchanged), or, with none published yet (start, restarted source), equal to the
        measured motor position (box-clipped): the first command never jumps.
        """
        if self._last_cmd is not None:
            prev, dt = self._last_cmd, stamp_ns * 1e-9 - self._last_cmd_ns * 1e-9
        elif self._state is not None:
            prev, dt = self._state.theta, 0.0
        else:
            return theta
        out, _ = self._limits.apply(theta, prev, dt)
        if not np.array_equal(out, theta):
            self.counts['rate_limited'] += 1
        return out

    def _publish_event(self, event: str, stamp_ns: int, leg: str = '', ev=None,
                       meas=None) -> None:
        msg = PhaseEvent()
        ns_to_stamp(stamp_ns, msg.header.stamp)
        msg.leg = leg
        if ev is not None:
            msg.hop_index = int(ev.hop_index)
            msg.previous_phase = int(ev.previous)
            msg.phase = int(ev.phase)
            msg.modal_force = float(self.control.event_modal_force(leg, ev, meas))
            # the ground only pushes: the estimate from the spring torques (which ignores the
            # leg's own inertia) dips below 0 around the contact changes (README "The ROS 2 system")
            msg.normal_force_estimate = max(
                0.0, self.control.event_normal_force(leg, ev, meas))
        else:
            phases = self.control.phases()
            first = phases[self.setup.legs[0]]
            msg.previous_phase = msg.phase = int(first)
            msg.hop_index = int(self.control.leg_controllers[self.setup.legs[0]].hop_index)
        msg.event = event
        self.pub_events.publish(msg)

    def _status(self):
        rej = self.reader.rejected + self.counts['rejected_targets']
        values = dict(self.counts)
        values.update({'rejected_joint_states': self.reader.rejected,
                       **{f'rejected.{k}': n for k, n in sorted(self.reader.rejections.items())},
                       'resyncs': self.reader.reader.window.resyncs,
                       'refused_resyncs': self.reader.reader.window.refused_resyncs,
                       **{f'rejected_target.{k}': n
                          for k, n in sorted(self.target_rejections.items())},
                       'safe_hold': self.safe_hold})
        for leg, ph in self.control.phases().items():
            values[f'phase.{leg}'] = Phase(ph).name
        if self.safe_hold:
            return DiagnosticsPublisher.ERROR, 'stale input: motors hold', values
        if rej or self.counts['guard_replaced']:
            return DiagnosticsPublisher.WARN, 'rejecting input', values
        return DiagnosticsPublisher.OK, 'ok', values


def main(args=None) -> None:
    raise SystemExit(run_node(lambda: StanceControlNode(), args))


if __name__ == '__main__':
    main()
