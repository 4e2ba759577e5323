# Measured state of the front electric motor (single motor, open differential).

std_msgs/Header header   # stamp: measurement time
uint64 sequence          # [-] sample counter of the publisher, +1 per message

float64 motor_torque     # [N m] measured motor torque, referred to the motor shaft
float64 motor_speed      # [rad/s] motor angular speed
