# Angular speeds of the four wheels, as measured by the wheel-speed sensors.
# FL/FR: front left/right (driven), RL/RR: rear left/right (free rolling, their speed measures V).

std_msgs/Header header   # stamp: measurement time; frame_id: vehicle body frame
uint64 sequence          # [-] sample counter of the publisher, +1 per message

float64 omega_fl         # [rad/s] front-left wheel angular speed
float64 omega_fr         # [rad/s] front-right wheel angular speed
float64 omega_rl         # [rad/s] rear-left wheel angular speed
float64 omega_rr         # [rad/s] rear-right wheel angular speed
