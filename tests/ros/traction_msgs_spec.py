"""The interface of traction_msgs as the stack expects it: fields in order, types, constants.

Types are as rosidl's Python classes report them (``get_fields_and_field_types``):
float64 -> ``double``, bool -> ``boolean``, T[] -> ``sequence<T>``.
"""

HEADER = ("header", "std_msgs/Header")
TIME = "builtin_interfaces/Time"

FIELDS: dict[str, list[tuple[str, str]]] = {
    "WheelSpeeds": [
        HEADER, ("sequence", "uint64"),
        ("omega_fl", "double"), ("omega_fr", "double"),
        ("omega_rl", "double"), ("omega_rr", "double"),
    ],
    "PowertrainState": [
        HEADER, ("sequence", "uint64"), ("motor_torque", "double"), ("motor_speed", "double"),
    ],
    "DriverRequest": [
        HEADER, ("sequence", "uint64"), ("torque", "double"), ("pedal", "double"),
    ],
    "VehicleState": [
        HEADER, ("sequence", "uint64"),
        ("speed", "double"), ("position", "double"), ("acceleration", "double"),
        ("omega_fl", "double"), ("omega_fr", "double"),
        ("slip_speed_fl", "double"), ("slip_speed_fr", "double"),
        ("slip_ratio_fl", "double"), ("slip_ratio_fr", "double"),
        ("fz_fl", "double"), ("fz_fr", "double"),
        ("motor_torque", "double"),
    ],
    "PredictedState": [
        HEADER, ("sequence", "uint64"), ("source_stamp", TIME),
        ("torque", "double"), ("omega_fl", "double"), ("omega_fr", "double"),
        ("slip_speed_fl", "double"), ("slip_speed_fr", "double"),
        ("e_int_increment_fl", "double"), ("e_int_increment_fr", "double"),
        ("dt_delay", "double"), ("dx_delay", "double"),
        ("state", "traction_msgs/VehicleState"),
    ],
    "FrictionSegment": [
        ("start", "double"), ("end", "double"),
        ("mu_left", "double"), ("mu_right", "double"), ("confidence", "double"),
        ("source", "string"), ("valid_until", TIME), ("observations", "uint32"),
    ],
    "FrictionMap": [
        HEADER, ("road_id", "string"),
        ("segments", "sequence<traction_msgs/FrictionSegment>"),
        ("default_mu", "double"), ("source", "string"), ("version", "uint64"),
        ("issued", TIME), ("verified", "boolean"),
    ],
    "FrictionPreview": [
        HEADER, ("sequence", "uint64"), ("source_stamp", TIME),
        ("distance", "sequence<double>"),
        ("mu_left", "sequence<double>"), ("mu_right", "sequence<double>"),
        ("sigma_ref_left", "sequence<double>"), ("sigma_ref_right", "sequence<double>"),
        ("mu_now_left", "double"), ("mu_now_right", "double"),
        ("sigma_ref_now_left", "double"), ("sigma_ref_now_right", "double"),
        ("dt_delay", "double"), ("dx_delay", "double"),
        ("mode", "uint8"), ("reason", "string"),
    ],
    "TorqueCommand": [
        HEADER, ("sequence", "uint64"), ("source_stamp", TIME),
        ("torque_mod", "double"), ("torque_driver", "double"),
        ("mode", "uint8"), ("solver_status", "uint8"),
        ("solve_time", "double"), ("solver_failures", "uint32"),
        ("state_speed", "double"), ("state_position", "double"),
        ("sigma_ref_fl", "double"), ("sigma_ref_fr", "double"),
    ],
    "ControllerDebug": [
        HEADER, ("sequence", "uint64"),
        ("time", "sequence<double>"), ("torque_mod", "sequence<double>"),
        ("torque", "sequence<double>"),
        ("slip_ratio_fl", "sequence<double>"), ("slip_ratio_fr", "sequence<double>"),
        ("sigma_ref_fl", "sequence<double>"), ("sigma_ref_fr", "sequence<double>"),
        ("eps_fl", "sequence<double>"), ("eps_fr", "sequence<double>"),
        ("cost", "double"),
    ],
    "FrictionEstimate": [
        HEADER, ("sequence", "uint64"), ("position", "double"), ("speed", "double"),
        ("mu_left", "double"), ("mu_right", "double"),
        ("confidence_left", "double"), ("confidence_right", "double"),
        ("mu_used_left", "double"), ("mu_used_right", "double"),
        ("slip_ratio_left", "double"), ("slip_ratio_right", "double"),
        ("sigma_ref_left", "double"), ("sigma_ref_right", "double"),
        ("mu_assumed_left", "double"), ("mu_assumed_right", "double"),
    ],
    "V2xStatus": [
        HEADER, ("sequence", "uint64"), ("link_up", "boolean"), ("road_id", "string"),
        ("map_held", "boolean"), ("map_version", "uint64"), ("map_age", "double"),
        ("map_start", "double"), ("map_end", "double"), ("maps_rejected", "uint32"),
        ("observations_accepted", "uint32"), ("detail", "string"),
    ],
    "GroundTruth": [
        HEADER, ("sequence", "uint64"),
        ("time", "double"), ("motor_torque", "double"), ("speed", "double"),
        ("position", "double"), ("acceleration", "double"),
        ("omega_fl", "double"), ("omega_fr", "double"),
        ("omega_rl", "double"), ("omega_rr", "double"),
        ("wheel_speed_fl", "double"), ("wheel_speed_fr", "double"),
        ("slip_ratio_fl", "double"), ("slip_ratio_fr", "double"),
        ("sigma_ref_fl", "double"), ("sigma_ref_fr", "double"),
        ("mu_fl", "double"), ("mu_fr", "double"), ("fz_fl", "double"), ("fz_fr", "double"),
    ],
}

CONSTANTS: dict[str, dict[str, int]] = {
    "FrictionPreview": {"MODE_PREVIEW": 0, "MODE_CURRENT": 1, "MODE_FALLBACK": 2},
    "TorqueCommand": {
        "MODE_PASSIVE": 0, "MODE_NMPC": 1, "MODE_PREVIEW": 2, "MODE_PREVIEW_NOCOMP": 3,
        "MODE_PASSTHROUGH": 4, "MODE_FALLBACK": 5, "MODE_MAP_FALLBACK": 6,
        "SOLVER_OK": 0, "SOLVER_FAILED": 1, "SOLVER_NOT_RUN": 2,
    },
}
