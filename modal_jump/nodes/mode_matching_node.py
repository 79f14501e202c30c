"""``mode_matching_node``: current stance mode per leg, and the touchdown target at each takeoff.

* ``/mode_state`` (one ``ModeState`` per leg, decimated to ``mode_rate`` by stamp): the mode of
  the stance dynamics at the current joint configuration (001 eq. 11-12) nearest the latest
  target direction, via :meth:`FootPlacementPlanner.current_mode`.
* ``/touchdown_target`` (latched): at start-up the drop plan, and at each ``takeoff`` on
  ``/phase_events`` the plan of 001 §V-B for every leg (modal matching eq. 18 + repetitive
  beta law) from the hip velocity at the takeoff stamp.  One plan per hop index.
  Quadruped with ``quadruped.common_plan``: one plan per hop for both legs, when the LAST foot
  has left (:class:`robot_setup.TakeoffPlanRule`, the stance node waits by the same rule),
  from the trunk-centre velocity and the mean hip height at that stamp with one shared beta
  (core :func:`modal_jump.core.control.common_plan.common_plan`, as ``QuadrupedController``),
  with the beta share of the hop-to-hop feedback (``quadruped.feedback_hops``,
  :class:`~modal_jump.core.control.common_plan.HopFeedback` on the trunk state of that stamp;
  its push-off share runs in the stance node's controller).

Takeoff set point (runtime parameters): ``takeoff_set_point`` chooses ``takeoff_angle_des``
or ``forward_speed_des``; a runtime change of the one not chosen is refused with the reason
(set both at once to switch).  Forward-gait ramp (common plan with ``quadruped.ramp_hops``
in the control file): the takeoff-angle target grows from 0 to the control file's
``foot_placement.takeoff_angle_des`` over the first ``ramp_hops`` plans, in step with the
stance node's ``y_des`` ramp, until ``takeoff_angle_des`` is given -- at start-up (``-p``, a
params file) or set at runtime: from then on (the next plan) the parameter is the target and
the ramp of the target is over (the stance node's ``y_des`` ramp goes on).

Input: ``/joint_states``, the robot state (:class:`~modal_jump.nodes.inputs.StateLayout`):
link positions for the modes, the trunk (planar base joints) for the plans.

Determinism: the plan uses the trunk state whose stamp equals the takeoff event's stamp.  The
event (from the stance node) and that state (from the bridge) come from different
publishers, so either may arrive first: an event whose state is not in yet is kept
pending and planned when it arrives (or, if it was lost, from the latest earlier stamp,
counted as ``inexact_plans``).
"""
from __future__ import annotations

import collections
import math
from types import SimpleNamespace
from dataclasses import dataclass

import numpy as np
from modal_jump_msgs.msg import ModeState, PhaseEvent, TouchdownTarget
from rclpy.node import Node
from sensor_msgs.msg import JointState

from modal_jump.core.control import FootPlacementPlanner
from modal_jump.core.control.common_plan import (HopFeedback, beta_offsets, common_plan,
                                                 hop_state, steady_gains)
from modal_jump.core.control.multi_leg import trunk_centre_velocity
from modal_jump.core.leg_state import hip_state
from modal_jump.core.matching import MatchingError
from modal_jump.nodes.diagnostics import DiagnosticsPublisher
from modal_jump.nodes.drain import DrainedSubscriptions
from modal_jump.nodes.inputs import (
    PhaseEventFilter, RobotStateReader, SourcePin, graph_publishers)
from modal_jump.nodes.params import STAMP_WINDOW_PARAMS, Param, declare_config, parameter_errors
from modal_jump.nodes.qos import LATCHED_QOS, MODE_STATE_QOS, PHASE_EVENTS_QOS, STATE_DRAIN_SUB_QOS
from modal_jump.nodes.stamps import ns_to_stamp, stamp_to_ns
from modal_jump.nodes.startup import StartGate, run_node
from modal_jump.nodes.robot_setup import TakeoffPlanRule, load_setup, ramp_fraction, ramp_hops


@dataclass(frozen=True)
class ModeMatchingConfig:
    robot: str
    robot_config: str
    control_config: str
    mode_rate: float              # [Hz] of /mode_state (by message stamps)
    takeoff_angle_des: float      # [rad]
    takeoff_set_point: str        # 'angle' (takeoff_angle_des) or 'speed' (forward_speed_des)
    forward_speed_des: float      # [m/s]
    max_abs_position: float       # [rad]
    max_abs_velocity: float       # [rad/s]
    max_abs_trunk_speed: float    # [m/s]
    diagnostics_period: float     # [s]
    start_when: str               # '/topic:N,...' subscribers before the first output
    drain_period: float           # [s] state streams read in batches (0: per message)
    event_delay: float            # [s] of stamps: modes are computed this much late
    event_source: str             # node name of the /phase_events publisher
    max_stamp_step: float         # [s] stamp window after the last accepted state
    resync_count: int             # consistent out-of-window states that re-sync
    resync_quiet: float           # [s] wall without an accepted state before a re-sync


PARAMS = (
    Param('robot', 'quadruped', 'robot model', choices=('quadruped', 'hopper'), read_only=True),
    Param('robot_config', '', 'robot parameter YAML (empty: config/robot_<robot>.yaml)',
          read_only=True),
    Param('control_config', '', 'controller YAML (foot placement section; a path, or the name '
          'of a packaged file; empty: config/<robot>_control.yaml)', read_only=True),
    Param('mode_rate', 100.0, 'rate of /mode_state by message stamps [Hz]', low=0.1,
          high=1000.0),
    Param('takeoff_angle_des', 0.0, 'desired takeoff velocity angle alpha_v,TO [rad] '
          "(takeoff_set_point 'angle')", low=-1.2, high=1.2),
    Param('takeoff_set_point', 'angle', "what sets the takeoff angle: 'angle' "
          "(takeoff_angle_des) or 'speed' (forward_speed_des: alpha = atan2(V, vz_TO))",
          choices=('angle', 'speed')),
    Param('forward_speed_des', 0.0, "forward speed set point [m/s] (takeoff_set_point "
          "'speed')", low=-10.0, high=10.0),
    Param('max_abs_position', 2 * math.pi, 'joint positions beyond this are rejected [rad]',
          low=0.1, high=100.0, read_only=True),
    Param('max_abs_velocity', 500.0, 'joint velocities beyond this are rejected [rad/s]',
          low=1.0, high=1e5, read_only=True),
    Param('max_abs_trunk_speed', 50.0, 'trunk speeds beyond this are rejected [m/s]',
          low=0.1, high=1e3, read_only=True),
    Param('diagnostics_period', 1.0, 'period of /diagnostics [s]', low=0.05, high=60.0,
          read_only=True),
    Param('start_when', '', "publish the drop plan and the first mode states only once each "
          "listed own publisher has this many subscriptions, e.g. '/mode_state:1,"
          "/touchdown_target:2' (the stance node waits for the drop plan, so the loop starts "
          'when everybody listens); empty: at once', read_only=True),
    Param('drain_period', 0.05, 'the state streams are read in batches at this period [s] '
          '(and before each phase event, so a takeoff plan never waits for it); 0 = one '
          'executor callback per message', low=0.0, high=0.25, read_only=True),
    Param('event_delay', 0.02, 'mode states are computed this much stamp time late, with the '
          'plan valid at their stamp, so a takeoff event arriving after later states still '
          'splits them exactly at its stamp (deterministic /mode_state) [s]', low=0.0,
          high=1.0, read_only=True),
    Param('event_source', 'stance_control_node', 'node name of the one publisher whose '
          '/phase_events are accepted (inputs.PhaseEventFilter)', read_only=True),
    *STAMP_WINDOW_PARAMS,
)


def _unused_set_point(old: ModeMatchingConfig, new: ModeMatchingConfig, names) -> str | None:
    """Reason to refuse a runtime change of the set point ``takeoff_set_point`` does not use."""
    unused = {'angle': 'forward_speed_des', 'speed': 'takeoff_angle_des'}[new.takeoff_set_point]
    if unused in names:
        return (f"{unused}: not used while takeoff_set_point is {new.takeoff_set_point!r} "
                "(set takeoff_set_point with it to switch)")
    return None


class ModeMatchingNode(Node):
    def __init__(self, **kwargs):
        super().__init__('mode_matching_node', **kwargs)
        self.config = c = declare_config(self, PARAMS, ModeMatchingConfig, self._on_config,
                                         _unused_set_point)
        with parameter_errors('robot_config/control_config'):
            self.setup = load_setup(c.robot, c.robot_config, c.control_config)
        s = self.setup
        self.planners = {leg: FootPlacementPlanner(s.models[leg], s.control.foot_placement)
                         for leg in s.legs}
        for p in self.planners.values():
            # the apex law (foot_placement.vz_takeoff_des): its plans carry theta_hat
            p.start_amplitude(s.control.stance.theta_hat)
        # Forward-gait ramp (common plan with quadruped.ramp_hops): the takeoff-angle target
        # grows from 0 to the control file's value over the first ramp_hops common plans, in
        # step with the stance node's y_des ramp (same event count, robot_setup.ramp_fraction),
        # until takeoff_angle_des is given (module notes).  rclpy keeps the start-up
        # overrides in Node._parameter_overrides (no public getter).
        self._angle_given = 'takeoff_angle_des' in getattr(self, '_parameter_overrides', {})
        self._ramp_hops = ramp_hops(s)
        self._ramp_end = float(s.control.foot_placement.takeoff_angle_des)
        self._common_plans = 0        # common plans made so far (ramp)
        self._apply_set_points(c)
        self.add_post_set_parameters_callback(self._on_set_done)
        quad = getattr(s.control, 'quadruped', None)
        self._common_velocity = (bool(getattr(quad, 'common_velocity', False))
                                 and set(s.legs) == {'fore', 'hind'})
        self.plan_rule = TakeoffPlanRule.for_setup(s)
        self._common_beta = None      # common plan: shared beta before the next hop's plan
        # the beta share of the hop-to-hop feedback (its push-off share: the stance node)
        self._hop_feedback = None if quad is None else HopFeedback(quad, 'beta')
        # the common beta law's takeoff guard and proportional term (QuadrupedConfig)
        vz_min = getattr(quad, 'min_takeoff_vz', None)
        self._plan_law = {'min_takeoff_vz': -math.inf if vz_min is None else float(vz_min),
                          'k_alpha_p': float(getattr(quad, 'k_alpha_p', 0.0))}
        self.reader = RobotStateReader(s.layout, max_abs_position=c.max_abs_position,
                                       max_abs_velocity=c.max_abs_velocity,
                                       max_abs_effort=math.inf,
                                       max_abs_trunk_speed=c.max_abs_trunk_speed,
                                       logger=self.get_logger(),
                                       label=self.resolve_topic_name('joint_states'),
                                       max_stamp_step=c.max_stamp_step,
                                       resync_count=c.resync_count,
                                       resync_quiet=c.resync_quiet, on_resync=self._on_resync,
                                       source=SourcePin(graph_publishers(
                                           self, 'joint_states')))
        # trunk (pose, twist) by stamp, so the takeoff plan uses the state of the takeoff step
        self._trunk = collections.OrderedDict()
        self._trunk_keep = 2 * STATE_DRAIN_SUB_QOS.depth   # > one drained batch
        self._last_mode_slot = None     # last /mode_state slot index (stamp * mode_rate)
        self._mode_backlog = collections.deque()   # validated states whose mode is due
        self._mode_delay_ns = int(round(c.event_delay * 1e9))
        self._plan_history = []         # (valid from stamp [ns], {leg: y of the plan})
        self._pending = None          # (stamp_ns, hop) of a takeoff waiting for its trunk state
        self.counts = {'plans': 0, 'plan_failures': 0, 'match_iterations': 0,
                       'inexact_plans': 0,
                       'rejected_events': 0, 'mode_errors': 0,
                       'mode_states': 0, 'source_restarts': 0}
        self.pub_mode = self.create_publisher(ModeState, 'mode_state', MODE_STATE_QOS)
        self.pub_target = self.create_publisher(TouchdownTarget, 'touchdown_target', LATCHED_QOS)
        # Deep best-effort buffers: the mode decimation and the takeoff plan work by stamp,
        # a dropped sample would shift them (determinism).  Read in batches (every
        # drain_period and before each phase event): no executor wake-up per 1 kHz message.
        self.inputs = DrainedSubscriptions(self, c.drain_period)
        self.inputs.add(JointState, 'joint_states', STATE_DRAIN_SUB_QOS, self.on_state)
        sub_events = self.create_subscription(PhaseEvent, 'phase_events', self.on_phase_event,
                                 PHASE_EVENTS_QOS)
        # only the stance node's events, in order (inputs.PhaseEventFilter)
        self.events = PhaseEventFilter(
            lambda topic: [i.node_name for i in self.get_publishers_info_by_topic(topic)],
            c.event_source, topic=sub_events.topic_name, logger=self.get_logger())
        self._msg_modes = {leg: ModeState(leg=leg) for leg in s.legs}
        self.diagnostics = DiagnosticsPublisher(self, self._status, c.diagnostics_period)
        self.gate = StartGate(self, c.start_when, {'mode_state': self.pub_mode,
                                                   'touchdown_target': self.pub_target})
        self._gated_sample = None
        if self.gate.is_open:
            self._publish_drop_plan()
        else:
            from rclpy.clock import Clock, ClockType
            self._gate_timer = self.create_timer(
                0.01, self._check_gate, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _check_gate(self) -> None:
        if self.gate.is_open or not self.gate.poll():
            return                      # still closed, or a tick queued before the cancel
        self._gate_timer.cancel()
        # The loop cannot have gone past state 0 (the stance node waits for the drop
        # plan): its mode is the first one, as in a run where nobody had to wait.
        if self._gated_sample is not None:
            self._mode_state(self._gated_sample)
        self._publish_drop_plan()

    def _publish_drop_plan(self) -> None:
        # The drop plan: the first touchdown needs a target before any takeoff happened.
        try:
            plans = {leg: p.initial_plan(0.0) for leg, p in self.planners.items()}
        except (MatchingError, ValueError) as exc:
            # No drop target: the stance node keeps the safe posture in flight until the
            # first takeoff plan arrives.
            self.counts['plan_failures'] += 1
            self.get_logger().error(f'no drop plan (modal matching failed: {exc})')
        else:
            self._publish_target(plans, 0)

    def _ramped(self, c: ModeMatchingConfig) -> bool:
        return self._ramp_hops > 0 and c.takeoff_set_point == 'angle' and not self._angle_given

    def _apply_set_points(self, c: ModeMatchingConfig) -> None:
        alpha = (ramp_fraction(self._common_plans, self._ramp_hops) * self._ramp_end
                 if self._ramped(c) else c.takeoff_angle_des)
        for p in self.planners.values():
            p.set_desired_takeoff_angle(alpha)
            if c.takeoff_set_point == 'speed':
                p.set_desired_forward_speed(c.forward_speed_des)

    def _on_config(self, c: ModeMatchingConfig) -> None:
        if c.mode_rate != self.config.mode_rate:
            # slots of another width: the old index would hold back a slower rate's states
            self._last_mode_slot = None
        self.config = c
        self._apply_set_points(c)

    def _on_set_done(self, params) -> None:
        """After an accepted runtime set: a set ``takeoff_angle_des`` ends the ramp of the
        takeoff-angle target (module notes), also when its value did not change.
        """
        if any(p.name == 'takeoff_angle_des' for p in params) and not self._angle_given:
            self._angle_given = True
            self._apply_set_points(self.config)

    # ------------------------------------------------------------------ inputs
    def on_state(self, msg: JointState | bytes) -> None:
        """One robot state (message or CDR bytes): trunk kept by stamp, mode when due."""
        s = self.reader.read(msg)
        if s is None:
            return
        stamp = s.stamp_ns
        self._trunk[stamp] = (s.pose, s.twist)
        while len(self._trunk) > self._trunk_keep:
            self._trunk.popitem(last=False)
        if self._pending is not None and stamp >= self._pending[0]:
            t_ns, hop = self._pending
            self._pending = None
            self._plan(t_ns, hop)
        if not self.gate.is_open:
            self._gated_sample = s      # published when the gate opens (state 0)
            return
        # Modes are computed event_delay of stamps late, with the plan valid at their own
        # stamp (_plan_y_at): a takeoff event arriving after later states (batched input)
        # cannot change the y_des of the states before or after it (determinism).
        backlog = self._mode_backlog
        if backlog and backlog[-1].stamp_ns == stamp:
            return                      # a re-published state: its mode is due once
        backlog.append(s)
        upto = stamp - self._mode_delay_ns
        # at most _trunk_keep states held (the oldest of more are computed early)
        while backlog and (backlog[0].stamp_ns <= upto or len(backlog) > self._trunk_keep):
            self._mode_state(backlog.popleft())

    def _on_resync(self, previous_ns: int, new_ns: int) -> None:
        """The state source's time went back (a restarted bridge): what is kept by stamp
        belongs to the old run.
        """
        if new_ns < previous_ns:
            self._trunk.clear()
            self._mode_backlog.clear()
            self._last_mode_slot = self._pending = None
            self._plan_history = []
            self.counts['source_restarts'] += 1

    def _plan_y_at(self, stamp_ns: int) -> dict:
        """Target mode angle per leg of the plan valid at ``stamp_ns`` ({} = none yet)."""
        for valid_from, ys in reversed(self._plan_history):
            if valid_from <= stamp_ns:
                return ys
        return {}

    def _mode_state(self, s) -> None:
        # Slot-aligned decimation by stamp: one mode per period slot, the first state received
        # in it.  A state lost on this best-effort stream only affects its own slot, never the
        # stamps of the later ones.
        slot = int(s.stamp_ns * self.config.mode_rate // 1_000_000_000)
        if self._last_mode_slot is not None and slot <= self._last_mode_slot:
            return
        self._last_mode_slot = slot
        ys = self._plan_y_at(s.stamp_ns)
        for i, leg in enumerate(self.setup.legs):
            try:
                info = self.planners[leg].current_mode(s.q[2 * i:2 * i + 2],
                                                       ys.get(leg, 0.0))
            except (ValueError, ArithmeticError) as exc:
                self.counts['mode_errors'] += 1
                self.get_logger().warn(f'mode of {leg}: {exc}', throttle_duration_sec=1.0)
                continue
            m = self._msg_modes[leg]
            ns_to_stamp(s.stamp_ns, m.header.stamp)
            m.eigenvalue = info.lam
            m.eigenvector = [float(info.w[0]), float(info.w[1])]
            m.mode_angle = info.y
            m.mode_angle_desired = info.y_des
            m.distance_to_desired = info.distance
            self.pub_mode.publish(m)
            self.counts['mode_states'] += 1

    def on_phase_event(self, msg: PhaseEvent) -> None:
        # The state of this event's stamp is (almost always) waiting in the drained queue:
        # take it first, so the plan is made now and not at the next drain.
        self.inputs.drain()
        if not self.events.accept(msg):
            self.counts['rejected_events'] += 1
            return
        try:
            event = str(msg.event)
            stamp = stamp_to_ns(msg.header.stamp)
            hop = int(msg.hop_index)
            phase = int(msg.phase)
            leg = str(msg.leg)
        except (AttributeError, TypeError, ValueError):
            self.counts['rejected_events'] += 1
            return
        if self.plan_rule.feed(leg, event, phase, hop) is None:
            return
        if self._pending is not None:        # its state never came: plan it now
            t_ns, h = self._pending
            self._pending = None
            self._plan(t_ns, h)
        if stamp in self._trunk:
            self._plan(stamp, hop)
        elif self._trunk and next(reversed(self._trunk)) > stamp:
            self._plan(stamp, hop)           # lost (later stamps are in): nearest earlier
        else:
            self._pending = (stamp, hop)     # not arrived yet: planned in on_state

    def _plan(self, stamp: int, hop: int) -> None:
        """Plan hop ``hop`` from the trunk state of ``stamp`` (or the latest earlier one)."""
        trunk = self._trunk.get(stamp)
        if trunk is None:
            earlier = [k for k in self._trunk if k <= stamp]
            if not earlier:
                self.counts['rejected_events'] += 1
                self.get_logger().error(f'takeoff at {stamp} ns: no trunk state of that time, '
                                        'no plan', throttle_duration_sec=1.0)
                return
            self.counts['inexact_plans'] += 1
            trunk = self._trunk[earlier[-1]]
        pose, twist = trunk
        plans = {}
        hips = {leg: hip_state(pose, twist, self.setup.hip_offsets.get(leg, 0.0))
                for leg in self.planners}
        if self.plan_rule.common:
            meas = {leg: SimpleNamespace(trunk_velocity=v) for leg, (_, v) in hips.items()}
            z = float(np.mean([zl for zl, _ in hips.values()]))
            if self._ramped(self.config):
                # plan n (1-based) uses the target after n - 1 common takeoffs, as the core
                a = ramp_fraction(self._common_plans, self._ramp_hops) * self._ramp_end
                for p in self.planners.values():
                    p.set_desired_takeoff_angle(a)
            law = dict(self._plan_law)
            gains = steady_gains(self.setup.control.quadruped, self._common_plans)
            if gains is not None:
                law.update(k_alpha=gains[0], k_alpha_p=gains[1])
            velocity = trunk_centre_velocity(meas)
            fb = self._hop_feedback
            if fb is not None and fb.enabled:
                u = fb.step(self._common_plans, hop_state(velocity, pose[2], twist[2]))
                law['beta_offsets'] = beta_offsets(u, self.planners)
            self._common_plans += 1
            common = common_plan(self.planners, stamp * 1e-9, velocity,
                                 z - self.setup.foot_radius, hop, beta=self._common_beta,
                                 **law)
            self._common_beta = common.beta
            plans = common.plans
            for leg, plan in plans.items():
                self._count_plan(leg, plan, hop)
            self._publish_target(plans, stamp)
            return
        if self._common_velocity:
            # pronk (QuadrupedConfig.common_velocity): both planners see the trunk centre
            vc = trunk_centre_velocity({leg: SimpleNamespace(trunk_velocity=v)
                                        for leg, (_, v) in hips.items()})
            hips = {leg: (z, vc) for leg, (z, _) in hips.items()}
        for leg, planner in self.planners.items():
            z, v = hips[leg]
            plan = planner.on_takeoff(stamp * 1e-9, v, hop,
                                      takeoff_height=z - self.setup.foot_radius)
            plans[leg] = plan
            self._count_plan(leg, plan, hop)
        self._publish_target(plans, stamp)

    def _count_plan(self, leg: str, plan, hop: int) -> None:
        self.counts['match_iterations'] += plan.iterations
        if not plan.converged:
            self.counts['plan_failures'] += 1
            self.get_logger().warn(f'{leg}: modal matching did not converge for hop {hop} '
                                   f'(residual {plan.residual:.3g}); keeping the previous '
                                   'touchdown configuration')

    # ------------------------------------------------------------------ output
    def _publish_target(self, plans: dict, stamp_ns: int) -> None:
        legs = self.setup.legs
        first = plans[legs[0]]
        msg = TouchdownTarget()
        ns_to_stamp(stamp_ns, msg.header.stamp)
        msg.hop_index = int(first.hop_index)
        msg.joint_names = list(self.setup.joint_names)
        msg.joint_positions = [float(x) for leg in legs for x in plans[leg].q_td]
        msg.touchdown_velocity_angle = float(first.alpha_td)
        msg.takeoff_velocity_angle = float(first.alpha_to)
        msg.angle_of_attack = float(first.beta)
        msg.mode_angle = float(first.y)
        msg.iterations = int(max(p.iterations for p in plans.values()))
        res = max(p.residual for p in plans.values())
        msg.residual = float(res)
        msg.converged = all(p.converged for p in plans.values())
        # the target and the apex law's amplitude (None: not made by this planner)
        msg.takeoff_angle_des = [] if first.alpha_des is None else [float(first.alpha_des)]
        msg.push_off_amplitude = [] if first.theta_hat is None else [float(first.theta_hat)]
        self.pub_target.publish(msg)
        # the mode states of later stamps use this plan's target (the drop plan: from 0)
        ys = {leg: (p.last_plan.y if p.last_plan is not None else 0.0)
              for leg, p in self.planners.items()}
        self._plan_history.append((stamp_ns + 1 if stamp_ns > 0 else 0, ys))
        del self._plan_history[:-16]
        self.counts['plans'] += 1

    def destroy_node(self):
        self.inputs.destroy()
        return super().destroy_node()

    def _status(self):
        values = dict(self.counts)
        values['drained_max_batch'] = self.inputs.max_batch
        values['drain_overflows'] = self.inputs.overflows
        values['rejected_joint_states'] = self.reader.rejected
        values.update({f'rejected.{k}': n for k, n in sorted(self.reader.rejections.items())})
        values['refused_resyncs'] = self.reader.reader.window.refused_resyncs
        values.update({f'rejected_event.{k}': n for k, n in sorted(self.events.rejections.items())})
        values.update({f'beta.{leg}': p.beta for leg, p in self.planners.items()})
        bad = self.counts['plan_failures'] or self.reader.rejected or self.events.rejected
        return (DiagnosticsPublisher.WARN if bad else DiagnosticsPublisher.OK,
                'ok' if not bad else 'rejections or matching failures', values)


def main(args=None) -> None:
    raise SystemExit(run_node(lambda: ModeMatchingNode(), args))


if __name__ == '__main__':
    main()
