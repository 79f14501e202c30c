"""Validated robot parameters: the 001 hopper and the planar quadruped of 000 §V-B / Fig. 5.

The YAML files ``config/robot_hopper.yaml`` and ``config/robot_quadruped.yaml`` mirror the
schemas (:class:`~modal_jump.core.config.Schema`) section by section (``trunk``, ``leg``,
``actuator``, ``ground``, ``g``); each field declares its unit and allowed range.  Every value is
checked on construction (from YAML or from Python); a bad value raises
:class:`~modal_jump.core.config.ConfigError` naming the file, the field by its dotted path and
the allowed range, e.g. ``robot_hopper.yaml: leg.k1: must be > 0 [N m/rad] (got -2)``.

Joint-limit conventions: ``hip_limits`` / ``knee_limits`` are URDF joint limits (relative hip
angle ``q1`` and relative knee angle ``q3 = q2 - q1``) [rad]; the knee bends forward, so
``q3 < 0`` (thigh forward-down, shank backward-down, 000 Fig. 2).  ``theta_min`` /
``theta_max`` are motor limits in the paper coordinates ``(theta1, theta2)`` of
``(q1, q2)``.

Quadruped lumping: the robot of 000 Fig. 5 has a left/right *pair* of fore legs and one of hind
legs that move together in the sagittal plane.  The planar model lumps each pair into one leg
(``leg.legs_per_pair = 2``): masses, segment inertias, spring stiffnesses and motor inertia /
gains double, geometry stays (``lumped_*`` properties).  This is exact for the sagittal dynamics
as long as the two legs of a pair move identically.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from modal_jump.core.actuator import SeriesElasticActuator
from modal_jump.core.config import (ConfigError, Schema, integer, load_yaml, number, section,
                                    vector)
from modal_jump.core.legs import TwoSegmentLeg
from modal_jump.core.package_data import config_path

__all__ = ['TrunkParams', 'HopperLegParams', 'QuadrupedLegParams', 'ActuatorParams',
           'GroundParams', 'HopperParams', 'QuadrupedParams', 'load_robot', 'robot_from_dict',
           'default_config_path', 'ROBOTS', 'LEGS']

#: legs of each robot, in the order of all joint / motor vectors
LEGS = {'hopper': ('leg',), 'quadruped': ('fore', 'hind')}


def _name(where, key):
    return f'{where}.{key}' if where else key


# ---------------------------------------------------------------------------------------
# sections
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrunkParams(Schema):
    """Trunk rigid body [kg, kg m^2, m].

    ``hip_spacing`` is the distance between the fore and hind hip along the trunk (quadruped
    only; null, the default, for the one-legged hopper); the hips sit symmetrically about the
    trunk centre of mass.
    """

    mass: float = number('kg', gt=0)
    pitch_inertia: float = number('kg m^2', gt=0)
    length: float = number('m', gt=0)
    height: float = number('m', gt=0)
    hip_spacing: float | None = number('m', gt=0, nullable=True)


@dataclass(frozen=True)
class HopperLegParams(Schema):
    """Two-segment leg of the hopper (000 §IV-A geometry: equal segments, masses at the centres).

    ``k1, k2`` [N m/rad] are the hip and pulley springs; ``k1 != k2`` on purpose so that the
    stance mode is not the leg axis for every configuration (001 §IV).
    """

    segment_length: float = number('m', gt=0)
    segment_mass: float = number('kg', gt=0)
    k1: float = number('N m/rad', gt=0)
    k2: float = number('N m/rad', gt=0)
    foot_radius: float = number('m', gt=0)
    hip_limits: tuple = vector(2, 'rad', order='<')
    knee_limits: tuple = vector(2, 'rad', order='<')


@dataclass(frozen=True)
class QuadrupedLegParams(Schema):
    """One *physical* leg of the quadruped (000 §V-B); ``legs_per_pair`` legs are lumped into one
    planar leg (module doc).
    """

    thigh_length: float = number('m', gt=0)
    shank_length: float = number('m', gt=0)
    thigh_mass: float = number('kg', gt=0)
    shank_mass: float = number('kg', gt=0)
    k1: float = number('N m/rad', gt=0)
    k2: float = number('N m/rad', gt=0)
    foot_radius: float = number('m', gt=0)
    hip_limits: tuple = vector(2, 'rad', order='<')
    knee_limits: tuple = vector(2, 'rad', order='<')
    legs_per_pair: int = integer('legs', ge=1, le=4, default=2)


@dataclass(frozen=True)
class ActuatorParams(Schema):
    """Series-elastic actuator of one leg, per motor ``(thigh, pulley)`` (001 §III-B).

    ``motor_inertia`` B [kg m^2], ``kp`` [N m/rad], ``kd`` [N m s/rad], ``theta_min/max`` [rad]
    (paper coordinates), ``torque_max`` [N m].
    """

    motor_inertia: tuple = vector(2, 'kg m^2', gt=0)
    kp: tuple = vector(2, 'N m/rad', gt=0)
    kd: tuple = vector(2, 'N m s/rad', ge=0)
    theta_min: tuple = vector(2, 'rad')
    theta_max: tuple = vector(2, 'rad')
    torque_max: tuple = vector(2, 'N m', gt=0)

    def _cross_check(self, where):
        for i in range(2):
            if not self.theta_min[i] < self.theta_max[i]:
                raise ConfigError(f'{_name(where, "theta_min")}[{i}]: must be < theta_max[{i}] '
                                  f'(got {self.theta_min[i]} >= {self.theta_max[i]})')


@dataclass(frozen=True)
class GroundParams(Schema):
    """Ground contact for the simulators: Coulomb ``friction`` [-], ``restitution`` [-], compliant
    contact ``contact_stiffness`` [N/m] and ``contact_damping`` [N s/m] (001 §VI uses a compliant
    contact model).
    """

    friction: float = number('-', gt=0)
    restitution: float = number('-', ge=0, le=1)
    contact_stiffness: float = number('N/m', gt=0)
    contact_damping: float = number('N s/m', ge=0)


def _actuator_for(legs: int, act: ActuatorParams, K: np.ndarray, scale: float = 1.0
                  ) -> SeriesElasticActuator:
    rep = lambda v: np.tile(np.asarray(v, float), legs)  # noqa: E731  per leg (thigh, pulley)
    return SeriesElasticActuator(B=scale * rep(act.motor_inertia), kp=scale * rep(act.kp),
                                 kd=scale * rep(act.kd), K=np.tile(np.diag(K), legs),
                                 theta_min=rep(act.theta_min), theta_max=rep(act.theta_max),
                                 tau_max=scale * rep(act.torque_max))


# ---------------------------------------------------------------------------------------
# robots
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class HopperParams(Schema):
    """The 001 hopper: two-segment leg (000 §IV-A) on a trunk that translates in x and z."""

    trunk: TrunkParams = section(TrunkParams)
    leg: HopperLegParams = section(HopperLegParams)
    actuator: ActuatorParams = section(ActuatorParams)
    ground: GroundParams = section(GroundParams)
    g: float = number('m/s^2', ge=0, default=9.81)

    name = 'hopper'
    legs = LEGS['hopper']

    def two_segment_leg(self) -> TwoSegmentLeg:
        """The analytic stance model (000 §IV-A) of this hopper."""
        return TwoSegmentLeg(m_t=self.trunk.mass, m_l=self.leg.segment_mass,
                             l=self.leg.segment_length, k1=self.leg.k1, k2=self.leg.k2, g=self.g)

    def stance_leg(self, leg: str = 'leg') -> TwoSegmentLeg:
        """The analytic stance model of ``leg`` (the hopper's only leg, ``'leg'``)."""
        if leg not in self.legs:
            raise ConfigError(f'leg: the hopper has the legs {self.legs} (got {leg!r})')
        return self.two_segment_leg()

    @property
    def stiffness(self) -> np.ndarray:
        """Spring stiffness ``K = diag(k1, k2)`` [N m/rad] in paper coordinates."""
        return np.diag([self.leg.k1, self.leg.k2])

    def make_actuator(self) -> SeriesElasticActuator:
        """Series-elastic actuator of the two motors ``(leg_thigh, leg_pulley)``."""
        return _actuator_for(1, self.actuator, self.stiffness)

    @property
    def total_mass(self) -> float:
        return self.trunk.mass + 2 * self.leg.segment_mass


@dataclass(frozen=True)
class QuadrupedParams(Schema):
    """Planar quadruped of 000 §V-B / Fig. 5: trunk with pitch, fore and hind lumped legs."""

    trunk: TrunkParams = section(TrunkParams)
    leg: QuadrupedLegParams = section(QuadrupedLegParams)
    actuator: ActuatorParams = section(ActuatorParams)
    ground: GroundParams = section(GroundParams)
    g: float = number('m/s^2', ge=0, default=9.81)

    name = 'quadruped'
    legs = LEGS['quadruped']

    def _cross_check(self, where):
        if self.trunk.hip_spacing is None:
            raise ConfigError(f'{_name(where, "trunk.hip_spacing")}: missing value (the '
                              'quadruped has a fore and a hind hip)')

    @property
    def lump(self) -> int:
        return self.leg.legs_per_pair

    def stance_leg(self, leg: str) -> TwoSegmentLeg:
        """Analytic stance model (000 §IV-A) of one lumped planar leg, ``'fore'`` or ``'hind'``.

        The leg carries half the trunk (the controller's per-leg share).  ``TwoSegmentLeg``
        has equal segment masses, so the lumped thigh and shank masses are replaced by their
        mean; it needs thigh length = shank length.

        Raises
        ------
        ConfigError
            Unknown leg, or thigh and shank lengths differ.
        """
        if leg not in self.legs:
            raise ConfigError(f'leg: the quadruped has the legs {self.legs} (got {leg!r})')
        L = self.leg
        if abs(L.thigh_length - L.shank_length) > 1e-12:
            raise ConfigError('leg.shank_length: the analytic two-segment leg needs '
                              f'thigh_length = shank_length (got {L.thigh_length:g}, '
                              f'{L.shank_length:g})')
        K = self.stiffness
        return TwoSegmentLeg(m_t=0.5 * self.trunk.mass,
                             m_l=0.5 * (self.lumped_thigh_mass + self.lumped_shank_mass),
                             l=L.thigh_length, k1=float(K[0, 0]), k2=float(K[1, 1]), g=self.g)

    @property
    def lumped_thigh_mass(self) -> float:
        return self.lump * self.leg.thigh_mass

    @property
    def lumped_shank_mass(self) -> float:
        return self.lump * self.leg.shank_mass

    @property
    def stiffness(self) -> np.ndarray:
        """Lumped spring stiffness of one planar leg ``diag(k1, k2) * legs_per_pair`` [N m/rad]."""
        return self.lump * np.diag([self.leg.k1, self.leg.k2])

    def make_actuator(self) -> SeriesElasticActuator:
        """Actuator of the four lumped motors
        ``(fore_thigh, fore_pulley, hind_thigh, hind_pulley)``;
        inertia, gains and torque limit of a pair are twice those of one physical motor.
        """
        return _actuator_for(2, self.actuator, self.stiffness, scale=float(self.lump))

    @property
    def hip_offsets(self) -> dict:
        """Hip positions in the trunk frame ``{leg: x}`` [m] (fore ahead of the COM)."""
        h = 0.5 * self.trunk.hip_spacing
        return {'fore': h, 'hind': -h}

    @property
    def total_mass(self) -> float:
        return self.trunk.mass + 2 * (self.lumped_thigh_mass + self.lumped_shank_mass)


ROBOTS = {'hopper': HopperParams, 'quadruped': QuadrupedParams}


def default_config_path(robot: str):
    """The packaged ``config/robot_<robot>.yaml`` (:func:`~modal_jump.core.package_data.config_path`).

    Raises
    ------
    ConfigError
        Unknown robot, or the file is in none of the searched directories.
    """
    if robot not in ROBOTS:
        raise ConfigError(f'robot: unknown robot {robot!r} (known: {", ".join(ROBOTS)})')
    return config_path(f'robot_{robot}.yaml')


def robot_from_dict(robot: str, data: Mapping[str, Any], where: str = ''):
    """Validated :class:`HopperParams` / :class:`QuadrupedParams` from a mapping."""
    if robot not in ROBOTS:
        raise ConfigError(f'robot: unknown robot {robot!r} (known: {", ".join(ROBOTS)})')
    data = dict(data)
    declared = data.pop('robot', robot)
    if declared != robot:
        raise ConfigError(f'{_name(where, "robot")}: file describes {declared!r}, not {robot!r}')
    return ROBOTS[robot].from_dict(data, where)


def load_robot(robot: str, path: str | os.PathLike | None = None):
    """Load and validate ``config/robot_<robot>.yaml`` (or ``path``).

    Raises
    ------
    ConfigError
        Unknown robot, unreadable file or a missing / non-physical value (named by dotted path).
    """
    p = default_config_path(robot) if path is None else path
    try:
        return robot_from_dict(robot, load_yaml(p))
    except ConfigError as exc:
        if str(exc).startswith(str(p)):
            raise
        raise ConfigError(f'{p}: {exc}') from None
