cmake_minimum_required(VERSION 3.20)
project(traction_msgs)

# Interface package of the traction-control stack. Builds with colcon on a full
# ROS 2 Jazzy install, and with plain CMake against the venv prefix (see Makefile).

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

set(msg_files
  "msg/WheelSpeeds.msg"
  "msg/PowertrainState.msg"
  "msg/DriverRequest.msg"
  "msg/VehicleState.msg"
  "msg/PredictedState.msg"
  "msg/FrictionSegment.msg"
  "msg/FrictionMap.msg"
  "msg/FrictionPreview.msg"
  "msg/TorqueCommand.msg"
  "msg/ControllerDebug.msg"
  "msg/FrictionEstimate.msg"
  "msg/V2xStatus.msg"
  "msg/GroundTruth.msg"
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${msg_files}
  DEPENDENCIES builtin_interfaces std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
