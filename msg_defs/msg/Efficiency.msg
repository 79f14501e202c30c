# Energy efficiency of 000 eq. (25): positive joint work over positive motor work.
std_msgs/Header header
uint32 cycle_index               # hop cycle the per-cycle figures belong to
float64 cycle_start              # [s] start of that cycle (node clock)
float64 cycle_duration           # [s]
float64 eta_cycle                # [-] eta over the last completed hop cycle (NaN if undefined)
float64 positive_joint_work_cycle  # [J] int max(qdot^T tau, 0) dt over the cycle
float64 positive_motor_work_cycle  # [J] int max(thetadot^T tau, 0) dt over the cycle
float64 window_duration          # [s] sliding window length actually covered
float64 eta_window               # [-] eta over the sliding window (NaN if undefined)
float64 positive_joint_work_window # [J]
float64 positive_motor_work_window # [J]
