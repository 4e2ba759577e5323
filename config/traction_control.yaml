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
    map_max_age_s: 0.0           # [s] V2X map older than this: preview falls back; 0 = never

state_predictor:
  ros__parameters:
    input_timeout_s: 0.05        # [s] state/preview/commands older than this are stale

nmpc_controller:
  ros__parameters:
    input_timeout_s: 0.05        # [s] no step for this long: pass the driver's torque through
    publish_debug: true          # the plan over the horizon on /traction/controller_debug
