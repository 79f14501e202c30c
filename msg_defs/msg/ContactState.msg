# Ground-truth foot contact from the simulator.  For validation only: the controller
# never subscribes to it.
std_msgs/Header header
string[] foot_names
bool[] in_contact
float64[] normal_force           # [N]
