# A transition of the jumping state machine (001 Fig. 3).
uint8 FLIGHT=0
uint8 STANCE=1
uint8 PUSH_OFF=2

std_msgs/Header header           # stamp = the state the event happened in; frame_id unused
string leg                       # leg of the transition ('fore', 'hind', 'leg'); '' = whole robot
uint32 hop_index
uint8 previous_phase
uint8 phase
string event                     # "touchdown", "push_off", "takeoff", "safe_hold", "resume"
float64 modal_force              # [N] tau_n at the event (eq. 20)
float64 normal_force_estimate    # [N] estimated ground normal force at the event
