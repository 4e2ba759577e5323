# Where the scenarios' road lies (traction_control.estimation.road_frame): the GNSS
# receiver of the plant simulator and the estimator's map matching both use it. This is a
# straight road; a road from a map is instead `points: [[lat, lon], ...]` (WGS84 [deg],
# S = 0 at the first; see config/scenarios/winding-road-gnss.yaml), and a scenario's
# `geometry:` replaces this file.
# The anchor is a chosen point, not a surveyed track: Guildford, UK (the paper's university).
# Only differences of position matter to the stack.
origin_lat_deg: 51.2430      # latitude of S = 0 (WGS84)
origin_lon_deg: -0.5890      # longitude of S = 0 (WGS84)
heading_deg: 60.0            # the road runs east-north-east, clockwise from north
