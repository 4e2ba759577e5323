# One segment of a friction map: constant tire-road friction coefficient per side
# over the road interval [start, end).

float64 start                               # [m] segment start, distance along the road
float64 end                                 # [m] segment end, distance along the road (> start)
float64 mu_left                             # [-] friction coefficient under the left wheels
float64 mu_right                            # [-] friction coefficient under the right wheels
float64 confidence                          # [-] confidence in mu, 0 (none) .. 1 (certain)
string source                               # who measured it (vehicle id, road sensor, service)
builtin_interfaces/Time valid_until         # end of validity; zero = always valid
uint32 observations                         # [-] number of observations merged into this segment
