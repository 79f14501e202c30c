# Gains of Raibert's hopping controller (modal_jump.core.control.raibert) per leg of the planar
# quadruped (config/robot_quadruped.yaml) pronking (modal_jump.core.control.raibert_quadruped),
# the peer of the modal quadruped (quadruped_control.yaml) in `modal-jump compare`.  Loaded by
# load_raibert_config(config_path('raibert_quadruped_control.yaml')); schema RaibertFile.
# Tuning: docs/notes/comparison.md (no gains were found with which this pronk stands: it falls
# within a few hops; the variants tried are listed there).
raibert:
  leg_length: 0.1842        # [m] rest length l0 = 2 l cos(0.4): the modal quadruped's q_nominal
  forward_speed_des: 0.0    # [m/s] v_des (modal-jump compare sets the task's speed)
  k_v: 0.1                  # [s] foot placement speed gain, x_f = v T_s / 2 + k_v (v - v_des)
  stance_time0: 0.08        # [s] T_s before the first stance is measured
  leg_stiffness: null       # [N/m] virtual leg spring; null: the leg springs' radial stiffness at l0
  leg_damping: 10.0         # [N s/m] as modal-jump compare's hopper Raibert
  apex_des: 0.21            # [m] apex of the trunk centre (modal-jump compare sets the task's apex)
  thrust0: 0.005            # [m] thrust of the first hop
  k_thrust: 0.03            # [-] integral: thrust change per m of apex error (once per hop)
  k_thrust_p: 0.1           # [-] proportional: thrust per m of apex error
  thrust_max: 0.04          # [m]
  thrust_min: -0.04         # [m]
  k_pitch: 2.0              # [N m/rad] stance hip servo on the trunk pitch, per leg
  d_pitch: 0.15             # [N m s/rad]
  pitch_des: 0.0            # [rad]
  flight_damping: 0.01      # [N m s/rad] as stance.flight_damping of quadruped_control.yaml
  min_compression_time: 0.005  # [s] no thrust on the touchdown transient
state_machine:              # as quadruped_control.yaml, except eps_tau_n
  touchdown_height: 0.002   # [m]
  takeoff_height: 0.01      # [m]
  touchdown_force: null     # [N] off
  takeoff_force: 0.5        # [N]
  eps_tau_n: 0.0            # [m/s] leg-extension rate that starts the thrust (0: bottom of the compression)
  min_stance_time: 0.02     # [s]
  min_flight_time: 0.02     # [s]
  debounce: 1
limits:                     # as quadruped_control.yaml
  lower: [-1.5, -2.0]       # [rad]
  upper: [2.0, 1.5]
  max_rate: [40.0, 40.0]    # [rad/s]
  safe_posture: [0.4, -0.4] # [rad]
