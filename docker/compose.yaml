# The vehicle stack as one service per node, on the host network (DDS discovery and shared
# memory between the containers). Build the image once from the repository root:
#
#   docker compose -f docker/compose.yaml build
#   docker compose -f docker/compose.yaml --profile sim up      # stack + plant simulator (no car)
#   docker compose -f docker/compose.yaml up                    # stack only, on the vehicle PC
#   docker compose -f docker/compose.yaml --profile cloud up friction_cloud
#
# On the vehicle the stack subscribes to the car's /vehicle/wheel_speeds, /vehicle/imu,
# /powertrain/state and /driver/torque_request and publishes /powertrain/torque_command.
# Settings: ROS_DOMAIN_ID, TRACTION_SCENARIO ('' on a vehicle: no scenario), TRACTION_PARAMS
# (a parameter file mounted into the containers, default the image's own).
x-traction: &traction
  image: traction-control:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile
  network_mode: host
  ipc: host
  restart: unless-stopped
  environment:
    ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-42}"
    ROS_AUTOMATIC_DISCOVERY_RANGE: "${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
  volumes:
    - ../config:/config:ro

x-ros-args: &ros-args
  - --ros-args
  - --params-file
  - "${TRACTION_PARAMS:-/ws/install/traction_control/share/traction_control/config/traction_control.yaml}"
  - -p
  - "scenario:=${TRACTION_SCENARIO:-step-mu}"
  - -p
  - "configuration:=${TRACTION_CONFIGURATION:-preview}"

services:
  state_estimator:
    <<: *traction
    entrypoint: ["/entrypoint.sh", "ros2", "run", "traction_control", "state_estimator"]
    command: *ros-args
  friction_map_server:
    <<: *traction
    entrypoint: ["/entrypoint.sh", "ros2", "run", "traction_control", "friction_map_server"]
    command: *ros-args
  state_predictor:
    <<: *traction
    entrypoint: ["/entrypoint.sh", "ros2", "run", "traction_control", "state_predictor"]
    command: *ros-args
  nmpc_controller:
    <<: *traction
    entrypoint: ["/entrypoint.sh", "ros2", "run", "traction_control", "nmpc_controller"]
    command: *ros-args
  plant_simulator:                 # a simulated car instead of the real one
    <<: *traction
    profiles: ["sim"]
    restart: "no"
    entrypoint: ["/entrypoint.sh", "ros2", "run", "traction_control", "plant_simulator"]
    command: *ros-args
  friction_cloud:                  # the cloud friction service (certs: traction cloud certs)
    <<: *traction
    profiles: ["cloud"]
    entrypoint: ["/entrypoint.sh", "traction", "cloud", "serve"]
    command: ["--listen", "tls/0.0.0.0:7447", "--certs-dir", "/certs",
              "--db", "/data/friction.sqlite"]
    volumes:
      - ../config/zenoh/certs:/certs:ro
      - friction-data:/data

volumes:
  friction-data:
