"""Modal-matching jumping controller of 001 §V as a pure core (no rclpy, time passed in).

See ``docs/notes/control.md`` for the API used by the ROS nodes.
"""
from .phases import Phase, PhaseEvent
from .limits import MotorLimits
from .contact import ContactEstimate, ContactEstimator, ground_force_estimate, pitch_rotation
from .state_machine import PhaseStateMachine, StateMachineConfig
from .stance_law import LegSpring, StanceLaw, StanceLawConfig, StanceTerms
from .foot_placement import (FootPlacementConfig, FootPlacementPlanner, ModeInfo, TouchdownPlan,
                             takeoff_angle, touchdown_angle)
from .controller import ControlConfig, LegController, LegMeasurement, MotorCommand
from .config import (control_config_from_dict, load_control_config,
                     load_quadruped_control_config)
from .multi_leg import (Centroid, QuadrupedConfig, QuadrupedController, centroidal_state,
                        trunk_centre_velocity)

__all__ = [
    'Phase', 'PhaseEvent', 'MotorLimits', 'ContactEstimate', 'ContactEstimator',
    'ground_force_estimate', 'pitch_rotation', 'PhaseStateMachine', 'StateMachineConfig',
    'LegSpring', 'StanceLaw', 'StanceLawConfig', 'StanceTerms', 'FootPlacementConfig',
    'FootPlacementPlanner', 'ModeInfo', 'TouchdownPlan', 'takeoff_angle', 'touchdown_angle',
    'ControlConfig', 'LegController', 'LegMeasurement', 'MotorCommand',
    'control_config_from_dict', 'load_control_config', 'QuadrupedConfig', 'QuadrupedController',
    'load_quadruped_control_config', 'Centroid', 'centroidal_state', 'trunk_centre_velocity',
]
