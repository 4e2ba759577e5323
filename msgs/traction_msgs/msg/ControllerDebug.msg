# The NMPC's solution over the horizon, for plots and tuning (N+1 values per array).

std_msgs/Header header                      # stamp: time of the control step
uint64 sequence                             # [-] sample counter of the publisher, +1 per message

float64[] time                              # [s] horizon node times, from now
float64[] torque_mod                        # [N m] planned torque command T_mod
float64[] torque                            # [N m] predicted motor torque
float64[] slip_ratio_fl                     # [-] predicted front-left slip ratio (eq. 9)
float64[] slip_ratio_fr                     # [-] predicted front-right slip ratio (eq. 9)
float64[] sigma_ref_fl                      # [-] front-left slip-ratio reference (eq. 18)
float64[] sigma_ref_fr                      # [-] front-right slip-ratio reference (eq. 18)
float64[] eps_fl                            # [-] front-left slack of the slip constraint
float64[] eps_fr                            # [-] front-right slack of the slip constraint

float64 cost                                # [-] optimal cost of the solution
