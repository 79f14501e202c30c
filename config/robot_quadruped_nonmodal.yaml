# A non-modal variant of the planar quadruped (config/robot_quadruped.yaml) for
# `modal-jump compare` (docs/notes/comparison.md): the same robot with k2 / k1 = 2 instead of
# the matched k1 = k2 of 000 §V-B (same k1 + k2).  The pybullet bridge takes the springs from
# this file and masses and geometry from modal_jump/urdf/quadruped.urdf (the same as here).
# Schema: modal_jump.core.robots.QuadrupedParams.
robot: quadruped
g: 9.81
trunk:
  mass: 1.2               # "about 1.2 kg" (000 §V-B) [kg]
  pitch_inertia: 1.25e-2  # [kg m^2] uniform box 0.35 m x 0.05 m: m (a^2 + b^2) / 12
  length: 0.35            # [m]
  height: 0.05            # [m]
  hip_spacing: 0.30       # [m] fore hip at +0.15 m, hind hip at -0.15 m from the trunk COM
leg:
  thigh_length: 0.10      # [m]
  shank_length: 0.10      # [m]
  thigh_mass: 0.06        # "about 0.06 kg" (000 §V-B) [kg]
  shank_mass: 0.04        # "about 0.04 kg" [kg]
  k1: 1.3333333333333333  # [N m/rad] k2/k1 = 2 with the k1 + k2 of robot_quadruped.yaml
  k2: 2.6666666666666667
  foot_radius: 0.01       # [m]
  hip_limits: [-1.6, 1.6]     # URDF <leg>_hip = q1 [rad]
  knee_limits: [-2.9, -0.05]  # URDF <leg>_knee = q2 - q1 [rad]; knee bends forward
  legs_per_pair: 2
actuator:                 # per physical motor (thigh, pulley), 001 §III-B
  motor_inertia: [5.0e-4, 5.0e-4]   # B [kg m^2]
  # sqrt((kp + k) / B) ~ 320 rad/s, >10x the leg modes; eps = 1/kp = 0.02 rad/Nm
  kp: [50.0, 50.0]        # [N m/rad]
  kd: [0.25, 0.25]        # [N m s/rad], damping ratio ~0.8
  theta_min: [-2.5, -3.0] # [rad] (theta1, theta2)
  theta_max: [2.5, 2.0]
  torque_max: [4.0, 4.0]  # [N m]
ground:
  friction: 1.0
  restitution: 0.0
  contact_stiffness: 30000.0 # [N/m]
  contact_damping: 300.0   # [N s/m]
