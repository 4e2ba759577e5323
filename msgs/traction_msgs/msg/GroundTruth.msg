# Ground truth of the simulated vehicle at one sample instant, published by plant_simulator
# once per control step, so that a bag alone holds what the run's metrics are computed from.
# The fields are the plant's columns of the run's trace (traction_control.analysis.trace),
# taken when the sensors are sampled; traction_control.nodes.convert maps them one to one.

std_msgs/Header header   # stamp: the sample instant (the stamp of this step's sensor messages)
uint64 sequence          # [-] sample counter of the publisher, +1 per message

float64 time             # [s] simulated time of the sample (the exact double header.stamp rounds)
float64 motor_torque     # [N m] motor torque T_m,F delivered, referred to the motor shaft
float64 speed            # [m/s] vehicle speed V
float64 position         # [m] travelled distance of the front axle
float64 acceleration     # [m/s^2] longitudinal acceleration of the body

float64 omega_fl         # [rad/s] front-left wheel angular speed
float64 omega_fr         # [rad/s] front-right wheel angular speed
float64 omega_rl         # [rad/s] rear-left wheel angular speed
float64 omega_rr         # [rad/s] rear-right wheel angular speed
float64 wheel_speed_fl   # [m/s] front-left wheel circumferential speed omega R
float64 wheel_speed_fr   # [m/s] front-right wheel circumferential speed omega R

float64 slip_ratio_fl    # [-] front-left slip ratio (eq. 9)
float64 slip_ratio_fr    # [-] front-right slip ratio (eq. 9)
float64 sigma_ref_fl     # [-] front-left reference slip (eq. 18) at the true mu and load
float64 sigma_ref_fr     # [-] front-right reference slip (eq. 18) at the true mu and load

float64 mu_fl            # [-] true friction coefficient under the front-left wheel
float64 mu_fr            # [-] true friction coefficient under the front-right wheel
float64 fz_fl            # [N] true front-left vertical tyre load
float64 fz_fr            # [N] true front-right vertical tyre load
