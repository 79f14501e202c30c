# Gains of the modal-matching jumping controller (001 §V) for the planar quadruped
# (config/robot_quadruped.yaml) on the converged physics: the bridge at
# sim_bridge.sim.ENERGY_SUBSTEPS = 8 physics steps per 1 ms control period (BridgeSim(...,
# substeps=8), the bridge node's parameter substeps:=8).  The layout and every field are those of
# quadruped_control.yaml (the gains for the default 1 ms physics step); the forward-gait values
# differ.  Loaded by modal_jump.core.control.load_quadruped_control_config(path); every value is
# validated and a bad one raises ConfigError naming the field.
# Measured (docs/notes/quadruped.md, "Forward gait", item 9): at 8 and 16 substeps, 0-8 cm
# drops, 60 s of pronking forward at +0.22 m/s over the last 30 s, no fall, |pitch| < 7.5 deg;
# eta 1.905-1.915 (8 -> 16 substeps: < 0.5 %); 6 of 6 runs survive a random per-hop
# disturbance of 0.005 rad.  It also runs at 1 and 2 substeps (+0.19 / +0.20 m/s) and falls at
# 4 (25.4 s).  The values come from a CMA-ES search at 8 substeps that scored survival and
# speed from 0, 4 and 8 cm drops under a 0.002 rad per-hop disturbance.
stance:
  k_y: 5.0            # [N m/rad] mode-angle potential, 001 eq. (21)
  y_des: 0.239        # [rad] in the world frame (quadruped.stance_pitch_compensation); leans the
                      # stance forward (forward gait, with takeoff_angle_des; reached over quadruped.ramp_hops)
  theta_hat: 0.128    # [rad] push-off amplitude, 001 eq. (23), before the touchdown-speed law
  flight_damping: 0.01  # [N m s/rad] flight damping injection; 0.03 excites the 170 rad/s leg mode
  swing_time: 0.044   # [s] flight command eased from the takeoff command to q_TD (not in 001): a step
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
  takeoff_angle_des: 0.387  # [rad] trunk-centre takeoff angle (+0.22 m/s; the COM leaves lower)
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
  momentum_gain: 75.0         # [1/s] k_L on the whole-body angular momentum
  k_pitch: 3.0                # [N m/rad] pitch stiffness
  d_pitch: 0.0                # [N m s/rad] unused with momentum_gain > 0
  pitch_ref: -0.013           # [rad]
  tension_gain: 1.0           # [-]
  max_extra_force: 20.0       # [N]
  single_leg_gain: 1.0        # [-]
  common_velocity: true       # planners: trunk-centre velocity (same flight for both legs)
  stance_pitch_compensation: true
  sync_touchdown: true        # leg lengths -+ d sin(pitch) along the matching nullspace
  max_length_offset: 0.03     # [m]
  sync_push_off: false
  common_plan: true           # one beta / one q_TD for both legs, planned when the last foot leaves
  ramp_hops: 93               # [hops] y_des and takeoff_angle_des grow from 0 over the first 93 hops
                              # (both at once from a drop falls in the first hop; notes)
  min_takeoff_vz: 0.2         # [m/s] a takeoff slower upward (a foot bouncing off in a landing)
                              # plans without a step of the beta law (its angle is meaningless)
  k_alpha_p: -0.3             # [-] proportional term of the beta law (PI): damps the ~9-hop
                              # oscillation of the takeoff angle that the integral law alone leaves
  steady_hops: 103            # [hops] from the 103rd common plan on (10 after the ramp) the beta
  k_alpha_steady: -0.41       # [-]    law runs with these gains: with the ramp's, the takeoff
  k_alpha_p_steady: -0.37     # [-]    angle oscillates with a ~9-hop period (notes, item 6)
  feedback_hops: 27           # [hops] hop-to-hop feedback from the 27th common takeoff on (inside
                              # the ramp; without it: 60 s, +0.219 m/s; notes, item 9):
                              # deviations
  washout_rate: 0.035         # [-]    of the common-takeoff state from its running mean (this
  k_vx_beta: 0.65             # [rad s/m]    weight per hop) add a common beta (vx), a
  k_pitch_beta: -0.27         # [rad/rad]    differential beta (pitch, rate; fore +, hind -)
  k_rate_beta: -0.007         # [rad s/rad]  and a push-off term (vz) (notes, items 7 and 8)
  k_vz_push: 0.215            # [rad s/m]
  beta_feedback_limit: 0.1    # [rad]
  push_feedback_limit: 0.05   # [rad]
  k_touchdown_speed: 0.245    # [rad s/m] push-off amplitude theta_hat + k (v_ref - |vz_TD|), same
  touchdown_speed_ref: 0.518  # [m/s]     stance: a drop's fast landing pushes less (8 cm drops)
  push_off_limit: 0.2         # [rad]
