# On-board friction estimate of the two front wheels (published by friction_map_server for
# the v2x_bridge, which turns the confident ones into observations for the friction cloud).

std_msgs/Header header                      # stamp: stamp of the VehicleState it was estimated from
uint64 sequence                             # [-] sample counter of the publisher, +1 per message

float64 position                            # [m] travelled distance S of the front axle
float64 speed                               # [m/s] vehicle speed V

float64 mu_left                             # [-] estimated road friction, front left (NaN: unknown)
float64 mu_right                            # [-] estimated road friction, front right (NaN: unknown)
float64 confidence_left                     # [-] confidence of mu_left, 0 .. 1
float64 confidence_right                    # [-] confidence of mu_right, 0 .. 1
float64 mu_used_left                        # [-] force coefficient F_x / F_z transmitted, front left
float64 mu_used_right                       # [-] force coefficient F_x / F_z transmitted, front right

float64 slip_ratio_left                     # [-] measured slip ratio, front left (eq. 9)
float64 slip_ratio_right                    # [-] measured slip ratio, front right (eq. 9)
float64 sigma_ref_left                      # [-] slip-ratio reference under the wheel now (eq. 18)
float64 sigma_ref_right                     # [-] slip-ratio reference under the wheel now (eq. 18)
float64 mu_assumed_left                     # [-] friction the controller assumed under the wheel now
float64 mu_assumed_right                    # [-] friction the controller assumed under the wheel now
