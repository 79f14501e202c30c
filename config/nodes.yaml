# Parameters of the modal_jump nodes (ROS 2 params-file format).
#   ros2 run modal_jump stance_control_node --ros-args --params-file config/nodes.yaml
# Every parameter is declared with a description and range in the node
# (ros2 param describe /stance_control_node stale_timeout); values out of range make the node
# exit with status 2 naming the parameter.  Floats must be written with a decimal point.
# Sections are '/**/<node>' (rcl's wildcard): they apply in every namespace, e.g. under
# modal-jump run --namespace /robot1 or ros2 launch ... namespace:=/robot1.

/**/mode_matching_node:
  ros__parameters:
    robot: quadruped
    robot_config: ""          # empty: share/modal_jump/config/robot_quadruped.yaml
    control_config: ""        # empty: config/quadruped_control.yaml, else hopper_control.yaml
    mode_rate: 100.0          # [Hz] /mode_state, by message stamps
    # takeoff_angle_des [rad], the desired takeoff velocity angle (default 0.0), is not set
    # here: with quadruped.ramp_hops > 0 (common plan) the target ramps 0 -> the control
    # file's foot_placement.takeoff_angle_des over the first ramp_hops plans, with the stance
    # node's y_des ramp, until takeoff_angle_des is given (here, -p, or at runtime): then the
    # parameter is the target from the next plan on.
    takeoff_set_point: angle  # angle: takeoff_angle_des | speed: forward_speed_des
    forward_speed_des: 0.0    # [m/s] (takeoff_set_point: speed)
    max_abs_position: 6.283185307179586   # [rad]
    max_abs_velocity: 500.0   # [rad/s]
    max_abs_trunk_speed: 50.0 # [m/s]
    diagnostics_period: 1.0   # [s]
    drain_period: 0.05        # [s] /joint_states (robot state) read in batches (0: per message)
    event_source: stance_control_node   # /phase_events accepted only from this node
    max_stamp_step: 0.04      # [s] a state stamped further ahead of the last one is rejected
    resync_count: 3           # consistent out-of-window states re-sync (restarted bridge)
    resync_quiet: 0.25        # [s] wall ... once no state was accepted for this long

/**/stance_control_node:
  ros__parameters:
    robot: quadruped
    robot_config: ""
    control_config: ""
    controller: modal         # modal: LegController (001) | raibert: Raibert's hopping controller
    raibert_config: ""        # empty: the packaged Raibert gains of the robot
    stale_timeout: 0.5        # [s] wall: no valid /joint_states this long -> hold (longer
                              # than the bridge's command_timeout, 0.1 s: a lost command)
    watchdog_period: 0.005    # [s]
    max_abs_position: 6.283185307179586
    max_abs_velocity: 500.0
    max_abs_effort: 500.0     # [Nm]
    max_abs_trunk_speed: 50.0 # [m/s] base_x, base_z velocities
    max_stamp_step: 0.04      # [s] a state stamped further ahead of the last one is rejected
    resync_count: 3           # consistent out-of-window states re-sync (restarted bridge)
    resync_quiet: 0.25        # [s] wall ... once no state was accepted for this long
    diagnostics_period: 1.0
    target_timeout: 1.0       # [s] wall: wait this long for the touchdown target of a hop
    drop_plan_timeout: 10.0   # [s] wall: ... and this long for the first (drop) target
                              # (deterministic lockstep); 0 = never wait (free-running:
                              # modal-jump run --free-running, make bench, set it to 0.0)
    coordination: quadruped   # quadruped (QuadrupedController) | independent (per-leg)

/**/efficiency_node:
  ros__parameters:
    joint_names: [fore_thigh, fore_pulley, hind_thigh, hind_pulley]   # links; motors: <name>_motor
    window: 2.0               # [s] sliding window of eta_window
    publish_rate: 10.0        # [Hz]
    min_motor_work: 1.0e-6    # [J] below: eta undefined (NaN)
    max_gap: 0.1              # [s] gaps longer than this are not integrated
    max_abs_velocity: 500.0
    max_abs_effort: 500.0
    diagnostics_period: 1.0
    cycle_leg: fore           # touchdowns of this leg bound the hop cycles ('' = any leg)
    drain_period: 0.05        # [s] /joint_states (robot state) read in batches (0: per message)
    event_source: stance_control_node   # /phase_events accepted only from this node
    max_stamp_step: 0.04      # [s] a state stamped further ahead of the last one is rejected
    resync_count: 3           # consistent out-of-window states re-sync (restarted bridge)
    resync_quiet: 0.25        # [s] wall ... once no state was accepted for this long

/**/recorder_node:
  ros__parameters:
    # topics: default = the whole TOPICS table (docs/ARCHITECTURE.md)
    output: ""                # empty: runs/<timestamp>/bag
    flush_period: 0.5         # [s] chunk closed + file flushed: SIGKILL loses <= this
    chunk_size: 1048576       # [bytes]
    compression: zstd
    discovery_period: 0.2     # [s]
    diagnostics_period: 1.0
