"""Schemas of the controller gain files ``config/hopper_control.yaml`` and
``config/quadruped_control.yaml`` (the :class:`~modal_jump.core.config.Schema` style).

Each section mirrors one configuration dataclass of the controller: ``stance`` ->
``StanceLawConfig`` (001 eq. 21-23), ``state_machine`` -> ``StateMachineConfig`` (001 Fig. 3),
``foot_placement`` -> ``FootPlacementConfig`` (001 eq. 18, §V-B), ``limits`` -> ``MotorLimits``,
``quadruped`` -> ``QuadrupedConfig`` (001 §V-E).  "Not set" is an explicit YAML ``null``
(``state_machine.touchdown_force``: force-based touchdown off; ``foot_placement.
forward_speed_des`` / ``vz_takeoff_des``: that set point not used).

Usage::

    from modal_jump.core.control.schema import ControlFile, QuadrupedControlFile
    from modal_jump.core.package_data import config_path
    cfg = ControlFile.load(config_path('hopper_control.yaml')).to_control_config()
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import ConfigError, Schema, choice, flag, integer, number, section, vector

__all__ = ['StanceSchema', 'StateMachineSchema', 'FootPlacementSchema', 'LimitsSchema',
           'QuadrupedSchema', 'ControlFile', 'QuadrupedControlFile']


@dataclass(frozen=True, kw_only=True)
class StanceSchema(Schema):
    """``stance:``: the stance and push-off laws (001 eq. 21-23)."""

    k_y: float = number('N m/rad', ge=0, doc='stiffness of the mode-angle potential, eq. (21)')
    y_des: float = number('rad', ge=-1.5, le=1.5, default=0.0, doc='its equilibrium')
    theta_hat: float = number('rad', ge=0, le=1, doc='push-off switching amplitude, eq. (23)')
    flight_damping: float = number('N m s/rad', ge=0, default=0.0,
                                   doc='flight-phase damping injection')
    flight_damping_lead: float = number('s', ge=0, le=0.005, default=0.002,
                                        doc='lead of the sampled flight law\'s velocity '
                                            '(stance_law.flight_damping_velocity)')
    swing_time: float = number('s', ge=0, le=1, default=0.0,
                               doc='flight command eased from the takeoff command to q_TD; '
                                   '0: a step to q_TD')
    touchdown_sweep_rate: float = number(
        'rad/s', ge=-10, le=10, default=0.0,
        doc='hip command still moving along the swing at this rate at the predicted touchdown '
            '(reaching q_TD then; with swing_time > 0, quadruped: the prediction is made at '
            'the common takeoff); 0: at rest in q_TD')


@dataclass(frozen=True, kw_only=True)
class StateMachineSchema(Schema):
    """``state_machine:``: flight -> stance -> push-off transitions (001 Fig. 3, eq. 20)."""

    touchdown_height: float = number('m', doc='foot height that counts as touchdown')
    takeoff_height: float = number('m', doc='foot clearly off the ground (hysteresis)')
    touchdown_force: float | None = number('N', gt=0, nullable=True,
                                           doc='force-based touchdown; null: off')
    takeoff_force: float = number('N', doc='estimated normal force that counts as zero')
    eps_tau_n: float = number('N m', doc='push-off threshold on tau_n, eq. (20)')
    min_stance_time: float = number('s', ge=0)
    min_flight_time: float = number('s', ge=0)
    debounce: int = integer('samples', ge=1, default=1)
    touchdown_rise_speed: float | None = number(
        'm/s', ge=0, nullable=True, default=None,
        doc='touchdown by height only while the foot rises slower than this; null: off')
    push_off_phase: float | None = number(
        'rad', gt=0, lt=math.pi, nullable=True, default=None,
        doc='also push off once the phase atan2(omega tau_n, d tau_n/dt) of the modal '
            'oscillation reaches this (pi/2: the peak of tau_n), with tau_n above '
            'eps_tau_n / 2; null: off')
    eps_tau_n_taper: float = number(
        '1/rad^2', ge=0, le=100, default=0.0,
        doc='threshold scheduled on the target takeoff angle, '
            'eps_tau_n / (1 + taper alpha_des^2); 0: constant')

    def _cross_check(self, where):
        pre = f'{where}.' if where else ''
        if not self.takeoff_height > self.touchdown_height:
            raise ConfigError(f'{pre}takeoff_height: must be > touchdown_height (hysteresis; '
                              f'got {self.takeoff_height:g} <= {self.touchdown_height:g})')
        if self.touchdown_force is not None and not self.touchdown_force > self.takeoff_force:
            raise ConfigError(f'{pre}touchdown_force: must be > takeoff_force (hysteresis; '
                              f'got {self.touchdown_force:g} <= {self.takeoff_force:g})')


@dataclass(frozen=True, kw_only=True)
class FootPlacementSchema(Schema):
    """``foot_placement:``: modal matching of the touchdown configuration (001 eq. 18) and the
    repetitive angle-of-attack law (001 §V-B).
    """

    q_nominal: tuple = vector(2, 'rad', doc='configuration kept in the matching nullspace')
    k_alpha: float = number('-', ge=-2, le=2, doc='repetitive beta law gain (signed)')
    k_alpha_p: float = number('-', ge=-2, le=2, default=0.0,
                              doc='proportional term of the beta law; 0: the integral law of 001')
    k_alpha_taper: float = number('1/rad', ge=0, le=20, default=0.0,
                                  doc='beta gains / (1 + taper |alpha_des|); 0: constant gains')
    beta0: float = number('rad', default=0.0, doc='initial angle of attack, |beta0| <= beta_max')
    beta_max: float = number('rad', gt=0, le=1, default=0.5, doc='|beta| clamp')
    takeoff_angle_des: float = number('rad', ge=-1.2, le=1.2, default=0.0,
                                      doc='alpha_v,TO^des')
    forward_speed_des: float | None = number('m/s', nullable=True,
                                             doc='alternative set point; null: not used')
    gravity: float = number('m/s^2', ge=0, default=9.81)
    gamma: float = number('-', gt=0, le=2, default=1.0, doc='matching step factor')
    tol: float = number('rad', gt=0, default=1e-9, doc='matching tolerance')
    max_iter: int = integer('iterations', ge=1, default=50)
    vz_takeoff_des: float | None = number('m/s', gt=0, le=5, nullable=True,
                                          doc='apex regulation set point; null: off')
    k_theta_hat: float = number('rad s/m', ge=0, le=5, default=0.0,
                                doc='apex regulation gain on theta_hat')
    k_theta_hat_p: float = number('rad s/m', ge=0, le=5, default=0.0,
                                  doc='proportional term of the theta_hat law; 0: integral only')
    theta_hat_p_fade: tuple = vector(2, 'rad', ge=0, le=1.5, order='<', default=(1.2, 1.5),
                                     doc='k_theta_hat_p full up to |alpha_des| = a0, 0 from a1')
    theta_hat_max: float = number('rad', gt=0, le=1.5, default=1.0,
                                  doc='clamp of the regulated theta_hat')
    takeoff_velocity: str = choice('trunk', 'com', default='trunk',
                                   doc='velocity whose angle is alpha_v,TO (trunk or centre of mass)')

    def _cross_check(self, where):
        if abs(self.beta0) > self.beta_max:
            pre = f'{where}.' if where else ''
            raise ConfigError(f'{pre}beta0: must be in [-beta_max, beta_max] = '
                              f'[{-self.beta_max:g}, {self.beta_max:g}] [rad] '
                              f'(got {self.beta0:g})')


@dataclass(frozen=True, kw_only=True)
class LimitsSchema(Schema):
    """``limits:``: the motor command box, rate limit and safe posture (per motor)."""

    lower: tuple = vector(2, 'rad')
    upper: tuple = vector(2, 'rad')
    max_rate: tuple = vector(2, 'rad/s', gt=0)
    safe_posture: tuple = vector(2, 'rad', doc='command before the first valid measurement')

    def _cross_check(self, where):
        pre = f'{where}.' if where else ''
        for i in range(2):
            if not self.upper[i] > self.lower[i]:
                raise ConfigError(f'{pre}upper[{i}]: must be > lower[{i}] '
                                  f'(got {self.upper[i]:g} <= {self.lower[i]:g})')
            if not self.lower[i] <= self.safe_posture[i] <= self.upper[i]:
                raise ConfigError(f'{pre}safe_posture[{i}]: must be in [lower, upper] = '
                                  f'[{self.lower[i]:g}, {self.upper[i]:g}] [rad] '
                                  f'(got {self.safe_posture[i]:g})')


@dataclass(frozen=True, kw_only=True)
class QuadrupedSchema(Schema):
    """``quadruped:``: coordination of both lumped legs (001 §V-E, ``multi_leg.py``)."""

    hip_offset: float = number('m', gt=0, default=0.15, doc='half the hip spacing')
    trunk_mass: float = number('kg', gt=0, default=1.2, doc='controller model of the trunk')
    trunk_inertia: float = number('kg m^2', gt=0, default=1.25e-2)
    moment_feedforward: bool = flag(default=False, doc='001 §V-E wrench distribution')
    momentum_gain: float = number('1/s', ge=0, default=0.0, doc='k_L on the angular momentum')
    k_pitch: float = number('N m/rad', ge=0, default=4.0)
    d_pitch: float = number('N m s/rad', ge=0, default=0.2)
    pitch_ref: float = number('rad', gt=-0.5, lt=0.5, default=0.0)
    tension_gain: float = number('-', ge=0, default=1.0)
    max_extra_force: float = number('N', ge=0, default=20.0)
    single_leg_gain: float = number('-', ge=0, default=1.0)
    common_velocity: bool = flag(default=False)
    stance_pitch_compensation: bool = flag(default=False)
    sync_touchdown: bool = flag(default=False)
    max_length_offset: float = number('m', ge=0, default=0.03)
    sync_push_off: bool = flag(default=False)
    common_plan: bool = flag(default=False)
    ramp_hops: float = number('hops', ge=0, default=0.0, doc='forward-gait ramp; 0: off')
    min_takeoff_vz: float | None = number('m/s', nullable=True,
                                          doc='slower upward takeoffs keep beta; null: off')
    k_alpha_p: float = number('-', default=0.0, doc='proportional term of the common beta law')
    steady_hops: float = number('hops', ge=0, default=0.0,
                                doc='common plans after which the steady beta-law gains act; 0: off')
    k_alpha_steady: float = number('-', default=0.0,
                                   doc='integral gain of the common beta law after steady_hops')
    k_alpha_p_steady: float = number('-', default=0.0,
                                     doc='proportional term of the common beta law after steady_hops')
    feedback_hops: float = number('hops', ge=0, default=0.0,
                                  doc='common plans after which the hop-to-hop feedback acts; 0: off')
    washout_rate: float = number('-', gt=0, le=1, default=0.1,
                                 doc='per-hop weight of the running mean of the hop-to-hop state')
    k_vx_beta: float = number('rad s/m', default=0.0, doc='common beta on the vx deviation')
    k_pitch_beta: float = number('rad/rad', default=0.0,
                                 doc='differential beta (fore +, hind -) on the pitch deviation')
    k_rate_beta: float = number('rad s/rad', default=0.0,
                                doc='differential beta on the pitch-rate deviation')
    k_vz_push: float = number('rad s/m', default=0.0,
                              doc='push-off amplitude on the takeoff-vz deviation')
    beta_feedback_limit: float = number('rad', ge=0, default=0.1)
    push_feedback_limit: float = number('rad', ge=0, default=0.05)
    k_touchdown_speed: float = number('rad s/m', ge=0, default=0.0,
                                      doc='push-off amplitude from the touchdown speed; 0: off')
    touchdown_speed_ref: float = number('m/s', ge=0, default=0.6)
    push_off_limit: float = number('rad', ge=0, default=0.2)


@dataclass(frozen=True, kw_only=True)
class ControlFile(Schema):
    """A controller gains file (``hopper_control.yaml``); ``quadruped:`` is optional."""

    stance: StanceSchema = section(StanceSchema)
    state_machine: StateMachineSchema = section(StateMachineSchema)
    foot_placement: FootPlacementSchema = section(FootPlacementSchema)
    limits: LimitsSchema = section(LimitsSchema)
    quadruped: QuadrupedSchema | None = section(QuadrupedSchema, optional=True)

    def to_control_config(self):
        """The controller's :class:`~modal_jump.core.control.controller.ControlConfig`.

        ``state_machine.touchdown_force: null`` becomes ``inf`` (the state machine's "off").
        """
        from .controller import ControlConfig
        from .foot_placement import FootPlacementConfig
        from .limits import MotorLimits
        from .multi_leg import QuadrupedConfig
        from .stance_law import StanceLawConfig
        from .state_machine import StateMachineConfig
        sm = self.state_machine.to_dict()
        for key in ('touchdown_force', 'touchdown_rise_speed'):
            if sm[key] is None:
                sm[key] = math.inf
        fp = self.foot_placement.to_dict()
        fp['q_nominal'] = tuple(fp['q_nominal'])
        limits = MotorLimits(**{k: np.array(v) for k, v in self.limits.to_dict().items()})
        quad = None if self.quadruped is None else QuadrupedConfig(**self.quadruped.to_dict())
        return ControlConfig(stance=StanceLawConfig(**self.stance.to_dict()),
                             state_machine=StateMachineConfig(**sm),
                             foot_placement=FootPlacementConfig(**fp), limits=limits,
                             quadruped=quad)


@dataclass(frozen=True, kw_only=True)
class QuadrupedControlFile(ControlFile):
    """``quadruped_control.yaml``: the per-leg gains plus the required ``quadruped:`` section."""

    quadruped: QuadrupedSchema = section(QuadrupedSchema)

