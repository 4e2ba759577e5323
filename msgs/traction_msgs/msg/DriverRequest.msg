# The driver's request, before traction control (T_m,F,driver in the paper).

std_msgs/Header header   # stamp: time of the request
uint64 sequence          # [-] sample counter of the publisher, +1 per message

float64 torque           # [N m] driver's motor torque request T_m,F,driver
float64 pedal            # [-] accelerator pedal position, 0 (released) .. 1 (fully pressed)
