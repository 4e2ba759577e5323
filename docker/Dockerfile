# The traction-control workspace on the official ROS 2 Jazzy image, built with colcon.
#
#   docker build -f docker/Dockerfile -t traction-control .          # from the repository root
#   docker run --rm -v "$PWD/out:/out" traction-control              # traction demo --out /out
#   docker run --rm -v "$PWD/out:/out" traction-control traction demo --out /out --mode realtime
#
# The image holds the two packages of this repository in /ws/src (traction_msgs, built by
# rosidl/ament_cmake, and traction_control, ament_python) and the core's Python dependencies.
# ROS 2 itself (rclpy, Fast DDS, ros2cli, launch_ros, colcon) comes from the base image.
FROM ros:jazzy

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ENV DEBIAN_FRONTEND=noninteractive \
    PIP_BREAK_SYSTEM_PACKAGES=1 \
    PIP_NO_CACHE_DIR=1 \
    PYTHONUNBUFFERED=1

# Messages and services the nodes use beyond ros-base, and pip for the core's dependencies.
RUN apt-get update \
    && apt-get install -y --no-install-recommends \
        python3-pip python3-numpy python3-yaml \
        ros-jazzy-rmw-fastrtps-cpp ros-jazzy-diagnostic-msgs ros-jazzy-std-srvs \
        ros-jazzy-sensor-msgs ros-jazzy-rosgraph-msgs ros-jazzy-launch-ros \
    && rm -rf /var/lib/apt/lists/*

# The core's pinned dependencies (config/requirements.txt) except numpy and PyYAML, which stay
# the distribution's: rclpy and the generated message code are compiled against that numpy.
WORKDIR /ws
COPY config/requirements.txt /ws/requirements.txt
RUN grep -v -E '^(numpy|PyYAML|pytest|hypothesis)==' requirements.txt > /tmp/requirements.txt \
    && python3 -c 'import numpy; print("numpy==" + numpy.__version__)' > /tmp/constraints.txt \
    && pip3 install -r /tmp/requirements.txt -c /tmp/constraints.txt

# The workspace: the interface package and the Python package. config/ is copied into the
# package (in the repository src/traction_control/config is a symlink to ../../config).
COPY msgs/traction_msgs /ws/src/traction_msgs
COPY src/traction_control/package.xml src/traction_control/setup.py \
     src/traction_control/setup.cfg /ws/src/traction_control/
COPY src/traction_control/resource /ws/src/traction_control/resource
COPY src/traction_control/launch /ws/src/traction_control/launch
COPY src/traction_control/traction_control /ws/src/traction_control/traction_control
COPY config /ws/src/traction_control/config
RUN source /opt/ros/jazzy/setup.bash \
    && colcon build --event-handlers console_cohesion+ --cmake-args -DBUILD_TESTING=OFF \
    && rm -rf build log

# Installed, the package finds its configuration in its share directory.
ENV TRACTION_CONFIG_DIR=/ws/install/traction_control/share/traction_control/config \
    RMW_IMPLEMENTATION=rmw_fastrtps_cpp
COPY docker/entrypoint.sh /entrypoint.sh
RUN chmod +x /entrypoint.sh
VOLUME ["/out"]
ENTRYPOINT ["/entrypoint.sh"]
CMD ["traction", "demo", "--out", "/out"]
