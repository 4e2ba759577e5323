# Link heartbeat of the v2x_bridge, every heartbeat_period_s (wall clock). friction_map_server
# counts the link as down when no status with link_up arrives for link_timeout_s.

std_msgs/Header header                      # stamp: the bridge's clock at publication
uint64 sequence                             # [-] sample counter of the publisher, +1 per message

bool link_up                                # a Zenoh session to a router of the friction cloud is open
string road_id                              # road the bridge follows
bool map_held                               # a verified map of the road is held
uint64 map_version                          # [-] the service's update counter of the map held
float64 map_age                             # [s] wall time since the map was fetched or updated (NaN: none)
float64 map_start                           # [m] start of the fetched stretch of road
float64 map_end                             # [m] end of the fetched stretch of road
uint32 maps_rejected                        # [-] maps and updates refused since start (signature, schema, age)
uint32 observations_accepted                # [-] observations the service acknowledged as accepted
string detail                               # why the link is down or the last request failed ('' when fine)
