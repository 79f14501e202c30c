"""Raibert's three-part hopping controller (Raibert 1986, *Legged Robots That Balance*, ch. 2),
a peer of the modal controller ``LegController`` on the same series-elastic leg.

The three parts, in the task coordinates of the leg (``x1`` leg angle from the downward
vertical, ``x2`` leg length; ``TwoSegmentLeg.task_coordinates``):

* **foot placement** (flight): the foot goes to the neutral point plus a speed correction,
  ``x_f = v T_s / 2 + k_v (v - v_des)`` [m] ahead of the hip (:func:`neutral_point`), i.e. the
  leg angle ``x1 = asin(x_f / l0)`` at the rest length ``l0`` (:func:`touchdown_leg_angle`);
  ``T_s`` is the duration of the previous stance (measured), ``v`` the forward speed of the
  whole robot's centre of mass (:meth:`RaibertController.com_velocity`; Raibert's body
  speed: constant in flight, whereas the hip's speed swings with the leg);
* **thrust** (stance): a virtual leg spring ``f = k_r (l0 + s - x2) - d_r x2_dot`` along the
  leg axis with the rest length lengthened by the thrust ``s`` during decompression (from the
  bottom of the compression, ``x2_dot >= 0``, to takeoff; :func:`leg_force`); ``s`` is
  regulated once per hop from the apex-height error by a PI law (:func:`thrust_update`);
* **hip servo** (stance): the hip torque servos the trunk pitch,
  ``tau_x1 = -k_p (pitch - pitch_des) - k_d pitch_rate`` (:func:`hip_servo_torque`); zero on
  the hopper, whose trunk does not rotate, so the leg swings freely about the hip.

The task-space wrench ``(tau_x1, f)`` becomes joint torques ``tau = J_x^T (tau_x1, f)`` and
motor positions through the springs (``LegSpring.theta_for_torque``, 001 Remark 3): the same
motors drive the same springs as under the modal controller.  In flight the motors hold the
touchdown configuration (inverse kinematics of ``(x1, l0)``) with the same flight damping
injection as ``LegController`` (``theta = q_des - K^-1 d q_dot``).

Phase events are those of ``LegController``: ``ContactEstimator`` (ground force from the
spring torques, foot height from kinematics) and ``PhaseStateMachine``; the stance -> push-off
("thrust") transition is the machine's third guard fed with the leg-extension rate [m/s]
instead of ``tau_n``, so ``state_machine.eps_tau_n`` is that rate (0: the bottom of the
compression).  Every command passes ``MotorLimits`` last; bad input gives the safe command
(hold the previous command, ``limits.safe_posture`` before the first one), as
``LegController`` does.  Interface: ``step(t, LegMeasurement) -> MotorCommand``.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..config import ConfigError, Schema, number, section
from .contact import ContactEstimator
from .controller import LegController, LegMeasurement, MotorCommand
from .limits import MotorLimits
from .phases import EVENT_PUSH_OFF, EVENT_TAKEOFF, EVENT_TOUCHDOWN, Phase
from .schema import LimitsSchema, StateMachineSchema
from .stance_law import LegSpring
from .state_machine import PhaseStateMachine, StateMachineConfig

__all__ = ['RaibertGains', 'RaibertConfig', 'RaibertController', 'RaibertFile',
           'load_raibert_config', 'neutral_point', 'touchdown_leg_angle', 'thrust_update',
           'leg_force', 'hip_servo_torque', 'two_segment_inverse_kinematics',
           'radial_stiffness']


# -- the laws ---------------------------------------------------------------------------------
def neutral_point(v: float, stance_time: float, k_v: float, v_des: float) -> float:
    """Foot position ahead of the hip at touchdown [m] (Raibert 1986, eq. 2.4 with 2.5).

    ``x_f = v T_s / 2 + k_v (v - v_des)``: the neutral point ``v T_s / 2`` (symmetric stance,
    no net acceleration) plus the speed correction (foot further ahead when too fast).

    Parameters
    ----------
    v, v_des : float
        [m/s] forward speed of the hip and its set point.
    stance_time : float
        [s] expected stance duration ``T_s``.
    k_v : float
        [s] speed gain.
    """
    return 0.5 * v * stance_time + k_v * (v - v_des)


def touchdown_leg_angle(x_f: float, leg_length: float, max_sin: float = 0.9) -> float:
    """Leg angle ``x1`` [rad] that puts the foot ``x_f`` [m] ahead of the hip at length
    ``leg_length`` [m]: ``foot - hip = l0 e(x1) = l0 (sin x1, -cos x1)``, so
    ``x1 = asin(x_f / l0)`` (the ratio clipped to ``+-max_sin``).
    """
    r = min(max(x_f / leg_length, -max_sin), max_sin)
    return math.asin(r)


def thrust_update(integral: float, apex: float, apex_des: float, k_thrust: float,
                  k_thrust_p: float, thrust_max: float, thrust_min: float = 0.0) -> tuple:
    """Thrust of the next decompression from the apex of the flight that ended [m].

    PI regulation of the hop height, once per hop: the integral
    ``s_I <- clip(s_I + k_s e, s_min, s_max)`` carries the losses, the proportional part
    returns the apex error ``e = z_apex,des - z_apex`` within about a hop;
    ``s = clip(s_I + k_p e, s_min, s_max)``.  A low apex lengthens the thrust; ``s_min < 0``
    lets the decompression shorten the leg (take energy out).

    Returns
    -------
    (thrust, integral) : tuple of float
        [m] the thrust to use and the new integral.
    """
    e = apex_des - apex
    integral = min(max(integral + k_thrust * e, thrust_min), thrust_max)
    return min(max(integral + k_thrust_p * e, thrust_min), thrust_max), integral


def leg_force(x2: float, x2_rate: float, rest_length: float, thrust: float, stiffness: float,
              damping: float) -> float:
    """Virtual leg-spring force along the leg axis [N] (positive lengthens the leg):
    ``f = k_r (l0 + s - x2) - d_r x2_dot``; ``thrust`` ``s`` [m] is 0 during compression.
    """
    return stiffness * (rest_length + thrust - x2) - damping * x2_rate


def hip_servo_torque(pitch: float, pitch_rate: float, k_pitch: float, d_pitch: float,
                     pitch_des: float = 0.0) -> float:
    """Stance hip torque on the leg [N m] that servos the trunk attitude (Raibert's third part):
    ``tau_x1 = -k_p (pitch - pitch_des) - k_d pitch_rate``.

    A torque ``tau_x1`` on the leg about its (trunk-relative) angle acts on the trunk as
    ``+tau_x1`` about +y (positive ``x1`` swings the leg forward, a rotation about -y; the
    reaction on the trunk is the opposite), which is the pitch axis (``contact.py``: pitch
    about +y, positive nose down), so this torque drives the pitch to ``pitch_des``.
    """
    return -k_pitch * (pitch - pitch_des) - d_pitch * pitch_rate


def two_segment_inverse_kinematics(x1: float, x2: float, segment_length: float) -> np.ndarray:
    """Joint angles ``q = (q1, q2)`` [rad] of the equal-segment two-segment leg (000 §IV-A) with
    leg angle ``x1`` [rad] and length ``x2`` [m], knee bent forward (``q2 < q1``):
    ``foot - hip = l (e(q1) + e(q2))`` gives ``x1 = (q1 + q2) / 2``,
    ``x2 = 2 l cos((q1 - q2) / 2)``.

    Raises
    ------
    ValueError
        ``x2`` outside ``(0, 2 l)`` (no bent-knee solution).
    """
    c = x2 / (2.0 * segment_length)
    if not (0.0 < c < 1.0):
        raise ValueError(f'leg length {x2:.4g} m outside (0, {2 * segment_length:.4g}) m')
    h = math.acos(c)
    return np.array([x1 + h, x1 - h])


def radial_stiffness(leg, q) -> float:
    """Stiffness of the leg's own springs along the leg axis at ``q`` [N/m], with the leg
    angle free: ``1 / [J_x K^-1 J_x^T]_22`` (compliance of the length under a pure axial force).
    """
    J = np.asarray(leg.task_jacobian(q), dtype=float)
    C = J @ np.linalg.solve(np.asarray(leg.stiffness(q), dtype=float), J.T)
    return 1.0 / float(C[1, 1])


# -- configuration ----------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class RaibertGains(Schema):
    """``raibert:``: gains of the three parts (module notes)."""

    leg_length: float = number('m', gt=0, doc='rest length l0 (flight and stance)')
    forward_speed_des: float = number('m/s', ge=-2, le=2, default=0.0, doc='v_des')
    k_v: float = number('s', ge=0, le=1, doc='speed gain of the foot placement')
    stance_time0: float = number('s', gt=0, le=1, doc='T_s before the first measured stance')
    leg_stiffness: float | None = number('N/m', gt=0, nullable=True,
                                         doc="virtual leg spring k_r; null: the leg springs' own "
                                             'radial stiffness at the rest length')
    leg_damping: float = number('N s/m', ge=0, default=0.0, doc='d_r along the leg axis')
    apex_des: float = number('m', gt=0, doc='apex hip height set point')
    thrust0: float = number('m', ge=0, doc='thrust of the first hop')
    k_thrust: float = number('-', ge=0, le=5, doc='integral: thrust change per m of apex error')
    k_thrust_p: float = number('-', ge=0, le=5, default=0.0,
                               doc='proportional: thrust per m of apex error')
    thrust_max: float = number('m', gt=0, le=0.2, doc='thrust clamp')
    thrust_min: float = number('m', ge=-0.2, le=0, default=0.0,
                               doc='lower thrust clamp (< 0: the decompression shortens the leg)')
    k_pitch: float = number('N m/rad', ge=0, default=0.0, doc='hip servo stiffness')
    d_pitch: float = number('N m s/rad', ge=0, default=0.0, doc='hip servo damping')
    pitch_des: float = number('rad', gt=-0.5, lt=0.5, default=0.0)
    flight_damping: float = number('N m s/rad', ge=0, default=0.0,
                                   doc='flight damping injection (as LegController)')
    min_compression_time: float = number('s', ge=0, default=0.005,
                                         doc='no thrust before this time after touchdown')

    def _cross_check(self, where):
        pre = f'{where}.' if where else ''
        if not self.thrust_min <= self.thrust0:
            raise ConfigError(f'{pre}thrust0: must be >= thrust_min = {self.thrust_min:g} [m] '
                              f'(got {self.thrust0:g})')
        if self.thrust0 > self.thrust_max:
            raise ConfigError(f'{pre}thrust0: must be <= thrust_max = {self.thrust_max:g} [m] '
                              f'(got {self.thrust0:g})')


@dataclass(frozen=True, kw_only=True)
class RaibertStateMachineSchema(StateMachineSchema):
    """``state_machine:`` of the Raibert controller: that of ``LegController`` with the thrust
    transition on the leg-extension rate.
    """

    eps_tau_n: float = number('m/s', ge=-1, le=1,
                              doc='leg-extension rate at which the thrust starts (0: bottom)')


@dataclass(frozen=True)
class RaibertConfig:
    """All settings of :class:`RaibertController` (``config/raibert_control.yaml``)."""

    gains: RaibertGains
    state_machine: StateMachineConfig
    limits: MotorLimits

    def with_gains(self, **changes) -> 'RaibertConfig':
        """Copy with gains replaced (validated again)."""
        return dataclasses.replace(self, gains=dataclasses.replace(self.gains, **changes))


@dataclass(frozen=True, kw_only=True)
class RaibertFile(Schema):
    """The Raibert gains file: ``raibert``, ``state_machine``, ``limits``."""

    raibert: RaibertGains = section(RaibertGains)
    state_machine: RaibertStateMachineSchema = section(RaibertStateMachineSchema)
    limits: LimitsSchema = section(LimitsSchema)

    def to_config(self) -> RaibertConfig:
        sm = self.state_machine.to_dict()
        for key in ('touchdown_force', 'touchdown_rise_speed'):
            if sm[key] is None:
                sm[key] = math.inf
        limits = MotorLimits(**{k: np.array(v) for k, v in self.limits.to_dict().items()})
        return RaibertConfig(gains=self.raibert, state_machine=StateMachineConfig(**sm),
                             limits=limits)


def load_raibert_config(path=None) -> RaibertConfig:
    """Load and validate ``config/raibert_control.yaml`` (or ``path``); ``ConfigError`` names
    the file and the field.
    """
    if path is None:
        from ..package_data import config_path
        path = config_path('raibert_control.yaml')
    return RaibertFile.load(path).to_config()


# -- the controller ---------------------------------------------------------------------------
class RaibertController:
    """Raibert's hopping controller for one series-elastic two-segment leg (module notes).

    Parameters
    ----------
    model
        ``StanceModalModel`` of the controller's model leg (its ``leg``: a ``TwoSegmentLeg``
        for the kinematics and the springs); the same object ``LegController`` takes.
    config : RaibertConfig

    Attributes
    ----------
    thrust : float
        [m] current thrust.
    stance_time : float
        [s] ``T_s`` of the foot placement (the last measured stance).
    apex : float
        [m] highest hip height of the current (or last) flight.
    """

    #: ``LegController`` attributes the analysis book (``hybrid.HopBook``) reads: no touchdown
    #: plan, no planner, no eq. (22) reference configuration
    target = None
    planner = None
    _theta0 = None

    def __init__(self, model, config: RaibertConfig):
        self.model = model
        self.leg = model.leg
        self.config = config
        self.limits = config.limits
        self.contact = ContactEstimator(model)
        self.machine = PhaseStateMachine(config.state_machine)
        self.spring = LegSpring(self.leg)
        g = config.gains
        q_rest = two_segment_inverse_kinematics(0.0, g.leg_length, self.leg.l)
        self.leg_stiffness = (radial_stiffness(self.leg, q_rest) if g.leg_stiffness is None
                              else float(g.leg_stiffness))
        self.reset()

    def reset(self, phase: Phase = Phase.FLIGHT, hop_index: int = 0) -> None:
        """Restart in ``phase`` with the configured thrust and stance time."""
        g = self.config.gains
        self.machine.reset(phase, hop_index)
        self.thrust = float(g.thrust0)
        self.thrust_integral = float(g.thrust0)
        self.stance_time = float(g.stance_time0)
        self.apex = -math.inf
        self.last_apex = math.nan
        self._t_td = None
        self._theta_cmd = None
        self._t_cmd = None
        self.n_safe = 0

    @property
    def phase(self) -> Phase:
        return self.machine.phase

    @property
    def hop_index(self) -> int:
        return self.machine.hop_index

    def start(self, t: float) -> None:
        """Start the phase clock at ``t`` [s] (as ``LegController.start``)."""
        if self.machine._t_enter is None:
            self.machine._t_enter = float(t)
        self.machine._t_last = float(t)

    def _push_off_amplitude(self) -> float:
        """The thrust [m] (what the analysis book records as the push-off amplitude)."""
        return self.thrust

    # -- laws at a measurement ---------------------------------------------------------------
    def takeoff_velocity(self, q, dq, trunk_velocity) -> np.ndarray:
        """Velocity (vx, vz) [m/s] of the centre of mass of trunk and leg: the one of
        ``LegController.takeoff_velocity`` (it reads only ``self.model.leg``).
        """
        return LegController.takeoff_velocity(self, q, dq, trunk_velocity)

    def com_velocity(self, m: LegMeasurement) -> np.ndarray:
        """Centre-of-mass velocity (vx, vz) [m/s] at the measurement ``m``."""
        return self.takeoff_velocity(m.q, m.dq, m.trunk_velocity)

    def flight_command(self, m: LegMeasurement, length_offset: float = 0.0,
                       speed: float | None = None) -> np.ndarray:
        """Motor positions in flight [rad]: the leg at the foot-placement angle and the rest
        length plus ``length_offset`` [m]; ``speed`` [m/s] the forward speed of the foot
        placement (default :meth:`com_velocity`).
        """
        g = self.config.gains
        v = self.com_velocity(m)[0] if speed is None else float(speed)
        length = g.leg_length + float(length_offset)
        x_f = neutral_point(v, self.stance_time, g.k_v, g.forward_speed_des)
        # planned in the world; leg angles are trunk-relative (absolute = relative - pitch)
        x1 = touchdown_leg_angle(x_f, length) + m.trunk_pitch
        q_des = two_segment_inverse_kinematics(x1, length, self.leg.l)
        if g.flight_damping > 0.0:
            return q_des - self.spring.theta_for_torque(g.flight_damping * m.dq, m.q) + m.q
        return q_des

    def stance_torque(self, m: LegMeasurement, thrusting: bool) -> np.ndarray:
        """Joint torques [N m] of the stance: ``J_x^T (tau_x1, f)`` (hip servo, leg spring)."""
        g = self.config.gains
        x = self.leg.task_coordinates(m.q)
        J = self.leg.task_jacobian(m.q)
        x2_rate = float(J[1] @ m.dq)
        f = leg_force(float(x[1]), x2_rate, g.leg_length, self.thrust if thrusting else 0.0,
                      self.leg_stiffness, g.leg_damping)
        tau_hip = hip_servo_torque(m.trunk_pitch, m.pitch_rate, g.k_pitch, g.d_pitch,
                                   g.pitch_des)
        return J.T @ np.array([tau_hip, f])

    def extension_rate(self, m: LegMeasurement, t: float) -> float:
        """The push-off guard's input [m/s]: leg-extension rate, or -1 within
        ``min_compression_time`` of touchdown (no thrust on the touchdown transient).
        """
        if self._t_td is None or t - self._t_td < self.config.gains.min_compression_time:
            return -1.0
        J = self.leg.task_jacobian(m.q)
        return float(J[1] @ m.dq)

    # -- one step ----------------------------------------------------------------------------
    def _finish(self, t, theta, events, diag, safe):
        dt = None if self._t_cmd is None else t - self._t_cmd
        out, bad = self.limits.apply(theta, self._theta_cmd, dt)
        safe = safe or bad
        self._theta_cmd = out
        if math.isfinite(t):
            self._t_cmd = t if self._t_cmd is None else max(t, self._t_cmd)
        if safe:
            self.n_safe += 1
        diag['safe'] = float(safe)
        return MotorCommand(theta_des=out, phase=self.phase, events=events, diagnostics=diag,
                            safe=safe)

    def _safe(self, t, reason):
        t = float(t) if isinstance(t, (int, float)) and math.isfinite(t) else (self._t_cmd or 0.0)
        hold = self._theta_cmd if self._theta_cmd is not None else self.limits.safe_posture
        return self._finish(t, hold, (), {'reason_code': 1.0, 'reason': reason}, True)

    def step(self, t: float, meas: LegMeasurement, apex_z: float | None = None,
             length_offset: float = 0.0, speed: float | None = None) -> MotorCommand:
        """One control step; never raises on bad measurements (the safe command instead).

        ``apex_z`` [m]: the height whose flight maximum the thrust law regulates (default the
        hip height ``meas.trunk_z``; a quadruped passes its trunk centre's).
        ``length_offset`` [m]: added to the flight leg length (a quadruped's synchronous
        touchdown).  ``speed`` [m/s]: the forward speed of the foot placement (default the
        centre-of-mass speed of this leg's model, :meth:`com_velocity`; a quadruped passes the
        whole robot's).
        """
        try:
            m = meas.validate()
            t = float(t)
            if not math.isfinite(t):
                raise ValueError('t: must be finite')
            if self._t_cmd is not None and t < self._t_cmd:
                raise ValueError(f't: went backwards ({t} < {self._t_cmd})')
            est = self.contact.estimate(m.q, m.tau, m.trunk_z, m.trunk_pitch)
            rate = self.extension_rate(m, t) if self.phase == Phase.STANCE else 0.0
            if self.phase == Phase.FLIGHT:
                z = m.trunk_z if apex_z is None else float(apex_z)
                if not math.isfinite(z):
                    raise ValueError('apex_z: must be finite')
                self.apex = max(self.apex, z)
            events = self.machine.update(t, est.foot_height, est.normal_force, rate)
            for ev in events:
                self._on_event(ev)
            if self.phase == Phase.FLIGHT:
                theta = self.flight_command(m, length_offset, speed)
            else:
                tau = self.stance_torque(m, thrusting=self.phase == Phase.PUSH_OFF)
                theta = self.spring.theta_for_torque(tau, m.q)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            return self._safe(t, str(exc))
        diag = {'thrust': self.thrust, 'stance_time': self.stance_time,
                'normal_force': est.normal_force, 'foot_height': est.foot_height,
                'extension_rate': rate, 'hop_index': float(self.hop_index)}
        return self._finish(t, theta, events, diag, False)

    def _on_event(self, ev) -> None:
        """Touchdown: thrust from the apex of the flight that ended; takeoff: measured T_s."""
        g = self.config.gains
        if ev.event == EVENT_TOUCHDOWN:
            self._t_td = ev.t
            if math.isfinite(self.apex):
                self.last_apex = self.apex
                self.thrust, self.thrust_integral = thrust_update(
                    self.thrust_integral, self.apex, g.apex_des, g.k_thrust, g.k_thrust_p,
                    g.thrust_max, g.thrust_min)
        elif ev.event == EVENT_TAKEOFF:
            if self._t_td is not None:
                self.stance_time = min(max(ev.t - self._t_td, 1e-3), 1.0)
            self._t_td = None
            self.apex = -math.inf
        elif ev.event == EVENT_PUSH_OFF:
            pass   # the thrust acts from here on (stance_torque, thrusting=True)
