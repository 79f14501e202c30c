"""The per-leg jumping controller of 001 §V (state machine + foot placement + stance + push-off).

``LegController.step(t, meas)`` composes, per time-stamped measurement:

* contact estimate (``contact.py``: ``f = J_hip^{-T} tau``, foot height from kinematics);
* state machine (``state_machine.py``, 001 Fig. 3);
* the motor command of the phase:

  - flight: the latest touchdown target ``q_TD`` (001 §V-B, ``theta_des = q_TD``), with
    ``stance.swing_time`` > 0 reached from the takeoff command along a quintic easing
    (:meth:`LegController._swing`, not in 001; with ``stance.touchdown_sweep_rate`` the hip
    arrives at the predicted touchdown still swinging), and the damping injection
    ``stance.flight_damping`` (not in 001) on the link velocity led by
    ``stance.flight_damping_lead`` seconds (``stance_law.flight_damping_velocity``);
  - stance: eq. (22) turned into motor positions by Remark 3, ``theta0 = q(TD)``;
  - push-off: eq. (23), held until takeoff;

* motor limits (``limits.py``), always applied last.

Bad input never produces a NaN command: a measurement that fails validation, or a model
evaluation that fails (singular leg), yields the **safe command** (hold the previous command,
or ``limits.safe_posture`` before the first one), rate-limited, with ``safe=True`` and the
phase unchanged.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .contact import ContactEstimator
from .foot_placement import FootPlacementConfig, FootPlacementPlanner, TouchdownPlan
from .limits import MotorLimits
from .phases import EVENT_TAKEOFF, EVENT_TOUCHDOWN, EVENT_PUSH_OFF, Phase, PhaseEvent
from .stance_law import StanceLaw, StanceLawConfig, flight_damping_velocity
from .state_machine import PhaseStateMachine, StateMachineConfig, scheduled_threshold

__all__ = ['LegMeasurement', 'MotorCommand', 'ControlConfig', 'LegController']


def _vec2(name, v):
    if type(v) is np.ndarray and v.shape == (2,) and v.dtype == np.float64:
        a = v           # what asarray(...).reshape(-1) gives (a view of the same data)
    else:
        a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (2,):
        raise ValueError(f'{name}: must have 2 entries (got {a.shape[0]})')
    # math.isfinite on floats: ~10x cheaper than np.all(np.isfinite(.)) on a (2,) array,
    # and this runs 5x per control step (LegMeasurement.validate)
    a0, a1 = a.tolist()
    if not (math.isfinite(a0) and math.isfinite(a1)):
        raise ValueError(f'{name}: contains non-finite entries')
    return a


def _finite2(a) -> bool:
    """``np.all(np.isfinite(a))`` for a float (2,) array, in floats (~5x cheaper)."""
    a0, a1 = a.tolist()
    return math.isfinite(a0) and math.isfinite(a1)


def _quintic(x: float) -> float:
    """``10 x^3 - 15 x^4 + 6 x^5``: 0 -> 1 on [0, 1] with zero slope and curvature at both
    ends.
    """
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))


@dataclasses.dataclass(frozen=True)
class LegMeasurement:
    """One leg's time-stamped measurement (SI units, paper joint coordinates).

    ``q``, ``dq`` link angles/rates relative to the trunk [rad, rad/s]; ``theta`` motor
    positions [rad]; ``tau`` spring torques on the links [N m]; ``trunk_z`` hip height above
    the ground [m]; ``trunk_velocity`` hip velocity (vx, vz) [m/s]; ``trunk_pitch`` [rad],
    ``pitch_rate`` [rad/s].
    """

    t: float
    q: np.ndarray
    dq: np.ndarray
    theta: np.ndarray
    tau: np.ndarray
    trunk_z: float
    trunk_velocity: np.ndarray
    trunk_pitch: float = 0.0
    pitch_rate: float = 0.0

    def validate(self) -> 'LegMeasurement':
        """Checked copy with float arrays; ``ValueError`` naming the first bad field."""
        t = float(self.t)
        if not math.isfinite(t):
            raise ValueError('t: must be finite')
        # field by field in the order of the error messages (no dict / getattr: every step)
        q, dq = _vec2('q', self.q), _vec2('dq', self.dq)
        theta, tau = _vec2('theta', self.theta), _vec2('tau', self.tau)
        v = _vec2('trunk_velocity', self.trunk_velocity)
        z, p, w = float(self.trunk_z), float(self.trunk_pitch), float(self.pitch_rate)
        for k, x in (('trunk_z', z), ('trunk_pitch', p), ('pitch_rate', w)):
            if not math.isfinite(x):
                raise ValueError(f'{k}: must be finite')
        return LegMeasurement(t, q, dq, theta, tau, z, v, p, w)


@dataclasses.dataclass(frozen=True)
class MotorCommand:
    """Output of one controller step.

    ``theta_des`` (2,) [rad] finite and within the motor limits; ``phase``; ``events`` (tuple of
    :class:`~modal_jump.core.control.phases.PhaseEvent`); ``diagnostics`` (dict of floats);
    ``safe`` True if the safe command was issued.
    """

    theta_des: np.ndarray
    phase: Phase
    events: tuple
    diagnostics: dict
    safe: bool = False


@dataclasses.dataclass(frozen=True)
class ControlConfig:
    """All controller settings (``config/hopper_control.yaml``, see ``load_control_config``)."""

    stance: StanceLawConfig
    state_machine: StateMachineConfig
    foot_placement: FootPlacementConfig
    limits: MotorLimits
    #: ``multi_leg.QuadrupedConfig`` from an optional ``quadruped:`` section, else None
    quadruped: object = None


class LegController:
    """Per-leg jumping controller (module notes).

    Parameters
    ----------
    model
        ``StanceModalModel`` of the *controller's* model leg (may differ from the plant).
    config : ControlConfig
    planner : FootPlacementPlanner or None
        If given, it is called at each takeoff (analysis hopper).  If None, touchdown targets
        arrive through :meth:`set_touchdown_target` (ROS split).
    spring
        Spring law for Remark 3 (default: the model leg's, :class:`LegSpring`).
    """

    def __init__(self, model, config: ControlConfig, planner: FootPlacementPlanner | None = None,
                 spring=None):
        self.model = model
        self.config = config
        self.planner = planner
        self.law = StanceLaw(model, config.stance, spring)
        self.contact = ContactEstimator(model)
        self.machine = PhaseStateMachine(config.state_machine)
        self.limits = config.limits
        self.target: TouchdownPlan | None = None
        self.record_nominal = False   # multi_leg.py sets it: keep last_nominal_torque in push-off
        # eq. (21) set point meant in the world frame (y_des - pitch in the trunk frame); the
        # QuadrupedController sets it from its config (off in its first-version defaults)
        self.pitch_compensation = True
        if planner is not None:
            planner.start_amplitude(config.stance.theta_hat)   # apex regulation starts here
        self.reset()

    # -- state -------------------------------------------------------------------------------
    def reset(self, phase: Phase = Phase.FLIGHT, hop_index: int = 0,
              t_phase_start: float | None = None) -> None:
        """Restart in ``phase``; ``t_phase_start`` [s] is when that phase began (default: the
        first measurement), which matters for the minimum phase durations.
        """
        self.machine.reset(phase, hop_index, t_phase_start)
        self._theta_cmd = None     # last emitted command
        self._t_cmd = None
        self._theta0 = None        # q(TD), eq. (19)-(22)
        self._theta_po = None      # eq. (23) command, held in push-off
        self._stance_cmd = None    # last stance-law command (theta(PO))
        self._Z_ref = None         # previous Z, keeps the orientation of tau_n continuous
        self._m_prev = None        # previous valid measurement (event interpolation)
        self.n_safe = 0
        self._flight_offset = None
        self._swing_from = None    # (t [s], motor command [rad]) at the last takeoff
        self._touchdown_time = None  # (t set [s], predicted touchdown [s]) of a flight
        # joint torque [N m] the phase law asked for in the last step *before* any
        # extra_torque (eq. 22 in stance, the eq. 23 springs in push-off; None in flight):
        # the multi-leg coordination corrects this nominal wrench (multi_leg.py)
        self.last_nominal_torque = None
        self.last_tau_n = 0.0
        self.last_tau_n_prev = 0.0

    @property
    def phase(self) -> Phase:
        return self.machine.phase

    @property
    def hop_index(self) -> int:
        return self.machine.hop_index

    def set_touchdown_target(self, plan: TouchdownPlan) -> None:
        """Latest touchdown target (flight command ``theta_des = q_TD``).

        Raises
        ------
        ValueError
            Non-finite or mis-sized ``q_td`` (the previous target is kept).
        """
        _vec2('plan.q_td', plan.q_td)
        self.target = plan
        sm = self.config.state_machine
        if sm.eps_tau_n_taper:
            # eq. (20)'s threshold at this plan's target (state_machine.scheduled_threshold);
            # a plan without one (an empty takeoff_angle_des) uses the configured target
            a = plan.alpha_des
            if a is None or not math.isfinite(a):
                a = self.config.foot_placement.takeoff_angle_des
            self.machine.config = dataclasses.replace(
                sm, eps_tau_n=scheduled_threshold(sm.eps_tau_n, sm.eps_tau_n_taper, a))

    def current_mode(self, q, y_des: float | None = None):
        """Mode at ``q`` (cheap; see :meth:`FootPlacementPlanner.current_mode`)."""
        planner = self.planner or FootPlacementPlanner(self.model, self.config.foot_placement)
        return planner.current_mode(q, y_des)

    # -- one step ----------------------------------------------------------------------------
    def _finish(self, t, theta, phase, events, diag, safe):
        dt = None if self._t_cmd is None else t - self._t_cmd
        out, bad = self.limits.apply(theta, self._theta_cmd, dt)
        safe = safe or bad
        self._theta_cmd = out
        if math.isfinite(t):
            self._t_cmd = t if self._t_cmd is None else max(t, self._t_cmd)
        if safe:
            self.n_safe += 1
        diag['safe'] = float(safe)
        return MotorCommand(theta_des=out, phase=phase, events=events, diagnostics=diag, safe=safe)

    def _safe(self, t, reason):
        t = float(t) if isinstance(t, (int, float)) and math.isfinite(t) else (self._t_cmd or 0.0)
        hold = self._theta_cmd if self._theta_cmd is not None else self.limits.safe_posture
        return self._finish(t, hold, self.phase, (), {'reason_code': 1.0, 'reason': reason}, True)

    def step(self, t: float, meas: LegMeasurement, extra_torque=None,
             flight_offset=None) -> MotorCommand:
        """One control step (module notes).  Never raises on bad measurements.

        ``extra_torque`` (2,) [N m]: added to the stance / push-off joint torque before the
        spring law is inverted (multi-leg coordination, ``multi_leg.py``); ignored in flight.
        ``flight_offset`` (2,) [rad]: added to the flight target ``q_TD`` (multi-leg touchdown
        synchronisation); ignored in stance and push-off.
        """
        self._flight_offset = None
        if flight_offset is not None:
            off = np.asarray(flight_offset, dtype=float).reshape(-1)
            if off.shape == (2,) and _finite2(off):
                self._flight_offset = off
        try:
            m = meas.validate()
            t = float(t)
            if not math.isfinite(t):
                raise ValueError('t: must be finite')
            if self._t_cmd is not None and t < self._t_cmd:
                raise ValueError(f't: went backwards ({t} < {self._t_cmd})')
            est = self.contact.estimate(m.q, m.tau, m.trunk_z, m.trunk_pitch)
            terms = None
            if self.phase != Phase.FLIGHT and self._theta0 is not None:
                terms = self.law.evaluate(m.q, self._theta0, y_des=self._y_des(m),
                                          Z_ref=self._Z_ref)
                self._Z_ref = terms.Z
            tau_n = terms.tau_n if terms is not None else 0.0
            # kept for sub-sample event location in the analysis simulator
            self.last_tau_n_prev, self.last_tau_n = self.last_tau_n, tau_n
            omega = math.sqrt(terms.lam) if terms is not None and terms.lam > 0.0 else None
            events = self.machine.update(t, est.foot_height, est.normal_force, tau_n, omega)
        except (ValueError, ArithmeticError) as exc:
            return self._safe(t, str(exc))
        m_prev, self._m_prev = self._m_prev, m
        try:
            extra = None
            if extra_torque is not None:
                extra = np.asarray(extra_torque, dtype=float).reshape(-1)
                if extra.shape != (2,) or not _finite2(extra):
                    raise ValueError('extra_torque: must be 2 finite values')
            theta = self._command(t, m, events, terms, m_prev, extra)
        except (ValueError, ArithmeticError) as exc:
            return self._safe(t, str(exc))
        diag = {'tau_n': float(tau_n), 'normal_force': est.normal_force,
                'foot_height': est.foot_height, 'hop_index': float(self.hop_index)}
        if terms is not None:
            diag['y'] = terms.y
        return self._finish(t, theta, self.phase, events, diag, False)

    def force_push_off(self, t: float, meas: LegMeasurement) -> MotorCommand | None:
        """Switch a leg that is in stance to push-off now (eq. 23), e.g. to synchronize the
        legs of a pronk (``multi_leg.py``).  Returns the replacement command of this step, or
        None if the leg is not in stance.
        """
        if self.phase != Phase.STANCE:
            return None
        try:
            m = meas.validate()
            base = self._stance_cmd if self._stance_cmd is not None else m.theta
            self._theta_po = self.law.push_off_command(base, m.q, self._push_off_amplitude())
        except (ValueError, ArithmeticError) as exc:
            return self._safe(t, str(exc))
        ev = PhaseEvent(t=float(t), hop_index=self.hop_index, previous=Phase.STANCE,
                        phase=Phase.PUSH_OFF, event=EVENT_PUSH_OFF,
                        modal_force=float(self.last_tau_n), normal_force=0.0, fraction=1.0)
        self.machine.phase = Phase.PUSH_OFF
        self.machine._t_enter = float(t)
        # undo the emitted stance command's memory so the limiter starts from the previous one
        return self._finish(float(t), self._theta_po, Phase.PUSH_OFF, (ev,),
                            {'synchronized': 1.0}, False)

    def _y_des(self, m) -> float:
        """Equilibrium of the mode-angle potential (eq. 21) in the trunk frame [rad].

        ``y_des`` is meant in the world (the hip should move symmetric to the vertical); the
        leg angles are relative to the trunk, and a mode at angle ``y`` in the trunk frame
        points at ``y + pitch`` in the world (pitch about +y turns the trunk's up axis
        forward), so the trunk-frame set point is ``y_des - pitch`` (0 for the hopper).
        ``pitch_compensation = False`` keeps the trunk-frame ``y_des`` (the first quadruped
        version; ``multi_leg.QuadrupedConfig.stance_pitch_compensation``).
        """
        if not self.pitch_compensation:
            return self.config.stance.y_des
        return self.config.stance.y_des - m.trunk_pitch

    @staticmethod
    def _at_event(ev, m, m_prev, name):
        """Measurement field interpolated to the located threshold crossing (removes the
        dependence on where the sample grid falls relative to the event).
        """
        cur = np.asarray(getattr(m, name), dtype=float)
        if m_prev is None or ev.fraction >= 1.0:
            return cur.copy()
        old = np.asarray(getattr(m_prev, name), dtype=float)
        return old + ev.fraction * (cur - old)

    def _push_off_amplitude(self):
        """``theta_hat`` of eq. (23): the plan's (apex regulation, ``foot_placement.py``), else
        the configured constant.
        """
        th = getattr(self.target, 'theta_hat', None)
        return self.config.stance.theta_hat if th is None else th

    def _on_event(self, ev, t, m, m_prev=None):
        """The actions of one transition (001 §V): theta0 := q(TD), eq. (23) at push-off, the
        next plan at takeoff.  Measurements are interpolated to the crossing (``fraction``).
        """
        if ev.event == EVENT_TOUCHDOWN:
            self._theta0 = self._at_event(ev, m, m_prev, 'q')    # theta0 := q_j(TD)
            self._theta_po = None
            self._Z_ref = None
        elif ev.event == EVENT_PUSH_OFF:
            base = self._stance_cmd if self._stance_cmd is not None else m.theta
            self._theta_po = self.law.push_off_command(base, m.q,
                                                       self._push_off_amplitude())  # eq. (23)
        elif ev.event == EVENT_TAKEOFF:
            self._theta0 = None
            self._theta_po = None
            self._stance_cmd = None
            if self._theta_cmd is not None:
                self._swing_from = (float(t), np.array(self._theta_cmd, dtype=float))
            if self.planner is not None:
                v = self._at_event(ev, m, m_prev, 'trunk_velocity')
                if self.planner.config.takeoff_velocity == 'com':
                    v = self.takeoff_velocity(self._at_event(ev, m, m_prev, 'q'),
                                              self._at_event(ev, m, m_prev, 'dq'), v)
                plan = self.planner.on_takeoff(
                    t, v, self.hop_index,
                    takeoff_height=float(self._at_event(ev, m, m_prev, 'trunk_z')))
                self.set_touchdown_target(plan)

    def takeoff_velocity(self, q, dq, trunk_velocity) -> np.ndarray:
        """Velocity (vx, vz) [m/s] of the centre of mass of trunk and leg of the controller's
        model leg, from the hip velocity and the link rates (trunk without pitch).

        Each body of ``legs.TwoSegmentLeg`` sits at ``hip + a e(phi_a) + b e(phi_b)`` with
        ``(a, b) = hip_coefficients - (c_a, c_b)``, ``phi = A q``, so its velocity is
        ``v_hip + a e'(phi_a) phi_a' + b e'(phi_b) phi_b'``, ``e'(phi) = (cos phi, sin phi)``.
        After takeoff the trunk's velocity oscillates with the swinging leg while the centre
        of mass flies ballistically, so its angle is the one that predicts the flight.
        """
        leg = self.model.leg
        A = np.asarray(leg.angle_map, dtype=float)
        phi = A @ np.asarray(q, dtype=float)
        dphi = A @ np.asarray(dq, dtype=float)
        ha, hb = leg.hip_coefficients
        v = np.asarray(trunk_velocity, dtype=float)
        mv = np.zeros(2)
        mtot = 0.0
        for m, ca, cb in leg.bodies:
            a, b = ha - ca, hb - cb
            mv += m * (v + a * dphi[0] * np.array([math.cos(phi[0]), math.sin(phi[0])])
                       + b * dphi[1] * np.array([math.cos(phi[1]), math.sin(phi[1])]))
            mtot += m
        return mv / mtot

    def predict_touchdown(self, t: float, t_touchdown: float) -> None:
        """The predicted touchdown time [s] of the flight under way, made at ``t`` [s] (by the
        quadruped coordination at the common takeoff); read by :meth:`_swing` for
        ``stance.touchdown_sweep_rate`` during the flight that began at or before ``t``.
        """
        t, t_touchdown = float(t), float(t_touchdown)
        if not (math.isfinite(t) and math.isfinite(t_touchdown) and t_touchdown >= t):
            raise ValueError(f'predict_touchdown: need finite t <= t_touchdown '
                             f'(got {t!r}, {t_touchdown!r})')
        self._touchdown_time = (t, t_touchdown)

    def _swing(self, t: float, q_td):
        """Flight command on its way to ``q_td`` [rad] (``stance.swing_time`` T > 0; not in
        001, which steps to ``q_TD`` at takeoff): ``theta_TO + s(tau) (q_td - theta_TO)`` with
        ``tau = (t - t_TO) / T`` clipped to [0, 1], the quintic ``s = 10 tau^3 - 15 tau^4 +
        6 tau^5`` (zero slope and curvature at both ends) and ``theta_TO`` the command issued
        before the takeoff.  A step to ``q_TD`` swings the leg forward within a few
        milliseconds; a foot that still carries a few newtons when the takeoff is declared
        (the light-leg estimate reads zero early, ``contact.py``) is then dragged and pushed
        back to the ground.  The eased command leaves the push-off posture without a jump, so
        the foot rises with the trunk before the leg swings, and arrives at ``q_TD`` at rest.
        ``q_td`` moves during the easing (pitch term, a new target), and the command follows.

        ``stance.touchdown_sweep_rate`` w (with a touchdown time t_TD predicted during this
        flight, :meth:`predict_touchdown`): the hip command is shifted along the swing's hip
        direction by ``-w (t_TD - t) s(tau)`` before t_TD, so that it reaches ``q_TD`` at t_TD
        still moving forward at w (w > 0; w < 0: retracting); from t_TD on it is ``q_TD``.
        """
        c = self.config.stance
        T = c.swing_time
        sw = self._swing_from
        if not T > 0.0 or sw is None:
            return q_td
        tau = (t - sw[0]) / T
        s = _quintic(min(max(tau, 0.0), 1.0))
        out = q_td if not tau < 1.0 else sw[1] + s * (q_td - sw[1])
        w, pred = c.touchdown_sweep_rate, self._touchdown_time
        if w and pred is not None and pred[0] >= sw[0] and t < pred[1]:
            forward = 1.0 if q_td[0] >= sw[1][0] else -1.0
            out = np.array(out, dtype=float)
            out[0] -= forward * w * (pred[1] - t) * s
        return out

    def _command(self, t, m, events, terms, m_prev=None, extra=None):
        for ev in events:
            self._on_event(ev, t, m, m_prev)
            if ev.event == EVENT_TOUCHDOWN:
                terms = None
        phase = self.phase
        self.last_nominal_torque = None
        if phase == Phase.FLIGHT:
            if self.target is None:
                if self.planner is not None:
                    self.set_touchdown_target(self.planner.initial_plan(t))
                else:
                    return self.limits.safe_posture
            # q_TD is planned in the world frame; leg angles are relative to the trunk and
            # the absolute segment angles are q - pitch (contact.py), so add the pitch
            q_td = np.asarray(self.target.q_td, dtype=float) + m.trunk_pitch
            if self._flight_offset is not None:
                q_td = q_td + self._flight_offset
            q_td = self._swing(t, q_td)
            if self.config.stance.flight_damping > 0.0:
                # sampled: the velocity led by flight_damping_lead seconds (its notes)
                v = flight_damping_velocity(m.dq, None if m_prev is None else m_prev.dq,
                                            self.config.stance.flight_damping_lead,
                                            None if m_prev is None else m.t - m_prev.t)
                return self._flight_damping_command(q_td, m.q, v)
            return q_td
        if phase == Phase.PUSH_OFF:
            if extra is None and not self.record_nominal:
                return self._theta_po
            tau = self.law.spring.spring_torque(self._theta_po, m.q)
            self.last_nominal_torque = tau
            if extra is None:
                return self._theta_po
            return self.law.motor_positions(m.q, tau + extra)
        if terms is None:
            terms = self.law.evaluate(m.q, self._theta0, y_des=self._y_des(m), Z_ref=self._Z_ref)
            self._Z_ref = terms.Z
        self.last_nominal_torque = terms.tau_des
        tau_des = terms.tau_des if extra is None else terms.tau_des + extra
        theta = self.law.motor_positions(m.q, tau_des)     # Remark 3
        self._stance_cmd = theta
        return theta

    def _flight_damping_command(self, q_td, q, v):
        """Flight command with the damping injection (not in 001) [rad]:
        ``theta_des = q_TD - tau^{-1}(d v, q) + q``, the spring law of Remark 3 solved for
        ``tau = -d v`` about ``q_TD`` (``d = stance.flight_damping``): the light leg rings on
        its springs after the takeoff jump of ``theta_des``.  ``v``: the link velocity, led in
        the sampled law (:func:`~.stance_law.flight_damping_velocity`), ``dq`` in the
        continuous one.
        """
        d = self.config.stance.flight_damping
        return q_td - self.law.spring.theta_for_torque(d * np.asarray(v, dtype=float), q) + q

    # -- continuous time (event-accurate simulation, ``core/hybrid.py``) -----------------------
    def start(self, t: float) -> None:
        """Start the phase clock at ``t`` [s] (continuous-time use; ``step`` does it itself)."""
        if self.machine._t_enter is None:
            self.machine._t_enter = float(t)
        self.machine._t_last = float(t)

    def phase_law(self, meas: LegMeasurement):
        """The current phase's control law at ``meas`` as a function of the state (no events,
        no rate limit, the position box of ``limits`` only): ``(theta_des, terms)``.

        flight: ``q_TD`` (+ the flight damping injection); stance: eq. (22) by Remark 3;
        push-off: eq. (23), held.  ``terms`` are the eq. (20)/(22) quantities in stance and
        push-off (None in flight).  For a simulator that integrates the closed loop
        continuously and locates the transitions as roots of :meth:`guards`.
        """
        try:
            return self._phase_law(meas)
        except (ValueError, ArithmeticError):
            # singular leg or failed model evaluation: hold the last law output (the safe
            # command of step()); counted, and the phase does not change
            self.n_safe += 1
            hold = self._theta_cmd if self._theta_cmd is not None else self.limits.safe_posture
            return np.array(hold, dtype=float), None

    def _phase_law(self, meas):
        m = meas
        phase = self.phase
        terms = None
        if phase != Phase.FLIGHT and self._theta0 is not None:
            terms = self.law_terms(m)
        if phase == Phase.FLIGHT:
            if self.target is None:
                if self.planner is None:
                    return self.limits.safe_posture.copy(), None
                self.set_touchdown_target(self.planner.initial_plan(m.t))
            q_td = self._swing(m.t, np.asarray(self.target.q_td, dtype=float) + m.trunk_pitch)
            theta = (q_td if self.config.stance.flight_damping <= 0.0
                     else self._flight_damping_command(q_td, m.q, m.dq))
        elif phase == Phase.PUSH_OFF:
            theta = self._theta_po
        else:
            theta = self.law.motor_positions(m.q, terms.tau_des)
            self._stance_cmd = theta
        out, _ = self.limits.apply(theta)
        self._theta_cmd = out
        return out, terms

    def law_terms(self, m: LegMeasurement, update: bool = False):
        """Eq. (20)/(22) terms at ``m`` with ``theta0 = q(TD)``.

        The orientation of ``Z`` follows the reference ``Z_ref`` (see
        :meth:`StanceLaw.oriented_nullspace`); with ``update`` the reference moves to this
        evaluation.  A continuous-time caller keeps the reference fixed between its restarts
        (``update=False``), so the law and its guards are functions of the state alone and
        not of the order in which a solver evaluates them.
        """
        terms = self.law.evaluate(m.q, self._theta0, y_des=self._y_des(m), Z_ref=self._Z_ref)
        if update or self._Z_ref is None:
            self._Z_ref = terms.Z
        return terms

    def restart(self, meas: LegMeasurement) -> None:
        """Move the orientation reference of ``Z`` to ``meas`` (continuous-time restarts)."""
        if self.phase != Phase.FLIGHT and self._theta0 is not None:
            self.law_terms(meas, update=True)

    def guards(self, meas: LegMeasurement, terms=None) -> tuple:
        """Guard functions of the current phase at ``meas``: ``((event, g, gated), ...)``,
        see :meth:`PhaseStateMachine.guards` (the contact estimate and ``tau_n`` of eq. (20)
        are those :meth:`step` uses).
        """
        m = meas
        try:
            est = self.contact.estimate(m.q, m.tau, m.trunk_z, m.trunk_pitch)
            tau_n, rate, omega = 0.0, None, None
            if self.phase == Phase.STANCE and self._theta0 is not None:
                if terms is None:
                    terms = self.law_terms(m)
                tau_n = terms.tau_n
                if self.machine.config.push_off_phase is not None and terms.lam > 0.0:
                    rate = self.law.modal_force_rate(terms, m.q, m.dq, self._theta0)
                    omega = math.sqrt(terms.lam)
        except (ValueError, ArithmeticError):
            # singular leg: no estimate, so no transition fires here (as step() holds)
            return tuple((ev, -1.0, gated) for ev, _, gated in
                         self.machine.guards(0.0, 0.0, 0.0, 0.0))
        return self.machine.guards(est.foot_height, est.normal_force, tau_n, rate, omega)

    def due_event(self, meas: LegMeasurement) -> str | None:
        """A transition already due at ``meas`` that no zero crossing will locate: the phase
        push-off (``state_machine.push_off_phase``) when the modal phase has passed its
        threshold before a restart of the integration.  None otherwise.
        """
        if not (self.machine.config.push_off_phase is not None and self.phase == Phase.STANCE
                and self._theta0 is not None):
            return None
        for ev, g, _ in self.guards(meas):
            if ev == EVENT_PUSH_OFF and g > 0.0:
                return ev
        return None

    def fire(self, t: float, meas: LegMeasurement, event: str):
        """Perform the located transition ``event`` at ``t`` [s] with the state ``meas`` at
        that instant (continuous-time counterpart of the events of :meth:`step`).  Returns
        the :class:`PhaseEvent`.
        """
        m = meas.validate()
        est = self.contact.estimate(m.q, m.tau, m.trunk_z, m.trunk_pitch)
        tau_n = 0.0
        if self.phase == Phase.STANCE and self._theta0 is not None:
            tau_n = self.law_terms(m).tau_n
            if event == EVENT_PUSH_OFF:
                # theta(PO) of eq. (23): the stance law's command at the push-off instant
                self._stance_cmd = self.law.motor_positions(m.q, self.law_terms(m).tau_des)
        ev = self.machine.fire(t, event, tau_n, est.normal_force)
        self._on_event(ev, float(t), m)
        self.last_tau_n_prev = self.last_tau_n = tau_n
        return ev
