# Estimated vehicle state (output of the state estimator), at header.stamp.

std_msgs/Header header   # stamp: time the estimate refers to
uint64 sequence          # [-] sample counter of the publisher, +1 per message

float64 speed            # [m/s] longitudinal vehicle speed V
float64 position         # [m] travelled distance S along the road
float64 acceleration     # [m/s^2] longitudinal acceleration

float64 omega_fl         # [rad/s] front-left wheel angular speed
float64 omega_fr         # [rad/s] front-right wheel angular speed

float64 slip_speed_fl    # [m/s] front-left slip speed s = omega R - V (eq. 10)
float64 slip_speed_fr    # [m/s] front-right slip speed s = omega R - V (eq. 10)

float64 slip_ratio_fl    # [-] front-left slip ratio sigma (eq. 9)
float64 slip_ratio_fr    # [-] front-right slip ratio sigma (eq. 9)

float64 fz_fl            # [N] front-left vertical tire load estimate
float64 fz_fr            # [N] front-right vertical tire load estimate

float64 motor_torque     # [N m] motor torque (measured), referred to the motor shaft
