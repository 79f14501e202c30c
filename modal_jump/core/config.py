"""Loading and validating YAML configuration (physical parameters, gains, limits).

Every loader reports the offending field by its dotted name, e.g.
``ConfigError('leg.m_t: must be > 0 (got -1.0)')``.
"""
from __future__ import annotations

import math
import os
from typing import Any, Mapping

import yaml


class ConfigError(ValueError):
    """A configuration value is missing, of the wrong type or non-physical."""


def load_yaml(path: str | os.PathLike) -> dict:
    """Read a YAML mapping; raise :class:`ConfigError` on unreadable or non-mapping files."""
    try:
        with open(path, encoding='utf-8') as fh:
            data = yaml.safe_load(fh)
    except OSError as exc:
        raise ConfigError(f'{path}: cannot read ({exc.strerror})') from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f'{path}: not valid YAML ({exc})') from exc
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: top level must be a mapping')
    return data


def get_section(data: Mapping[str, Any], key: str, where: str = '') -> dict:
    name = f'{where}.{key}' if where else key
    if key not in data:
        raise ConfigError(f'{name}: missing section')
    sec = data[key]
    if not isinstance(sec, dict):
        raise ConfigError(f'{name}: must be a mapping')
    return sec


def get_float(data: Mapping[str, Any], key: str, where: str = '', *,
              default: float | None = None, low: float | None = None,
              high: float | None = None, low_open: bool = False,
              high_open: bool = False) -> float:
    """Fetch a finite float ``data[key]`` within ``[low, high]`` (open ends optional).

    Raises
    ------
    ConfigError
        Naming ``where.key`` when the value is missing, not a number, non-finite or
        out of range.
    """
    name = f'{where}.{key}' if where else key
    if key not in data or data[key] is None:
        if default is None:
            raise ConfigError(f'{name}: missing value')
        value = default
    else:
        value = data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'{name}: must be a number (got {value!r})')
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f'{name}: must be finite (got {value})')
    if low is not None and (value < low or (low_open and value == low)):
        op = '>' if low_open else '>='
        raise ConfigError(f'{name}: must be {op} {low} (got {value})')
    if high is not None and (value > high or (high_open and value == high)):
        op = '<' if high_open else '<='
        raise ConfigError(f'{name}: must be {op} {high} (got {value})')
    return value


def positive(data: Mapping[str, Any], key: str, where: str = '', **kw) -> float:
    """A strictly positive finite float (masses, lengths, stiffnesses)."""
    return get_float(data, key, where, low=0.0, low_open=True, **kw)


def non_negative(data: Mapping[str, Any], key: str, where: str = '', **kw) -> float:
    """A finite float >= 0 (inertias that may vanish, damping)."""
    return get_float(data, key, where, low=0.0, **kw)


def get_int(data: Mapping[str, Any], key: str, where: str = '', *,
            default: int | None = None, low: int | None = None,
            high: int | None = None) -> int:
    name = f'{where}.{key}' if where else key
    value = data.get(key, default)
    if value is None:
        raise ConfigError(f'{name}: missing value')
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f'{name}: must be an integer (got {value!r})')
    if low is not None and value < low:
        raise ConfigError(f'{name}: must be >= {low} (got {value})')
    if high is not None and value > high:
        raise ConfigError(f'{name}: must be <= {high} (got {value})')
    return value


def check_unknown(data: Mapping[str, Any], allowed, where: str = '') -> None:
    """Refuse keys that are not in ``allowed`` (catches typos in config files)."""
    extra = sorted(set(data) - set(allowed))
    if extra:
        name = f'{where}.' if where else ''
        raise ConfigError(f'{name}{extra[0]}: unknown key (allowed: {", ".join(sorted(allowed))})')
