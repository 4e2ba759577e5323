# Friction map of one road, as received over V2X (published transient-local).

std_msgs/Header header                      # stamp: time of publication
string road_id                              # identifier of the road the segments belong to
FrictionSegment[] segments                  # segments, sorted by start, not overlapping
float64 default_mu                          # [-] mu outside every segment; NaN = unknown
string source                               # issuer of the map (cloud service, file, ...)
uint64 version                              # [-] map version, increases with each update
builtin_interfaces/Time issued              # time the issuer made this version
bool verified                               # true when the bridge checked the map's signature
