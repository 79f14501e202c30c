"""Controller configuration from YAML (``config/hopper_control.yaml``).

Every error is a :class:`modal_jump.core.config.ConfigError` naming the field, e.g.
``stance.k_y: must be >= 0.0 (got -1.0)``.
"""
from __future__ import annotations

import math
import os

import numpy as np

from ..config import (ConfigError, check_unknown, get_float, get_int, get_section, load_yaml,
                      non_negative, positive)
from .controller import ControlConfig
from .foot_placement import FootPlacementConfig
from .limits import MotorLimits
from .stance_law import StanceLawConfig
from .state_machine import StateMachineConfig

__all__ = ['load_control_config', 'control_config_from_dict', 'DEFAULT_CONTROL_CONFIG',
           'load_quadruped_control_config', 'quadruped_config_from_dict',
           'DEFAULT_QUADRUPED_CONTROL_CONFIG']

#: the repository's gains for the analysis hopper
DEFAULT_CONTROL_CONFIG = os.path.join(os.path.dirname(__file__), '..', '..', '..', 'config',
                                      'hopper_control.yaml')
#: the repository's gains for the planar quadruped (pronk)
DEFAULT_QUADRUPED_CONTROL_CONFIG = os.path.join(os.path.dirname(__file__), '..', '..', '..',
                                                'config', 'quadruped_control.yaml')


def _pair(data, key, where):
    name = f'{where}.{key}'
    v = data.get(key)
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise ConfigError(f'{name}: must be a list of 2 numbers (got {v!r})')
    out = []
    for i, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(float(x)):
            raise ConfigError(f'{name}[{i}]: must be a finite number (got {x!r})')
        out.append(float(x))
    return tuple(out)


def _choice(data, key, where, options, default):
    v = data.get(key, default)
    if v not in options:
        raise ConfigError(f'{where}.{key}: must be one of {", ".join(options)} (got {v!r})')
    return v


def _flag(data, key, where, default):
    v = data.get(key, default)
    if not isinstance(v, bool):
        raise ConfigError(f'{where}.{key}: must be true or false (got {v!r})')
    return v


def quadruped_config_from_dict(s: dict, where: str = 'quadruped'):
    """Validate the ``quadruped:`` section (coordination of 001 §V-E, ``multi_leg.py``)."""
    from .multi_leg import _FLAGS, _NONNEG, _SIGNED, QuadrupedConfig
    check_unknown(s, _NONNEG + _FLAGS + _SIGNED + ('pitch_ref',), where)
    d = QuadrupedConfig()
    kw = {k: non_negative(s, k, where, default=getattr(d, k)) for k in _NONNEG if k in s}
    kw.update({k: _flag(s, k, where, getattr(d, k)) for k in _FLAGS if k in s})
    kw.update({k: None if s[k] is None else get_float(s, k, where) for k in _SIGNED if k in s})
    if 'pitch_ref' in s:
        kw['pitch_ref'] = get_float(s, 'pitch_ref', where, low=-0.5, high=0.5, low_open=True,
                                    high_open=True)
    try:
        return QuadrupedConfig(**kw)
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc


def control_config_from_dict(data: dict, where: str = '') -> ControlConfig:
    """Validate a mapping with sections ``stance``, ``state_machine``, ``foot_placement``,
    ``limits`` (and an optional ``quadruped``) and build a :class:`ControlConfig`.
    """
    pre = f'{where}.' if where else ''
    check_unknown(data, ('stance', 'state_machine', 'foot_placement', 'limits', 'quadruped'),
                  where)
    s = get_section(data, 'stance', where)
    w = pre + 'stance'
    check_unknown(s, ('k_y', 'y_des', 'theta_hat', 'flight_damping'), w)
    stance = StanceLawConfig(k_y=non_negative(s, 'k_y', w),
                             y_des=get_float(s, 'y_des', w, default=0.0, low=-1.5, high=1.5),
                             theta_hat=non_negative(s, 'theta_hat', w, high=1.0),
                             flight_damping=non_negative(s, 'flight_damping', w, default=0.0))
    s = get_section(data, 'state_machine', where)
    w = pre + 'state_machine'
    check_unknown(s, ('touchdown_height', 'takeoff_height', 'touchdown_force', 'takeoff_force',
                      'eps_tau_n', 'min_stance_time', 'min_flight_time', 'debounce'), w)
    td_force = s.get('touchdown_force')
    sm_kw = dict(touchdown_height=get_float(s, 'touchdown_height', w),
                 takeoff_height=get_float(s, 'takeoff_height', w),
                 touchdown_force=math.inf if td_force is None else positive(s, 'touchdown_force', w),
                 takeoff_force=get_float(s, 'takeoff_force', w),
                 eps_tau_n=get_float(s, 'eps_tau_n', w),
                 min_stance_time=non_negative(s, 'min_stance_time', w),
                 min_flight_time=non_negative(s, 'min_flight_time', w),
                 debounce=get_int(s, 'debounce', w, default=1, low=1))
    if sm_kw['takeoff_height'] <= sm_kw['touchdown_height']:
        raise ConfigError(f'{w}.takeoff_height: must be > touchdown_height (hysteresis)')
    if sm_kw['touchdown_force'] <= sm_kw['takeoff_force']:
        raise ConfigError(f'{w}.touchdown_force: must be > takeoff_force (hysteresis)')
    machine = StateMachineConfig(**sm_kw)
    s = get_section(data, 'foot_placement', where)
    w = pre + 'foot_placement'
    check_unknown(s, ('q_nominal', 'k_alpha', 'beta0', 'beta_max', 'takeoff_angle_des',
                      'forward_speed_des', 'gravity', 'gamma', 'tol', 'max_iter',
                      'vz_takeoff_des', 'k_theta_hat', 'theta_hat_max', 'takeoff_velocity'), w)
    beta_max = positive(s, 'beta_max', w, default=0.5, high=1.0)
    fwd = s.get('forward_speed_des')
    vz_des = s.get('vz_takeoff_des')
    fp = FootPlacementConfig(
        q_nominal=_pair(s, 'q_nominal', w),
        k_alpha=get_float(s, 'k_alpha', w, low=-2.0, high=2.0),
        beta0=get_float(s, 'beta0', w, default=0.0, low=-beta_max, high=beta_max),
        beta_max=beta_max,
        takeoff_angle_des=get_float(s, 'takeoff_angle_des', w, default=0.0, low=-1.2, high=1.2),
        forward_speed_des=None if fwd is None else get_float(s, 'forward_speed_des', w),
        gravity=non_negative(s, 'gravity', w, default=9.81),
        gamma=get_float(s, 'gamma', w, default=1.0, low=0.0, low_open=True, high=2.0),
        tol=positive(s, 'tol', w, default=1e-9),
        max_iter=get_int(s, 'max_iter', w, default=50, low=1),
        vz_takeoff_des=None if vz_des is None else positive(s, 'vz_takeoff_des', w, high=5.0),
        k_theta_hat=non_negative(s, 'k_theta_hat', w, default=0.0, high=5.0),
        theta_hat_max=positive(s, 'theta_hat_max', w, default=1.0, high=1.5),
        takeoff_velocity=_choice(s, 'takeoff_velocity', w, ('trunk', 'com'), 'trunk'))
    s = get_section(data, 'limits', where)
    w = pre + 'limits'
    check_unknown(s, ('lower', 'upper', 'max_rate', 'safe_posture'), w)
    lo, hi = np.array(_pair(s, 'lower', w)), np.array(_pair(s, 'upper', w))
    rate, safe = np.array(_pair(s, 'max_rate', w)), np.array(_pair(s, 'safe_posture', w))
    try:
        limits = MotorLimits(lower=lo, upper=hi, max_rate=rate, safe_posture=safe)
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc
    quad = None
    if 'quadruped' in data:
        quad = quadruped_config_from_dict(get_section(data, 'quadruped', where), pre + 'quadruped')
    return ControlConfig(stance=stance, state_machine=machine, foot_placement=fp, limits=limits,
                         quadruped=quad)


def load_control_config(path: str | os.PathLike | None = None) -> ControlConfig:
    """Load and validate ``config/hopper_control.yaml`` (or ``path``)."""
    return control_config_from_dict(load_yaml(path or DEFAULT_CONTROL_CONFIG))


def load_quadruped_control_config(path: str | os.PathLike | None = None) -> ControlConfig:
    """Load ``config/quadruped_control.yaml`` (or ``path``): the per-leg gains plus the
    ``quadruped:`` coordination section (``ControlConfig.quadruped``, required here).
    """
    cfg = control_config_from_dict(load_yaml(path or DEFAULT_QUADRUPED_CONTROL_CONFIG))
    if cfg.quadruped is None:
        raise ConfigError('quadruped: missing section')
    return cfg
