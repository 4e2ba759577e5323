"""Names of the graph's topics and services (REP 103 units in every message)."""

from __future__ import annotations

WHEEL_SPEEDS = "/vehicle/wheel_speeds"          # traction_msgs/WheelSpeeds, sensor
IMU = "/vehicle/imu"                            # sensor_msgs/Imu, sensor (linear_acceleration.x)
GNSS_FIX = "/vehicle/gnss/fix"                  # sensor_msgs/NavSatFix, sensor (stamp: valid at)
GNSS_VELOCITY = "/vehicle/gnss/velocity"  # geometry_msgs/TwistWithCovarianceStamped (x E, y N)
POWERTRAIN_STATE = "/powertrain/state"          # traction_msgs/PowertrainState, sensor
DRIVER_REQUEST = "/driver/torque_request"       # traction_msgs/DriverRequest
VEHICLE_STATE = "/vehicle/state"                # traction_msgs/VehicleState
FRICTION_MAP = "/friction/map"                  # traction_msgs/FrictionMap, latched
V2X_FRICTION_MAP = "/v2x/friction_map"          # traction_msgs/FrictionMap, latched (bridge)
V2X_STATUS = "/v2x/status"                      # traction_msgs/V2xStatus, bridge heartbeat
FRICTION_ESTIMATE = "/friction/estimate"        # traction_msgs/FrictionEstimate (on-board)
FRICTION_PREVIEW = "/traction/friction_preview"  # traction_msgs/FrictionPreview
PREDICTED_STATE = "/traction/predicted_state"   # traction_msgs/PredictedState
TORQUE_COMMAND = "/powertrain/torque_command"   # traction_msgs/TorqueCommand
CONTROLLER_DEBUG = "/traction/controller_debug"  # traction_msgs/ControllerDebug
DIAGNOSTICS = "/diagnostics"                    # diagnostic_msgs/DiagnosticArray
CLOCK = "/clock"                                # rosgraph_msgs/Clock (plant, sim time)
GROUND_TRUTH = "/sim/ground_truth"              # traction_msgs/GroundTruth (plant, for bags)

START_SERVICE = "/plant_simulator/start"        # std_srvs/Trigger: start the scenario
V2X_UPLOAD_SERVICE = "/v2x_bridge/upload"       # std_srvs/Trigger: upload observations now
