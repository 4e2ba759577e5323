# Motor torque command of the traction controller. It may only reduce the driver's
# torque: 0 <= torque_mod <= torque_driver (eq. 24), whatever the mode.

uint8 MODE_PASSIVE=0          # no intervention: torque_mod = torque_driver
uint8 MODE_NMPC=1             # NMPC with the current mu, constant along the horizon
uint8 MODE_PREVIEW=2          # NMPC with mu preview and delay compensation
uint8 MODE_PREVIEW_NOCOMP=3   # NMPC with mu preview, delay assumed 0
uint8 MODE_PASSTHROUGH=4      # inputs stale or invalid: the driver's torque passed through
uint8 MODE_FALLBACK=5         # solver failed: safe output
uint8 MODE_MAP_FALLBACK=6     # preview configured, but the map is stale, invalid, contradicted
                              # or its V2X link is down: NMPC with the current mu (see the
                              # FrictionPreview's reason)

uint8 SOLVER_OK=0             # the solver converged
uint8 SOLVER_FAILED=1         # the solver failed; see solver_failures
uint8 SOLVER_NOT_RUN=2        # no solve this step (passive, passthrough)

std_msgs/Header header                      # stamp: time of the control step this command is for
uint64 sequence                             # [-] sample counter of the publisher, +1 per message
builtin_interfaces/Time source_stamp        # stamp of the VehicleState the command was computed from

float64 torque_mod                          # [N m] commanded motor torque T_mod (eq. 24)
float64 torque_driver                       # [N m] driver's motor torque request it was computed for

uint8 mode                                  # one of MODE_*
uint8 solver_status                         # one of SOLVER_*
float64 solve_time                          # [s] wall time of the solve (0 when not run)
uint32 solver_failures                      # [-] solver failures since the node started

# what the command was computed for, so that a log of commands alone shows it (NaN when
# the driver's torque was passed through without a state)
float64 state_speed                         # [m/s] vehicle speed V of that VehicleState
float64 state_position                      # [m] travelled distance S of that VehicleState
float64 sigma_ref_fl                        # [-] front-left reference slip ratio it tracks now (the preview's)
float64 sigma_ref_fr                        # [-] front-right reference slip ratio it tracks now
