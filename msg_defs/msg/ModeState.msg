# The oscillation mode of one leg's stance dynamics (001 eq. 11-12), evaluated at the
# current joint configuration with the motors held.
std_msgs/Header header
string leg                       # leg name, e.g. "fore", "hind", "leg"
float64 eigenvalue               # [1/s^2] squared eigenfrequency lambda of the selected mode
float64[] eigenvector            # unit mode w in task coordinates (hip x, hip z) [-]
float64 mode_angle               # [rad] direction coordinate y(w), from the vertical, +forward
float64 mode_angle_desired       # [rad] y(w_des)
float64 distance_to_desired      # [-] |w - w_des|
