"""Construction of the core objects the nodes drive (robot parameters -> models -> controllers).

Glue only: which core classes are built from which configuration files.  No numerics.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

from modal_jump.core.config import ConfigError
from modal_jump.core.package_data import config_path

__all__ = ['BASE_JOINTS', 'state_layout', 'RobotSetup', 'load_setup', 'control_file',
           'RobotControl', 'TakeoffPlanRule', 'uses_common_plan', 'ramp_hops', 'ramp_fraction']


#: the planar base joints of each robot's URDF (``modal_jump/urdf/<robot>.urdf``), in the
#: order of the robot state message (the hopper's trunk does not pitch)
BASE_JOINTS = {'quadruped': ('base_x', 'base_z', 'base_pitch'), 'hopper': ('base_x', 'base_z')}


def state_layout(robot: str, link_names):
    """The :class:`~modal_jump.nodes.inputs.StateLayout` of ``robot``'s state message: the
    link joints ``link_names``, their motors, the base joints of :data:`BASE_JOINTS`.
    """
    from modal_jump.nodes.inputs import StateLayout
    if robot not in BASE_JOINTS:
        raise ConfigError(f'robot: must be one of {sorted(BASE_JOINTS)} (got {robot!r})')
    return StateLayout.of(link_names, BASE_JOINTS[robot])


@dataclass
class RobotSetup:
    robot: str
    params: object                 # HopperParams / QuadrupedParams
    legs: tuple                    # leg names in vector order
    joint_names: tuple             # <leg>_thigh, <leg>_pulley, ...
    hip_offsets: dict              # leg -> hip x in the trunk frame [m]
    control: object                # ControlConfig
    models: dict                   # leg -> StanceModalModel
    foot_radius: float = 0.0       # [m] sphere foot of the robot (point foot of the models)

    @property
    def layout(self):
        """Joint names of the robot state message (:func:`state_layout`)."""
        return state_layout(self.robot, self.joint_names)


def control_file(robot: str, path: str = '') -> str:
    """The controller gains of ``robot``: ``path`` if given (a bare file name that is not a
    file here names a packaged one, e.g. ``quadruped_control_fine_step.yaml``), else the
    packaged ``<robot>_control.yaml`` (``hopper_control.yaml`` for a robot without its own file).
    """
    if path:
        if os.path.basename(path) == path and not os.path.exists(path):
            try:
                return str(config_path(path))
            except ConfigError:
                pass                    # the loader names the missing file
        return path
    try:
        return str(config_path(f'{robot}_control.yaml'))
    except ConfigError:
        return str(config_path('hopper_control.yaml'))


def load_setup(robot: str, robot_config: str = '', control_config: str = '') -> RobotSetup:
    """Load robot parameters and controller configuration; ``ConfigError`` names the field."""
    from modal_jump.core.control import load_control_config
    from modal_jump.core.robots import LEGS, load_robot
    from modal_jump.core.stance import StanceModalModel
    if robot not in LEGS:
        raise ConfigError(f'robot: must be one of {sorted(LEGS)} (got {robot!r})')
    params = load_robot(robot, robot_config or None)
    legs = tuple(LEGS[robot])
    offsets = dict(getattr(params, 'hip_offsets', None) or {leg: 0.0 for leg in legs})
    control = load_control_config(control_file(robot, control_config))
    models = {leg: StanceModalModel(params.stance_leg(leg)) for leg in legs}
    names = tuple(f'{leg}_{j}' for leg in legs for j in ('thigh', 'pulley'))
    foot_radius = float(getattr(params.leg, 'foot_radius', 0.0) or 0.0)
    return RobotSetup(robot, params, legs, names, offsets, control, models, foot_radius)


class RobotControl:
    """All legs' controllers behind one ``step(t, meas_by_leg) -> {leg: MotorCommand}``.

    ``coordination='quadruped'`` (default for two legs): the
    :class:`modal_jump.core.control.QuadrupedController` (001 §V-E: pitch PD and internal
    tension as extra joint torques), gains from the control file's ``quadruped:`` section when
    the core's loader provides one (``ControlConfig.quadruped``), else
    :class:`QuadrupedConfig` defaults with ``hip_offset`` = half the robot's hip spacing.
    ``'independent'``: one :class:`LegController` per leg, nothing coupling them (fallback).
    """

    def __init__(self, setup: RobotSetup, coordination: str = 'quadruped'):
        from modal_jump.core import control
        if coordination not in ('quadruped', 'independent'):
            raise ConfigError(f"coordination: must be 'quadruped' or 'independent' "
                              f'(got {coordination!r})')
        self.legs = setup.legs
        self.leg_controllers = {leg: control.LegController(setup.models[leg], setup.control)
                                for leg in setup.legs}
        self._multi = None
        self.coordination = 'independent'
        multi = getattr(control, 'QuadrupedController', None)
        if (coordination == 'quadruped' and multi is not None
                and set(setup.legs) == {'fore', 'hind'}):
            self._multi = multi(dict(self.leg_controllers), quadruped_config(setup))
            self.coordination = 'quadruped'
        self.limits = setup.control.limits
        # forward-gait ramp (quadruped.ramp_hops): without planners in the controller the
        # core cannot count the common takeoffs itself; the node does (advance_ramp)
        self.ramp_hops = ramp_hops(setup) if self._multi is not None else 0.0
        self.common_takeoffs = 0

    def advance_ramp(self) -> None:
        """One more common takeoff: the stance set point ``y_des`` goes to
        ``ramp_fraction(n)`` of the gains-file value (as ``QuadrupedController._common_plan``
        does when it holds the planners); nothing without a ramp.
        """
        self.common_takeoffs += 1
        if self.ramp_hops > 0:
            self._multi.set_ramp_fraction(ramp_fraction(self.common_takeoffs, self.ramp_hops))

    def event_modal_force(self, leg: str, ev, meas) -> float:
        """``tau_n`` [N m] (001 eq. 20) of ``leg`` at the sample ``meas`` where ``ev`` fired.

        The state machine's value is the one evaluated before the transition: 0 for a
        touchdown (no stance law in flight).  For a touchdown this is the stance law's
        ``tau_n`` at the same sample with ``theta0 := q(TD)`` just set -- about 0 by eq.
        (19), the springs' deflection from the located crossing to the sample.
        """
        if ev.event != 'touchdown' or meas is None:
            return float(ev.modal_force)
        from modal_jump.core.control import Phase
        c = self.leg_controllers[leg]
        if c.phase == Phase.FLIGHT:
            return float(ev.modal_force)
        try:
            return float(c.law_terms(meas).tau_n)
        except (ValueError, ArithmeticError):      # singular leg: as the step's own value
            return float(ev.modal_force)

    def event_normal_force(self, leg: str, ev, meas) -> float:
        """Ground normal force estimate [N] (``core.control.contact``) of ``leg`` at the
        sample ``meas`` where ``ev`` fired: the value the state machine saw, also for a
        push-off forced by the other leg (``sync_push_off``), whose event carries none.
        """
        if meas is None:
            return float(ev.normal_force)
        try:
            m = meas.validate()
            est = self.leg_controllers[leg].contact.estimate(m.q, m.tau, m.trunk_z,
                                                             m.trunk_pitch)
        except (ValueError, ArithmeticError):      # singular leg: as the event's own value
            return float(ev.normal_force)
        return float(est.normal_force)

    def step(self, t: float, meas: dict) -> dict:
        if self._multi is not None:
            return self._multi.step(t, meas)
        return {leg: self.leg_controllers[leg].step(t, meas[leg]) for leg in self.legs}

    def set_touchdown_target(self, leg: str, plan) -> None:
        self.leg_controllers[leg].set_touchdown_target(plan)

    def phases(self) -> dict:
        return {leg: c.phase for leg, c in self.leg_controllers.items()}


def quadruped_config(setup: RobotSetup):
    """Coordination gains: the control file's (if the core loads a ``quadruped`` section),
    else the core defaults with the robot's half hip spacing.
    """
    import dataclasses as _dc
    from modal_jump.core.control import QuadrupedConfig
    given = getattr(setup.control, 'quadruped', None)
    if isinstance(given, QuadrupedConfig):
        return given
    half = max(abs(float(v)) for v in setup.hip_offsets.values()) if setup.hip_offsets else 0.0
    cfg = QuadrupedConfig()
    return _dc.replace(cfg, hip_offset=half) if half > 0 else cfg


def uses_common_plan(setup: RobotSetup) -> bool:
    """True for a fore/hind robot whose control file asks for ``quadruped.common_plan``: one
    touchdown plan per hop, made when the last foot leaves (core ``common_plan.py``).
    """
    quad = getattr(setup.control, 'quadruped', None)
    return bool(getattr(quad, 'common_plan', False)) and set(setup.legs) == {'fore', 'hind'}


def ramp_hops(setup: RobotSetup) -> float:
    """``quadruped.ramp_hops`` [hops] of a common-plan robot (0: no forward-gait ramp)."""
    if not uses_common_plan(setup):
        return 0.0
    return max(0.0, float(getattr(setup.control.quadruped, 'ramp_hops', 0.0) or 0.0))


def ramp_fraction(n: int, hops: float) -> float:
    """Fraction [0, 1] of the forward-gait set points after ``n`` common takeoffs of a ramp
    over ``hops`` (``min(1, n / hops)``; 1 without a ramp).  The one formula of both nodes.
    """
    return 1.0 if hops <= 0 else min(1.0, max(0, int(n)) / float(hops))


class TakeoffPlanRule:
    """Which takeoff event asks for a touchdown plan: the one rule shared by the stance node
    (which waits for the plan of that event before answering the next state) and the
    mode-matching node (which computes it), fed with the same events in the same order.

    * per leg (hopper, ``common=False``): a ``takeoff`` whose hop index differs from the last
      planned one;
    * ``common=True`` (pronk): a ``takeoff`` after which every leg is in flight (the last foot
      left) -- one plan for all legs.

    :meth:`feed` returns the hop index to plan, or None.
    """

    def __init__(self, legs, common: bool = False):
        from modal_jump.core.control import Phase
        self._flight = int(Phase.FLIGHT)
        self.common = bool(common) and len(tuple(legs)) > 1
        self._phase = {leg: None for leg in legs}
        self._last_hop = None

    @classmethod
    def for_setup(cls, setup: RobotSetup) -> 'TakeoffPlanRule':
        return cls(setup.legs, uses_common_plan(setup))

    def feed(self, leg: str, event: str, phase: int, hop_index: int):
        """One phase event (``leg`` as in ``PhaseEvent.leg``, ``phase`` the phase
        entered).  Events without a known leg only count in per-leg mode.
        """
        if leg in self._phase:
            self._phase[leg] = int(phase)
        if event != 'takeoff':
            return None
        if self.common:
            if leg in self._phase and all(p == self._flight for p in self._phase.values()):
                self._last_hop = int(hop_index)
                return int(hop_index)
            return None
        if hop_index == self._last_hop:
            return None
        self._last_hop = int(hop_index)
        return int(hop_index)
