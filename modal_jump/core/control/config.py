"""Controller configuration from YAML (``config/hopper_control.yaml`` and the other gain files).

The files are validated by the schemas of :mod:`modal_jump.core.control.schema` (one
:class:`~modal_jump.core.config.Schema` style for every YAML file of the package) and located by
:func:`modal_jump.core.package_data.config_path`.  Every error is a
:class:`~modal_jump.core.config.ConfigError` naming the file, the field and its allowed range,
e.g. ``hopper_control.yaml: stance.k_y: must be >= 0 [N m/rad] (got -1)``.
"""
from __future__ import annotations

import os

from ..package_data import config_path
from .controller import ControlConfig
from .schema import ControlFile, QuadrupedControlFile, QuadrupedSchema

__all__ = ['load_control_config', 'control_config_from_dict', 'load_quadruped_control_config',
           'quadruped_config_from_dict']


def control_config_from_dict(data: dict, where: str = '') -> ControlConfig:
    """Validate a mapping with sections ``stance``, ``state_machine``, ``foot_placement``,
    ``limits`` (and an optional ``quadruped``) and build a :class:`ControlConfig`.
    """
    return ControlFile.from_dict(data, where).to_control_config()


def quadruped_config_from_dict(data: dict, where: str = 'quadruped'):
    """Validate the ``quadruped:`` section (coordination of 001 §V-E, ``multi_leg.py``)."""
    from .multi_leg import QuadrupedConfig
    return QuadrupedConfig(**QuadrupedSchema.from_dict(data, where).to_dict())


def load_control_config(path: str | os.PathLike | None = None) -> ControlConfig:
    """Load and validate the packaged ``hopper_control.yaml`` (or ``path``)."""
    return ControlFile.load(path or config_path('hopper_control.yaml')).to_control_config()


def load_quadruped_control_config(path: str | os.PathLike | None = None) -> ControlConfig:
    """Load the packaged ``quadruped_control.yaml`` (or ``path``): the per-leg gains plus the
    ``quadruped:`` coordination section (``ControlConfig.quadruped``, required here).
    """
    return QuadrupedControlFile.load(
        path or config_path('quadruped_control.yaml')).to_control_config()
