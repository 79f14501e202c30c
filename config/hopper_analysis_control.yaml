# Gains of the modal-matching jumping controller (001 §V) for the forward cycle of the analysis
# hopper (config/robot_hopper_analysis.yaml), the defaults of `modal-jump hop` and `poincare`.
# Loaded by modal_jump.core.control.load_control_config(path); every value is validated.
# How these numbers were found and what they do: docs/notes/control.md ("Forward cycle").
stance:
  k_y: 7.5            # [N m/rad] stiffness of the mode-angle potential, 001 eq. (21)
  y_des: 0.0          # [rad] its equilibrium (symmetric TD/TO directions, 001 §V-C)
  theta_hat: 0.08     # [rad] push-off switching amplitude, 001 eq. (23): the first hop's
                      # (then the apex regulation, foot_placement.vz_takeoff_des)
  flight_damping: 0.03  # [N m s/rad] flight-phase damping injection (not in 001)
state_machine:
  touchdown_height: 0.002   # [m] foot height that counts as touchdown
  takeoff_height: 0.01      # [m] foot clearly off the ground (hysteresis)
  touchdown_force: null     # [N] force-based touchdown off (flight force estimate is unreliable)
  takeoff_force: 0.5        # [N] estimated normal force that counts as zero
  eps_tau_n: 5.7            # [N m] push-off threshold on tau_n, 001 eq. (20), at alpha_des = 0
  eps_tau_n_taper: 1.0      # [1/rad^2] ... / (1 + taper alpha_des^2): 5.46 at 12 deg, 4.79 at 25
  push_off_phase: 1.05      # [rad] ... or at the modal phase 60 deg, if that comes first
                            # (a late threshold: a low hop, a model that reads tau_n low)
  min_stance_time: 0.02     # [s]
  min_flight_time: 0.02     # [s]
  debounce: 1
foot_placement:
  q_nominal: [0.4, -0.4]    # [rad] configuration kept in the matching nullspace
  k_alpha: 0.53             # [-] repetitive beta law gain, 001's sign (k_alpha > 0), at alpha_des = 0
  k_alpha_p: 0.0            # [-] proportional term of the beta law (0: 001's integral law)
  k_alpha_taper: 3.8        # [1/rad] beta gains / (1 + taper |alpha_des|): 0.30 at 10 deg, 0.20 at 25
  beta0: 0.0                # [rad]
  beta_max: 1.0             # [rad] (25 deg forward needs beta ~ 38 deg)
  takeoff_angle_des: 0.0    # [rad] alpha_v,TO^des
  forward_speed_des: null   # [m/s] alternative set point: alpha_des = atan2(V, vz_TO)
  vz_takeoff_des: 1.41      # [m/s] apex regulation: vertical takeoff speed (001 Fig. 8: 1.41)
  k_theta_hat: 0.1          # [rad s/m] gain of the theta_hat law (integral)
  k_theta_hat_p: 0.2        # [rad s/m] its proportional term: damps the slow leg mode at 0-15 deg
  theta_hat_p_fade: [0.262, 0.349]  # [rad] ... full up to 15 deg, off from 20 deg (period-2 mode)
  theta_hat_max: 1.0        # [rad] |theta_hat| clamp
  takeoff_velocity: com     # alpha_v,TO of the centre of mass (the trunk's swings with the leg)
  gravity: 9.81             # [m/s^2]
  gamma: 1.0
  tol: 1.0e-9               # [rad]
  max_iter: 50
limits:
  lower: [-1.5, -2.0]       # [rad] motor command box (inside the actuator limits of robot_hopper.yaml)
  upper: [2.0, 1.5]
  max_rate: [40.0, 40.0]    # [rad/s]
  safe_posture: [0.4, -0.4] # [rad] command before the first valid measurement
