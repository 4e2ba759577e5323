#!/bin/bash
# Source ROS 2 and the workspace, put the package's executables (traction and the five nodes,
# installed by colcon to lib/traction_control) on PATH, then run the command.
set -e
source /opt/ros/jazzy/setup.bash
source /ws/install/setup.bash
export PATH="/ws/install/traction_control/lib/traction_control:${PATH}"
exec "$@"
