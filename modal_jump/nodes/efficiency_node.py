"""``efficiency_node``: 000 eq. (25) per hop cycle and over a sliding window.

Subscribes ``/joint_states`` (the robot state, :class:`~modal_jump.nodes.inputs.StateLayout`:
link velocity qdot and spring torque tau = effort of ``<joint>``, motor velocity thetadot of
``<joint>_motor``; other joints of the message are not read) and ``/phase_events``
(touchdown = cycle boundary); publishes ``/efficiency`` (``modal_jump_msgs/Efficiency``,
latched) after each completed cycle and at ``publish_rate`` with the window figures, and
logs each cycle.  The node needs no sim time (``use_sim_time`` false in the demo): it integrates with message
stamps; only its 10 Hz window updates and diagnostics run on the wall clock.
"""
from __future__ import annotations

import bisect
import collections
import math
from dataclasses import dataclass

from modal_jump_msgs.msg import Efficiency, PhaseEvent
from rclpy.node import Node
from sensor_msgs.msg import JointState

from modal_jump.core.efficiency import EfficiencyMeter
from modal_jump.nodes.diagnostics import DiagnosticsPublisher
from modal_jump.nodes.drain import DrainedSubscriptions
from modal_jump.nodes.inputs import MOTOR_SUFFIX, JointStateReader, PhaseEventFilter
from modal_jump.nodes.params import STAMP_WINDOW_PARAMS, Param, declare_config
from modal_jump.nodes.qos import LATCHED_QOS, PHASE_EVENTS_QOS, STATE_DRAIN_SUB_QOS
from modal_jump.nodes.stamps import ns_to_stamp, stamp_to_ns
from modal_jump.nodes.startup import run_node

DEFAULT_JOINTS = ('fore_thigh', 'fore_pulley', 'hind_thigh', 'hind_pulley')


@dataclass(frozen=True)
class EfficiencyConfig:
    joint_names: tuple
    window: float            # [s]
    publish_rate: float      # [Hz]
    min_motor_work: float    # [J]
    max_gap: float           # [s]
    max_abs_velocity: float  # [rad/s]
    max_abs_effort: float    # [Nm]
    diagnostics_period: float  # [s]
    drain_period: float      # [s] state streams read in batches at this period (0: per message)
    cycle_leg: str           # leg whose touchdowns bound the cycles ('' = any leg)
    event_delay: float       # [s] of stamps: samples wait this long for a cycle boundary
    event_source: str             # node name of the /phase_events publisher
    max_stamp_step: float         # [s] stamp window after the last accepted state
    resync_count: int             # consistent out-of-window states that re-sync
    resync_quiet: float           # [s] wall without an accepted state before a re-sync

    def __post_init__(self):
        # a leg no event names would bound no cycle: '<leg>_<joint>' are the legs there are
        legs = sorted({j.rpartition('_')[0] for j in self.joint_names})
        if self.cycle_leg and self.cycle_leg not in legs:
            raise ValueError(f"cycle_leg: must be '' or a leg of joint_names {legs} "
                             f'(got {self.cycle_leg!r})')


PARAMS = (
    Param('joint_names', list(DEFAULT_JOINTS), 'link joints summed in P_j; P_m sums their '
          "motors (name + '_motor'), both from /joint_states", read_only=True, min_length=1),
    Param('window', 2.0, 'sliding window of eta_window [s]', low=0.01, high=600.0),
    Param('publish_rate', 10.0, 'rate of window updates on /efficiency [Hz]', low=0.1,
          high=1000.0),
    Param('min_motor_work', 1e-6, 'positive motor work below which eta is undefined (NaN) [J]',
          low=0.0, high=1e3),
    Param('max_gap', 0.1, 'sample gaps longer than this are not integrated [s]', low=1e-4,
          high=10.0),
    Param('max_abs_velocity', 500.0, 'joint/motor velocity above this is rejected [rad/s]',
          low=1.0, high=1e5, read_only=True),
    Param('max_abs_effort', 500.0, 'spring torque above this is rejected [Nm]', low=1e-3,
          high=1e6, read_only=True),
    Param('diagnostics_period', 1.0, 'period of /diagnostics [s]', low=0.05, high=60.0,
          read_only=True),
    Param('drain_period', 0.05, 'the state streams are read in batches at this period [s] '
          '(and before each phase event); 0 = one executor callback per message. The queues '
          'hold 500 messages per stream: keep it below 500 / state rate', low=0.0,
          high=0.25, read_only=True),
    Param('cycle_leg', '', "leg whose touchdowns bound a hop cycle (PhaseEvent "
          "leg); '' = a touchdown of any leg with a new hop index"),
    Param('event_delay', 0.02, 'paired samples are integrated this much stamp time late, so '
          'a touchdown event arriving after later samples still splits the cycles exactly at '
          'its stamp (deterministic per-cycle eta) [s]', low=0.0, high=1.0, read_only=True),
    Param('event_source', 'stance_control_node', 'node name of the one publisher whose '
          '/phase_events are accepted (inputs.PhaseEventFilter)', read_only=True),
    *STAMP_WINDOW_PARAMS,
)


class EfficiencyNode(Node):
    def __init__(self, **kwargs):
        super().__init__('efficiency_node', **kwargs)
        self.config = declare_config(self, PARAMS, EfficiencyConfig, self._on_config)
        c = self.config
        self.meter = EfficiencyMeter(window=c.window, min_motor_work=c.min_motor_work,
                                     max_gap=c.max_gap)
        n = len(c.joint_names)
        # links and their motors; the base joints of the message are ignored (finite only)
        self.reader = JointStateReader(
            tuple(c.joint_names) + tuple(j + MOTOR_SUFFIX for j in c.joint_names),
            require_effort=True, max_abs_position=1e9, max_abs_velocity=c.max_abs_velocity,
            max_abs_effort=c.max_abs_effort, logger=self.get_logger(),
            label=self.resolve_topic_name('joint_states'), as_arrays=False, ignore_unknown=True,
            max_stamp_step=c.max_stamp_step,
            resync_count=c.resync_count, resync_quiet=c.resync_quiet, on_resync=self._on_resync)
        self._n = n
        self._last_ns = None
        self._held = collections.deque()      # paired samples not integrated yet
        self._boundaries = []                 # touchdown stamps [ns] not applied yet, sorted
        self.late_boundaries = 0
        self._last_boundary_hop = None
        self.meter_errors = 0
        self.source_restarts = 0
        self.event_rejections = 0
        self.published = 0
        self.pub = self.create_publisher(Efficiency, 'efficiency', LATCHED_QOS)
        # A deep best-effort buffer, read in batches every drain_period (and before each phase
        # event): a busy moment must not drop samples of the integral, and the 1 kHz of state
        # messages must not cost an executor wake-up each (budget: < 5 % of a core).
        self.inputs = DrainedSubscriptions(self, c.drain_period)
        self.inputs.add(JointState, 'joint_states', STATE_DRAIN_SUB_QOS, self.on_state)
        sub_events = self.create_subscription(PhaseEvent, 'phase_events', self.on_phase_event,
                                 PHASE_EVENTS_QOS)
        # only the stance node's events, in order (inputs.PhaseEventFilter)
        self.events = PhaseEventFilter(
            lambda topic: [i.node_name for i in self.get_publishers_info_by_topic(topic)],
            c.event_source, topic=sub_events.topic_name, logger=self.get_logger())
        self.timer = self.create_timer(1.0 / c.publish_rate, self.publish_window)
        self.diagnostics = DiagnosticsPublisher(self, self._status, c.diagnostics_period)

    def _on_resync(self, previous_ns: int, new_ns: int) -> None:
        """The state source's time went back (a restarted bridge): the figures start afresh
        (the samples and cycle boundaries held belong to the old run).
        """
        if new_ns >= previous_ns:
            return
        c = self.config
        self.meter = EfficiencyMeter(window=c.window, min_motor_work=c.min_motor_work,
                                     max_gap=c.max_gap)
        self._last_ns = self._last_boundary_hop = None
        self._held.clear()
        self._boundaries = []
        self.source_restarts += 1

    def _on_config(self, c: EfficiencyConfig) -> None:
        self.config = c
        self.meter.window = c.window
        self.meter.min_motor_work = c.min_motor_work
        self.meter.max_gap = c.max_gap
        self.timer.timer_period_ns = int(1e9 / c.publish_rate)

    # ------------------------------------------------------------------ callbacks
    def on_state(self, msg: JointState | bytes) -> None:
        """One robot state (message or CDR bytes): held for :meth:`_integrate`."""
        s = self.reader.read(msg)
        if s is None:
            return
        t_ns = s.stamp_ns
        if self._last_ns is not None and t_ns <= self._last_ns:
            return  # a re-published state: already integrated
        self._last_ns = t_ns
        n = self._n
        v = s.velocity
        self._held.append((t_ns, v[:n], v[n:], s.effort[:n]))
        self._integrate(t_ns - int(round(self.config.event_delay * 1e9)))

    def _integrate(self, upto_ns: int) -> None:
        """Integrate the held samples with stamps <= ``upto_ns``; a pending cycle boundary
        t_b closes the cycle before the first sample later than t_b.
        """
        held, marks = self._held, self._boundaries
        while held and held[0][0] <= upto_ns:
            t_ns, qd, thd, tau = held.popleft()
            while marks and marks[0] < t_ns:
                self._close_cycle(marks.pop(0))
            try:
                self.meter.add_sample(t_ns * 1e-9, qd, thd, tau)
            except ValueError as exc:
                self.meter_errors += 1
                self.get_logger().error(f'efficiency sample refused: {exc}',
                                        throttle_duration_sec=1.0)

    def on_phase_event(self, msg: PhaseEvent) -> None:
        # The samples up to this event are (almost always) waiting in the drained queues:
        # take them first, so the boundary meets the same samples whatever the drain timing.
        self.inputs.drain()
        if not self.events.accept(msg):
            self.event_rejections += 1
            return
        try:
            event = str(msg.event)
            t = stamp_to_ns(msg.header.stamp) * 1e-9
            hop = int(msg.hop_index)
        except (AttributeError, TypeError, ValueError):
            self.event_rejections += 1
            return
        if event != 'touchdown':
            return
        leg = self.config.cycle_leg
        if leg and msg.leg and msg.leg != leg:
            return
        if not math.isfinite(t) or (self.meter.time is not None and t < self.meter.time - 1.0):
            self.event_rejections += 1
            return
        # One boundary per hop: in the quadruped both legs touch down in one hop.
        if hop == self._last_boundary_hop:
            return
        self._last_boundary_hop = hop
        t_ns = stamp_to_ns(msg.header.stamp)
        if self.meter.time is not None and t_ns < int(round(self.meter.time * 1e9)):
            self.late_boundaries += 1      # later samples integrated already: split now
            self._close_cycle(t_ns)
        else:
            bisect.insort(self._boundaries, t_ns)
            if self._last_ns is not None:
                self._integrate(self._last_ns
                                - int(round(self.config.event_delay * 1e9)))

    def _close_cycle(self, t_ns: int) -> None:
        cycle = self.meter.mark_cycle(t_ns * 1e-9)
        if cycle is not None:
            self.get_logger().info(
                f'cycle {cycle.index}: eta = {cycle.eta:.3f}  W_j+ = '
                f'{cycle.positive_joint_work:.4f} J  W_m+ = {cycle.positive_motor_work:.4f} J  '
                f'T = {cycle.duration:.3f} s')
            self.publish_window()

    # ------------------------------------------------------------------ output
    def make_message(self) -> Efficiency:
        msg = Efficiency()
        if self.meter.time is not None:
            ns_to_stamp(int(round(self.meter.time * 1e9)), msg.header.stamp)
        c = self.meter.last_cycle
        if c is not None:
            msg.cycle_index = c.index
            msg.cycle_start = c.start
            msg.cycle_duration = c.duration
            msg.eta_cycle = c.eta
            msg.positive_joint_work_cycle = c.positive_joint_work
            msg.positive_motor_work_cycle = c.positive_motor_work
        else:
            msg.eta_cycle = math.nan
        w = self.meter.window_figures()
        msg.window_duration = w.duration
        msg.eta_window = w.eta
        msg.positive_joint_work_window = w.positive_joint_work
        msg.positive_motor_work_window = w.positive_motor_work
        return msg

    def publish_window(self) -> None:
        if self.meter.time is None:
            return
        self.pub.publish(self.make_message())
        self.published += 1

    def destroy_node(self):
        self.inputs.destroy()
        return super().destroy_node()

    def _status(self):
        rej = self.reader.rejected + self.event_rejections
        last = self.meter.last_cycle
        values = {
            'samples': self.meter.samples, 'cycles': self.meter.cycles_completed,
            'eta_cycle': last.eta if last else math.nan,
            'eta_window': self.meter.window_figures().eta,
            'rejected_joint_states': self.reader.rejected,
            'rejected_phase_events': self.event_rejections,
            **{f'rejected_event.{k}': n for k, n in sorted(self.events.rejections.items())},
            'source_restarts': self.source_restarts, 'sample_gaps': self.meter.gaps,
            'meter_errors': self.meter_errors,
            'late_boundaries': self.late_boundaries, 'held_samples': len(self._held),
            'drained_max_batch': self.inputs.max_batch,
            'drain_overflows': self.inputs.overflows,
        }
        level = DiagnosticsPublisher.WARN if rej or self.meter_errors else DiagnosticsPublisher.OK
        return level, 'rejecting input' if rej else 'ok', values


def main(args=None) -> None:
    raise SystemExit(run_node(lambda: EfficiencyNode(), args))


if __name__ == '__main__':
    main()
