# Gains of the modal-matching jumping controller (001 §V) for the planar quadruped
# (config/robot_quadruped.yaml), pronking with both lumped legs.  Loaded by
# modal_jump.core.control.load_quadruped_control_config(); every value is validated and a bad
# one raises ConfigError naming the field.  Sections stance .. limits are per leg (as in
# hopper_control.yaml); quadruped: is the coordination of 001 §V-E (multi_leg.py).
# How these numbers were found, what they do and what does not work yet: docs/notes/quadruped.md
# (bridge, 0-8 cm drops: 60 s of pronking forward at +0.30 m/s over the last 30 s, no fall,
# |pitch| < 8 deg).  The forward-gait values come from a CMA-ES search in the bridge that
# scored survival and speed under a random hop-to-hop disturbance (notes, "Forward gait",
# item 7), then a random search around it with the hop-to-hop feedback acting from inside the
# ramp (item 8).  The gait is marginal: under a random per-hop disturbance of 0.003 rad it
# survives 60 s in 3 of 6 runs (the 0.26 m/s set of item 7: 6 of 6).  These gains are for the
# bridge's default 1 ms physics step (at 2-8 substeps the gait falls); for the converged
# physics (8 substeps) use quadruped_control_fine_step.yaml (+0.22 m/s; notes, item 9).
stance:
  k_y: 5.0            # [N m/rad] mode-angle potential, 001 eq. (21)
  y_des: 0.255        # [rad] in the world frame (quadruped.stance_pitch_compensation); leans the
                      # stance forward (forward gait, with takeoff_angle_des; reached over quadruped.ramp_hops)
  theta_hat: 0.147    # [rad] push-off amplitude, 001 eq. (23), before the touchdown-speed law
  flight_damping: 0.01  # [N m s/rad] flight damping injection; 0.03 excites the 170 rad/s leg mode
  swing_time: 0.047   # [s] flight command eased from the takeoff command to q_TD (not in 001): a step
                      # drags a foot that still carries load when the takeoff is declared (notes)
  flight_damping_lead: 0.0  # [s] the sampled flight law's lead (stance_law.flight_damping_velocity):
                            # this gait is tuned without it (with 0.002 s it falls at 13-16 s)
state_machine:
  touchdown_height: 0.002
  takeoff_height: 0.01
  touchdown_force: null
  takeoff_force: 0.5
  eps_tau_n: 0.3
  min_stance_time: 0.02
  min_flight_time: 0.02
  debounce: 1
  touchdown_rise_speed: 0.0  # [m/s] a foot rising through the touchdown margin (skimming the ground
                             # after a takeoff) is still in flight (not in 001)
foot_placement:
  q_nominal: [0.4, -0.4]    # [rad] matched touchdown q_TD = (0.539, -0.281) for a vertical mode
  k_alpha: -0.35            # [-] beta law; negative: d alpha_TO / d beta = -1.8 .. -3.2 on this gait
                            # (early push-off; notes, "Late push-off")
  beta0: 0.0
  beta_max: 0.8             # [rad] the forward gait runs at beta ~0.6 (0.5 clamped it)
  takeoff_angle_des: 0.471  # [rad] trunk-centre takeoff angle (+0.30 m/s; the COM leaves lower)
  forward_speed_des: null
  gravity: 9.81
  gamma: 1.0
  tol: 1.0e-9
  max_iter: 50
limits:
  lower: [-1.5, -2.0]
  upper: [2.0, 1.5]
  max_rate: [40.0, 40.0]
  safe_posture: [0.4, -0.4]
quadruped:
  hip_offset: 0.15            # [m] half the hip spacing (robot_quadruped.yaml)
  trunk_mass: 1.2             # [kg] controller model, centroidal terms
  trunk_inertia: 0.0125       # [kg m^2]
  moment_feedforward: true    # 001 §V-E wrench distribution about the whole-body COM
  momentum_gain: 93.0         # [1/s] k_L on the whole-body angular momentum
  k_pitch: 3.6                # [N m/rad] pitch stiffness (alone, without the rest of this set,
                              # 4 made the gait worse; notes)
  d_pitch: 0.0                # [N m s/rad] unused with momentum_gain > 0
  pitch_ref: 0.008            # [rad]
  tension_gain: 1.0           # [-]
  max_extra_force: 20.0       # [N]
  single_leg_gain: 1.0        # [-]
  common_velocity: true       # planners: trunk-centre velocity (same flight for both legs)
  stance_pitch_compensation: true
  sync_touchdown: true        # leg lengths -+ d sin(pitch) along the matching nullspace
  max_length_offset: 0.03     # [m]
  sync_push_off: false
  common_plan: true           # one beta / one q_TD for both legs, planned when the last foot leaves
  ramp_hops: 86               # [hops] y_des and takeoff_angle_des grow from 0 over the first 86 hops
                              # (both at once from a drop falls in the first hop; notes)
  min_takeoff_vz: 0.2         # [m/s] a takeoff slower upward (a foot bouncing off in a landing)
                              # plans without a step of the beta law (its angle is meaningless)
  k_alpha_p: -0.3             # [-] proportional term of the beta law (PI): damps the ~9-hop
                              # oscillation of the takeoff angle that the integral law alone leaves
  steady_hops: 96             # [hops] from the 96th common plan on (10 after the ramp) the beta
  k_alpha_steady: -0.39       # [-]    law runs with these gains: with the ramp's, the takeoff
  k_alpha_p_steady: -0.4      # [-]    angle oscillates with a ~9-hop period (notes, item 6)
  feedback_hops: 29           # [hops] hop-to-hop feedback from the 29th common takeoff on (inside
                              # the ramp; without it this set falls at 24.5 s; notes, item 8):
                              # deviations
  washout_rate: 0.043         # [-]    of the common-takeoff state from its running mean (this
  k_vx_beta: 0.17             # [rad s/m]    weight per hop) add a common beta (vx), a
  k_pitch_beta: 0.02          # [rad/rad]    differential beta (pitch, rate; fore +, hind -)
  k_rate_beta: 0.067          # [rad s/rad]  and a push-off term (vz) (notes, items 7 and 8)
  k_vz_push: 0.212            # [rad s/m]
  beta_feedback_limit: 0.1    # [rad]
  push_feedback_limit: 0.05   # [rad]
  k_touchdown_speed: 0.21     # [rad s/m] push-off amplitude theta_hat + k (v_ref - |vz_TD|), same
  touchdown_speed_ref: 0.57   # [m/s]     stance: a drop's fast landing pushes less (8 cm drops)
  push_off_limit: 0.2         # [rad]
