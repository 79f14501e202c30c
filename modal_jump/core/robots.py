"""Validated robot parameters: the 001 hopper and the planar quadruped of 000 §V-B / Fig. 5.

The YAML files ``config/robot_hopper.yaml`` and ``config/robot_quadruped.yaml`` mirror the
dataclasses section by section (``trunk``, ``leg``, ``actuator``, ``ground``, ``g``).  Every
value is checked on construction (from YAML or from Python); a bad value raises
:class:`~modal_jump.core.config.ConfigError` naming the field by its dotted path, e.g.
``leg.k1: must be > 0.0 (got -2.0)``.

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

import dataclasses
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from modal_jump.core.actuator import SeriesElasticActuator
from modal_jump.core.config import (ConfigError, check_unknown, get_float, get_int, load_yaml,
                                    non_negative, positive)
from modal_jump.core.legs import TwoSegmentLeg

__all__ = ['TrunkParams', 'HopperLegParams', 'QuadrupedLegParams', 'ActuatorParams',
           'GroundParams', 'HopperParams', 'QuadrupedParams', 'load_robot', 'robot_from_dict',
           'default_config_path', 'ROBOTS', 'LEGS']

#: legs of each robot, in the order of all joint / motor vectors
LEGS = {'hopper': ('leg',), 'quadruped': ('fore', 'hind')}


# ---------------------------------------------------------------------------------------
# field checks: each returns the converted value or raises ConfigError naming where.key
# ---------------------------------------------------------------------------------------
def _pos(**kw):
    return dict(check=lambda d, k, w: positive(d, k, w, **kw))


def _nonneg(**kw):
    return dict(check=lambda d, k, w: non_negative(d, k, w, **kw))


def _float(**kw):
    return dict(check=lambda d, k, w: get_float(d, k, w, **kw))


def _int(**kw):
    return dict(check=lambda d, k, w: get_int(d, k, w, **kw))


def _pair(ordered: bool = False, **elem):
    """A pair of floats, e.g. per joint ``(thigh, pulley)`` or a range ``(lower, upper)``."""
    def check(d, k, w):
        name = f'{w}.{k}' if w else k
        if k not in d or d[k] is None:
            raise ConfigError(f'{name}: missing value')
        v = d[k]
        if isinstance(v, (str, bytes)) or not hasattr(v, '__len__') or len(v) != 2:
            raise ConfigError(f'{name}: must be a list of 2 numbers (got {v!r})')
        out = tuple(get_float({f'{k}[{i}]': x}, f'{k}[{i}]', w, **elem) for i, x in enumerate(v))
        if ordered and not out[0] < out[1]:
            raise ConfigError(f'{name}: lower must be < upper (got {list(out)})')
        return out
    return dict(check=check)


def _section(cls):
    def check(d, k, w):
        v = d.get(k)
        if isinstance(v, cls):
            return v
        name = f'{w}.{k}' if w else k
        if v is None:
            raise ConfigError(f'{name}: missing section')
        if not isinstance(v, Mapping):
            raise ConfigError(f'{name}: must be a mapping')
        return cls.from_dict(v, name)
    return dict(check=check)


class _Validated:
    """Frozen dataclass whose fields carry a ``check`` in their metadata."""

    _where = ''

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = f.metadata['check']({f.name: getattr(self, f.name)}, f.name, self._where)
            object.__setattr__(self, f.name, value)
        self._cross_check(self._where)

    def _cross_check(self, where: str) -> None:
        """Relations between fields (override)."""

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = ''):
        """Build from a mapping (YAML section); errors name ``where.key``."""
        if not isinstance(data, Mapping):
            raise ConfigError(f'{where or cls.__name__}: must be a mapping')
        fields = dataclasses.fields(cls)
        check_unknown(data, [f.name for f in fields], where)
        kw = {}
        for f in fields:
            if f.name not in data and f.default is not dataclasses.MISSING:
                kw[f.name] = f.default
            else:
                kw[f.name] = f.metadata['check'](data, f.name, where)
        obj = cls.__new__(cls)
        # validate with the dotted prefix, then construct (construction re-checks cheaply)
        for k, v in kw.items():
            object.__setattr__(obj, k, v)
        obj._cross_check(where)
        return cls(**kw)

    def to_dict(self) -> dict:
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.to_dict() if isinstance(v, _Validated) else (
                list(v) if isinstance(v, tuple) else v)
        return out


def _name(where, key):
    return f'{where}.{key}' if where else key


# ---------------------------------------------------------------------------------------
# sections
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrunkParams(_Validated):
    """Trunk rigid body [kg, kg m^2, m].  ``hip_spacing`` (quadruped only, 0 for the hopper) is the
    distance between the fore and hind hip along the trunk; the hips sit symmetrically about the
    trunk centre of mass."""

    mass: float = field(metadata=_pos())
    pitch_inertia: float = field(metadata=_pos())
    length: float = field(metadata=_pos())
    height: float = field(metadata=_pos())
    hip_spacing: float = field(default=0.0, metadata=_nonneg())


@dataclass(frozen=True)
class HopperLegParams(_Validated):
    """Two-segment leg of the hopper (000 §IV-A geometry: equal segments, masses at the centres).

    ``k1, k2`` [N m/rad] are the hip and pulley springs; ``k1 != k2`` on purpose so that the
    stance mode is not the leg axis for every configuration (001 §IV)."""

    segment_length: float = field(metadata=_pos())
    segment_mass: float = field(metadata=_pos())
    k1: float = field(metadata=_pos())
    k2: float = field(metadata=_pos())
    foot_radius: float = field(metadata=_pos())
    hip_limits: tuple = field(metadata=_pair(ordered=True))
    knee_limits: tuple = field(metadata=_pair(ordered=True))


@dataclass(frozen=True)
class QuadrupedLegParams(_Validated):
    """One *physical* leg of the quadruped (000 §V-B); ``legs_per_pair`` legs are lumped into one
    planar leg (module doc)."""

    thigh_length: float = field(metadata=_pos())
    shank_length: float = field(metadata=_pos())
    thigh_mass: float = field(metadata=_pos())
    shank_mass: float = field(metadata=_pos())
    k1: float = field(metadata=_pos())
    k2: float = field(metadata=_pos())
    foot_radius: float = field(metadata=_pos())
    hip_limits: tuple = field(metadata=_pair(ordered=True))
    knee_limits: tuple = field(metadata=_pair(ordered=True))
    legs_per_pair: int = field(default=2, metadata=_int(low=1, high=4))


@dataclass(frozen=True)
class ActuatorParams(_Validated):
    """Series-elastic actuator of one leg, per motor ``(thigh, pulley)`` (001 §III-B).

    ``motor_inertia`` B [kg m^2], ``kp`` [N m/rad], ``kd`` [N m s/rad], ``theta_min/max`` [rad]
    (paper coordinates), ``torque_max`` [N m]."""

    motor_inertia: tuple = field(metadata=_pair(low=0.0, low_open=True))
    kp: tuple = field(metadata=_pair(low=0.0, low_open=True))
    kd: tuple = field(metadata=_pair(low=0.0))
    theta_min: tuple = field(metadata=_pair())
    theta_max: tuple = field(metadata=_pair())
    torque_max: tuple = field(metadata=_pair(low=0.0, low_open=True))

    def _cross_check(self, where):
        for i in range(2):
            if not self.theta_min[i] < self.theta_max[i]:
                raise ConfigError(f'{_name(where, "theta_min")}[{i}]: must be < theta_max[{i}] '
                                  f'(got {self.theta_min[i]} >= {self.theta_max[i]})')


@dataclass(frozen=True)
class GroundParams(_Validated):
    """Ground contact for the simulators: Coulomb ``friction`` [-], ``restitution`` [-], compliant
    contact ``contact_stiffness`` [N/m] and ``contact_damping`` [N s/m] (001 §VI uses a compliant
    contact model)."""

    friction: float = field(metadata=_pos())
    restitution: float = field(metadata=_float(low=0.0, high=1.0))
    contact_stiffness: float = field(metadata=_pos())
    contact_damping: float = field(metadata=_nonneg())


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
class HopperParams(_Validated):
    """The 001 hopper: two-segment leg (000 §IV-A) on a trunk that translates in x and z."""

    trunk: TrunkParams = field(metadata=_section(TrunkParams))
    leg: HopperLegParams = field(metadata=_section(HopperLegParams))
    actuator: ActuatorParams = field(metadata=_section(ActuatorParams))
    ground: GroundParams = field(metadata=_section(GroundParams))
    g: float = field(default=9.81, metadata=_nonneg())

    name = 'hopper'
    legs = LEGS['hopper']

    def two_segment_leg(self) -> TwoSegmentLeg:
        """The analytic stance model (000 §IV-A) of this hopper."""
        return TwoSegmentLeg(m_t=self.trunk.mass, m_l=self.leg.segment_mass,
                             l=self.leg.segment_length, k1=self.leg.k1, k2=self.leg.k2, g=self.g)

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
class QuadrupedParams(_Validated):
    """Planar quadruped of 000 §V-B / Fig. 5: trunk with pitch, fore and hind lumped legs."""

    trunk: TrunkParams = field(metadata=_section(TrunkParams))
    leg: QuadrupedLegParams = field(metadata=_section(QuadrupedLegParams))
    actuator: ActuatorParams = field(metadata=_section(ActuatorParams))
    ground: GroundParams = field(metadata=_section(GroundParams))
    g: float = field(default=9.81, metadata=_nonneg())

    name = 'quadruped'
    legs = LEGS['quadruped']

    def _cross_check(self, where):
        if not self.trunk.hip_spacing > 0.0:
            raise ConfigError(f'{_name(where, "trunk.hip_spacing")}: must be > 0 for the '
                              f'quadruped (got {self.trunk.hip_spacing})')

    @property
    def lump(self) -> int:
        return self.leg.legs_per_pair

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
        inertia, gains and torque limit of a pair are twice those of one physical motor."""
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


def default_config_path(robot: str) -> Path:
    """``config/robot_<robot>.yaml`` of the source tree, else of the installed share directory."""
    if robot not in ROBOTS:
        raise ConfigError(f'robot: unknown robot {robot!r} (known: {", ".join(ROBOTS)})')
    fname = f'robot_{robot}.yaml'
    here = Path(__file__).resolve().parents[2] / 'config' / fname
    candidates = [here, Path(sys.prefix) / 'share' / 'modal_jump' / 'config' / fname]
    prefix = os.environ.get('AMENT_PREFIX_PATH', '')
    candidates += [Path(p) / 'share' / 'modal_jump' / 'config' / fname
                   for p in prefix.split(os.pathsep) if p]
    for c in candidates:
        if c.is_file():
            return c
    return here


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
    p = default_config_path(robot) if path is None else Path(path)
    return robot_from_dict(robot, load_yaml(p))
