# State predicted over the actuation delay (delay compensation, eq. 21 and text):
# the physical part of the NMPC initial state x_in at t + dt_delay (eq. 2).

std_msgs/Header header                      # stamp: the same as source_stamp (the sample's time)
uint64 sequence                             # [-] sample counter of the publisher, +1 per message
builtin_interfaces/Time source_stamp        # stamp of the VehicleState this was predicted from

float64 torque                              # [N m] motor torque at t + dt_delay
float64 omega_fl                            # [rad/s] front-left wheel angular speed at t + dt_delay
float64 omega_fr                            # [rad/s] front-right wheel angular speed at t + dt_delay
float64 slip_speed_fl                       # [m/s] front-left slip speed at t + dt_delay (eq. 10)
float64 slip_speed_fr                       # [m/s] front-right slip speed at t + dt_delay (eq. 10)

float64 e_int_increment_fl                  # [s] change of the front-left slip-error integral over the delay
float64 e_int_increment_fr                  # [s] change of the front-right slip-error integral over the delay

float64 dt_delay                            # [s] delay the prediction covers (0 = no compensation)
float64 dx_delay                            # [m] distance travelled over the delay (eq. 21)

# the estimate it was predicted from (stamped source_stamp): V and S at t, as eq. (20)-(21)
# use them, and the wheel speeds, slips and loads now, which the controller's integral
# update (17) and its stage parameters take; so the controller needs no /vehicle/state
VehicleState state
