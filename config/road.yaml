# Where the scenarios' straight road lies (traction_control.estimation.road_frame): the
# GNSS receiver of the plant simulator and the estimator's map matching both use it.
# The anchor is a chosen point, not a surveyed track: Guildford, UK (the paper's university).
# Only differences of position matter to the stack.
origin_lat_deg: 51.2430      # latitude of S = 0 (WGS84)
origin_lon_deg: -0.5890      # longitude of S = 0 (WGS84)
heading_deg: 60.0            # the road runs east-north-east, clockwise from north
