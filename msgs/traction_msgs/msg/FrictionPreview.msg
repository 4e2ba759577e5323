# Friction coefficient and slip-ratio reference along the NMPC horizon (preview, eq. 18-20).

uint8 MODE_PREVIEW=0     # mu ahead from the map, sampled at S_fut + dx_delay
uint8 MODE_CURRENT=1     # non-preview: the current mu under the wheels along the whole horizon
uint8 MODE_FALLBACK=2    # map stale or invalid: the current mu along the whole horizon

std_msgs/Header header                      # stamp: the same as source_stamp (the sample's time)
uint64 sequence                             # [-] sample counter of the publisher, +1 per message
builtin_interfaces/Time source_stamp        # stamp of the VehicleState the preview was sampled for

float64[] distance                          # [m] sample points S_fut + dx_delay, N+1 values (eq. 19-20)
float64[] mu_left                           # [-] friction coefficient, left side, at each point
float64[] mu_right                          # [-] friction coefficient, right side, at each point
float64[] sigma_ref_left                    # [-] slip-ratio reference, left side, at each point (eq. 18)
float64[] sigma_ref_right                   # [-] slip-ratio reference, right side, at each point (eq. 18)

float64 mu_now_left                         # [-] friction coefficient under the left wheel now
float64 mu_now_right                        # [-] friction coefficient under the right wheel now
float64 sigma_ref_now_left                  # [-] slip-ratio reference for mu_now_left (eq. 18)
float64 sigma_ref_now_right                 # [-] slip-ratio reference for mu_now_right (eq. 18)

float64 dt_delay                            # [s] delay the preview was shifted by (0 in non-preview)
float64 dx_delay                            # [m] distance shift over the delay (eq. 21)

uint8 mode                                  # one of MODE_*
string reason                               # why this mode (empty in MODE_PREVIEW)
