# Gains of Raibert's three-part hopping controller (modal_jump.core.control.raibert) for the
# analysis hopper (config/robot_hopper_analysis.yaml), the peer of the modal controller in
# `modal-jump compare`.  Loaded by modal_jump.core.control.raibert.load_raibert_config();
# schema RaibertFile (every value validated, unknown keys refused).
# Tuning to the comparison task: docs/notes/comparison.md.
raibert:
  leg_length: 0.2763        # [m] rest length l0 = 2 l cos(0.4): the modal controller's q_nominal
  forward_speed_des: 0.0    # [m/s] v_des (modal-jump compare sets the task's speed)
  k_v: 0.05                 # [s] foot placement speed gain, x_f = v T_s / 2 + k_v (v - v_des)
  stance_time0: 0.08        # [s] T_s before the first stance is measured
  leg_stiffness: null       # [N/m] virtual leg spring; null: the leg springs' radial stiffness at l0
  leg_damping: 0.0          # [N s/m]
  apex_des: 0.38            # [m] apex hip height (modal-jump compare sets the task's apex)
  thrust0: 0.01             # [m] thrust of the first hop
  k_thrust: 0.03            # [-] integral: thrust change per m of apex error (once per hop)
  k_thrust_p: 0.1           # [-] proportional: thrust per m of apex error (~half the deadbeat gain)
  thrust_max: 0.05          # [m]
  thrust_min: -0.05         # [m] < 0: the decompression may shorten the leg (take energy out)
  k_pitch: 0.0              # [N m/rad] hip servo on the trunk pitch (hopper: the trunk does not rotate)
  d_pitch: 0.0              # [N m s/rad]
  pitch_des: 0.0            # [rad]
  flight_damping: 0.03      # [N m s/rad] as stance.flight_damping of hopper_analysis_control.yaml
  min_compression_time: 0.005  # [s] no thrust on the touchdown transient
state_machine:              # as hopper_analysis_control.yaml, except eps_tau_n, min_stance_time and
                            # push_off_phase (off: the thrust starts on the extension rate)
  touchdown_height: 0.002   # [m]
  takeoff_height: 0.01      # [m]
  touchdown_force: null     # [N] off
  takeoff_force: 0.5        # [N]
  eps_tau_n: 0.0            # [m/s] leg-extension rate that starts the thrust (0: bottom of the compression)
  min_stance_time: 0.05     # [s] 20 ms let a foot bouncing at touchdown count as a takeoff (comparison.md)
  min_flight_time: 0.02     # [s]
  debounce: 1
limits:                     # as hopper_analysis_control.yaml
  lower: [-1.5, -2.0]       # [rad]
  upper: [2.0, 1.5]
  max_rate: [40.0, 40.0]    # [rad/s]
  safe_posture: [0.4, -0.4] # [rad]
