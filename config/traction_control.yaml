# Parameters of the ROS 2 nodes (ros2 run traction_control <node> --ros-args --params-file
# config/traction_control.yaml). The vehicle, tyre, controller, sensor and estimator facts live
# in vehicle.yaml, controller.yaml, sensors.yaml and estimator.yaml; these name which scenario,
# preset and configuration to run, and the timeouts and rates of the graph.
# Every value is refused at start-up (naming the parameter) when out of its declared range;
# `ros2 run traction_control <node> --help` lists each node's parameters with their ranges.
# Floating-point parameters need a decimal point (1.0, not 1): ROS parameters are typed.
# On the command line, override a value of a node's own section with the node's name in front,
# `-p plant_simulator:command_timeout_s:=0.1`: a node's section takes precedence over a plain
# `-p name:=value`, which only overrides the shared /** section.

/**:                             # shared by every node of the stack
  ros__parameters:
    scenario: step-mu            # config/scenarios/<name>.yaml or a path; '' = none (vehicle)
    preset: ""                   # Table 1 preset; '' = controller.yaml's choice
    solver: ""                   # rti or ipopt; '' = controller.yaml's choice
    configuration: preview       # passive, nmpc, preview or preview-nocomp
    lockstep: false              # true: the plant waits for every command (demo and tests)
    diagnostics_period_s: 0.5    # [s] /diagnostics status period (wall clock)
    sched_fifo_priority: 0       # 0: system scheduling; 1-99: SCHED_FIFO, every thread (root)
    timeline_dir: ""             # '' = off; a folder: each node's callbacks and publishes timed
    road_file: ""                # '' = the scenario's geometry: or road.yaml; a path: a road file (traction road)

plant_simulator:
  ros__parameters:
    command_timeout_s: 0.05      # [s] realtime: no command for this long -> driver's torque
    lockstep_wait_s: 2.0         # [s] lockstep: wait for each step's command this long
    autostart: true              # start once connected (traction demo calls ~/start instead)
    start_delay_s: 1.0           # [s] autostart: settle time after connection
    duration_s: 0.0              # [s] simulated time; 0 = the scenario's
    output_dir: ""               # trace.csv and run.json at the end; '' = none

state_estimator:
  ros__parameters:
    input_timeout_s: 0.05        # [s] a sensor stream older than this is reported stale

friction_map_server:
  ros__parameters:
    input_timeout_s: 0.05        # [s] state estimate older than this is reported stale
    map_file: ""                 # YAML map (default_mu, segments); '' = the scenario's map
    scenario_map: true           # map_file '': the scenario's map is the file map (false: none)
    v2x_enabled: false           # true with a v2x_bridge: preview needs its map and heartbeat
    map_max_age_s: 300.0         # [s] V2X map received longer ago: stale (preview refused); 0 = never
    link_timeout_s: 1.0          # [s] no /v2x/status with link_up this long: link down
    contradiction_mu: 0.15       # [-] confident wheel estimate this far from the map contradicts it
    distrust_length_m: 20.0      # [m] road ahead not previewed after a contradiction

state_predictor:
  ros__parameters:
    input_timeout_s: 0.05        # [s] state/preview/commands older than this are stale

nmpc_controller:
  ros__parameters:
    input_timeout_s: 0.05        # [s] no step for this long: pass the driver's torque through
    publish_debug: true          # the plan over the horizon on /traction/controller_debug
    cpu_wakeup_latency_us: -1    # [us] CPU wake-up latency limit held while running (PM QoS, /dev/cpu_dma_latency); 0 = idle CPUs poll; -1 = system's setting

v2x_bridge:                      # the vehicle's Zenoh link to the friction cloud (config/zenoh/)
  ros__parameters:
    vehicle_id: veh-1            # its Zenoh user and the key of its observations
    road_id: ""                  # road followed; '' = the scenario's name
    zenoh_config: ""             # '' = config/zenoh/vehicle.json5 (client, TLS, login)
    certs_dir: ""                # '' = config/zenoh/certs (written by `traction cloud certs`)
    credentials: ""              # '' = <certs_dir>/credentials/<vehicle_id>.json
    trusted_keys: ""             # map signing keys (PEM, comma-separated); '' = <certs_dir>/map_signing.pub
    connect: ""                  # router endpoints (comma-separated); '' = the config's
    insecure_loopback: false     # plain TCP without login: tests and the demo on 127.0.0.1 only
    lookahead_m: 100.0           # [m] road fetched beyond the horizon's reach at the current speed
    behind_m: 10.0               # [m] road kept behind the vehicle
    refresh_period_s: 30.0       # [s] the held map is fetched again this often (wall clock)
    heartbeat_period_s: 0.1      # [s] /v2x/status period (wall clock)
    query_timeout_s: 3.0         # [s] a map query or an acknowledged upload may take this long
    max_map_age_s: 60.0          # [s] maps and updates issued longer ago are refused
    retry_period_s: 1.0          # [s] wait after a failed connect, fetch or upload
    upload: true                 # upload the vehicle's confident friction observations
    upload_period_s: 5.0         # [s] cells left behind are uploaded this often (wall clock)
    shutdown_upload_s: 5.0       # [s] at shutdown, wait this long for the last uploads
