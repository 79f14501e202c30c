# Touchdown configuration from modal matching (001 Sect. V-B), published at each takeoff.
std_msgs/Header header
uint32 hop_index                 # index of the hop this target is for
string[] joint_names
float64[] joint_positions        # [rad] q_TD, commanded to the motors during flight
float64 touchdown_velocity_angle # [rad] predicted alpha_v,TD
float64 takeoff_velocity_angle   # [rad] measured alpha_v,TO of the takeoff that just happened
float64 angle_of_attack          # [rad] beta of the repetitive law
float64 mode_angle               # [rad] y(q_TD) = alpha_v,TD + beta
uint32 iterations                # modal-matching iterations used
float64 residual                 # [rad] |y - y_target| at the solution
bool converged
float64[<=1] takeoff_angle_des   # [rad] target alpha_v,TO the plan was made for (eq. (20)'s
                                 # threshold schedule); empty: the stance node's configured one
float64[<=1] push_off_amplitude  # [rad] theta_hat of eq. (23) for this hop (apex regulation);
                                 # empty: the stance node's own amplitude law
