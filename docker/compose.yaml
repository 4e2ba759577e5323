# The vehicle stack as one service per node, on the host network (DDS discovery and shared
# memory between the containers). Build the image once from the repository root:
#
#   docker compose -f docker/compose.yaml build
#   docker compose -f docker/compose.yaml --profile sim up      # stack + plant simulator (no car)
#   docker compose -f docker/compose.yaml up                    # stack only, on the vehicle PC
#   docker compose -f docker/compose.yaml --profile cloud up friction_cloud
#   TRACTION_V2X=true docker compose -f docker/compose.yaml --profile sim --profile cloud \
#       --profile v2x up                          # stack + plant + bridge + cloud on one host
#
# V2X: the v2x_bridge (profile v2x) connects as a Zenoh client to tls/localhost:7447
# (config/zenoh/vehicle.json5) with /certs/credentials/<TRACTION_VEHICLE_ID>.json and trusts
# only /certs/map_signing.pub; friction_cloud (profile cloud) listens there. Make the certs
# once: traction cloud certs --hosts localhost,127.0.0.1 --services svc-1 --vehicles veh-1
# (writes config/zenoh/certs). TRACTION_V2X=true tells friction_map_server to expect it.
#
# On the vehicle the stack subscribes to the car's /vehicle/wheel_speeds, /vehicle/imu,
# /powertrain/state and /driver/torque_request and publishes /powertrain/torque_command.
# Settings: ROS_DOMAIN_ID, TRACTION_SCENARIO ('' on a vehicle: no scenario), TRACTION_PARAMS
# (a parameter file mounted into the containers, default the image's own).
# Low wake-up latency (README, Performance): a parameter file with nmpc_controller's
# cpu_wakeup_latency_us: 0, and `devices: [/dev/cpu_dma_latency]` on its service (not tried
# here: no Docker engine on the development machine).
# Real-time scheduling (README, Running the ROS 2 graph): `sched_fifo_priority: 50` in that
# file's /** section, and `cap_add: [SYS_NICE]` on each service (Docker's default set lacks
# it, so the nodes would report `scheduling: refused`; not tried here either).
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
    command:
      - --ros-args
      - --params-file
      - "${TRACTION_PARAMS:-/ws/install/traction_control/share/traction_control/config/traction_control.yaml}"
      - -p
      - "scenario:=${TRACTION_SCENARIO:-step-mu}"
      - -p
      - "configuration:=${TRACTION_CONFIGURATION:-preview}"
      - -p
      - "friction_map_server:v2x_enabled:=${TRACTION_V2X:-false}"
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
  v2x_bridge:                      # the vehicle's Zenoh link to the friction cloud
    <<: *traction
    profiles: ["v2x"]
    entrypoint: ["/entrypoint.sh", "ros2", "run", "traction_control", "v2x_bridge"]
    command:
      - --ros-args
      - --params-file
      - "${TRACTION_PARAMS:-/ws/install/traction_control/share/traction_control/config/traction_control.yaml}"
      - -p
      - "scenario:=${TRACTION_SCENARIO:-step-mu}"
      - -p
      - "configuration:=${TRACTION_CONFIGURATION:-preview}"
      - -p
      - "v2x_bridge:certs_dir:=/certs"
      - -p
      - "v2x_bridge:vehicle_id:=${TRACTION_VEHICLE_ID:-veh-1}"
    volumes:
      - ../config/zenoh/certs:/certs:ro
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
