# A non-modal variant of the analysis hopper (config/robot_hopper_analysis.yaml) for
# `modal-jump compare` (docs/notes/comparison.md): the same robot with k2 / k1 = 2 instead of
# the matched k2 = k1 of 000 Problem 1, so the stance eigenvectors are no longer the leg axis
# and turn with the configuration.  k1 + k2 = 36 N m/rad as in the modal leg.
# Loaded by modal_jump.core.robots.load_robot('hopper', config_path('robot_hopper_nonmodal.yaml')).
# Schema: modal_jump.core.robots.HopperParams; unknown keys are refused.
robot: hopper
g: 9.81
trunk:
  mass: 1.0               # m_t [kg]
  pitch_inertia: 2.0e-3   # [kg m^2] only for the URDF (the trunk does not rotate)
  length: 0.12            # [m] box for visual / collision
  height: 0.05            # [m]
leg:
  segment_length: 0.15    # l [m], thigh = shank
  segment_mass: 0.05      # m_l [kg] each, light as 000 §IV-A asks (m_l << m_t)
  k1: 12.0                # hip spring [N m/rad]
  k2: 24.0                # pulley spring [N m/rad]; k2 / k1 = 2: the stance eigenvectors turn over the workspace
  foot_radius: 0.01       # [m] sphere at the shank tip (point foot)
  hip_limits: [-1.6, 1.6]     # URDF leg_hip = q1 [rad]
  knee_limits: [-2.9, -0.05]  # URDF leg_knee = q2 - q1 [rad]; knee bends forward, never straight
actuator:                 # per motor (thigh, pulley), 001 §III-B
  motor_inertia: [1.0e-3, 1.0e-3]   # B [kg m^2]
  # sqrt((kp + k) / B) ~ 320 rad/s vs. stance modes ~ 15-30 rad/s: the motor settles >10x faster
  # (singular perturbation, eps = 1/kp = 0.01 rad/Nm); omega dt = 0.32 at 1 kHz
  kp: [100.0, 100.0]      # [N m/rad]
  kd: [0.5, 0.5]          # [N m s/rad], damping ratio ~0.8
  theta_min: [-2.5, -3.0] # [rad] motor limits in paper coordinates (theta1, theta2)
  theta_max: [2.5, 2.0]
  torque_max: [8.0, 8.0]  # [N m]
ground:
  friction: 1.0
  restitution: 0.0
  contact_stiffness: 30000.0 # [N/m] ~0.4 mm sag under the weight
  contact_damping: 300.0   # [N s/m] about critical for the robot mass
