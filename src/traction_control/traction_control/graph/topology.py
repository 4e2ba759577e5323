"""The node graph: which node publishes and subscribes which topic, with which QoS and rate.

The orchestrator waits until every endpoint below is matched before it starts the plant; the
tests check that messages flow on each topic at its rate; the README's topic table is this one.
"""

from __future__ import annotations

import dataclasses

from traction_control.nodes import topics

NODES = ("plant_simulator", "state_estimator", "friction_map_server", "state_predictor",
         "nmpc_controller")
"""The nodes of every run (the simulated vehicle and its traction-control stack)."""
V2X_BRIDGE = "v2x_bridge"
ALL_NODES = NODES + (V2X_BRIDGE,)
"""Every node executable (setup.py's NODES): the bridge runs in V2X set-ups only."""
STACK_EXECUTABLE = "traction_stack"
STACK_NODES = NODES[1:]
"""The nodes ``traction_stack`` runs in one process (all but the plant)."""
TOOLS = ("recorder", STACK_EXECUTABLE)
"""Executables that are not themselves a node of the graph: the recorder (``traction
record``) and ``traction_stack``, the four stack nodes composed in one process."""


@dataclasses.dataclass(frozen=True)
class Topic:
    """One topic of the graph.

    Attributes:
        name: topic name.
        type: message type (package/msg/Name).
        publishers: nodes that publish it.
        subscribers: nodes that subscribe to it.
        qos: profile name (see :mod:`traction_control.nodes.qos`).
        rate: ``step`` (one message per control step, 1/T_s), ``latched`` (on change),
            ``diagnostics`` (each node every diagnostics_period_s), ``heartbeat`` (the
            bridge's, every heartbeat_period_s) or ``external``.
    """

    name: str
    type: str
    publishers: tuple[str, ...]
    subscribers: tuple[str, ...]
    qos: str
    rate: str


CHAIN_QOS = "reliable, keep last 10 (realtime: best effort, 1)"
"""The control chain's QoS (:func:`traction_control.nodes.qos.control_profile`)."""

GRAPH = (  # with no delay to compensate (the default vehicle's): see DELAY_SUBSCRIPTIONS
    Topic(topics.CLOCK, "rosgraph_msgs/msg/Clock", ("plant_simulator",),
          ("state_estimator", "friction_map_server", "state_predictor", "nmpc_controller"),
          "best effort, depth 1 (lockstep: use_sim_time)", "step"),
    Topic(topics.WHEEL_SPEEDS, "traction_msgs/msg/WheelSpeeds", ("plant_simulator",),
          ("state_estimator",), "sensor data (lockstep: reliable)", "step"),
    Topic(topics.IMU, "sensor_msgs/msg/Imu", ("plant_simulator",), ("state_estimator",),
          "sensor data (lockstep: reliable)", "step"),
    Topic(topics.POWERTRAIN_STATE, "traction_msgs/msg/PowertrainState", ("plant_simulator",),
          ("state_estimator",), "sensor data (lockstep: reliable)", "step"),
    Topic(topics.GNSS_FIX, "sensor_msgs/msg/NavSatFix", ("plant_simulator",),
          ("state_estimator",), "sensor data (lockstep: reliable)",
          "receiver (10 Hz; a scenario with `gnss:`)"),
    Topic(topics.GNSS_VELOCITY, "geometry_msgs/msg/TwistWithCovarianceStamped",
          ("plant_simulator",), ("state_estimator",), "sensor data (lockstep: reliable)",
          "receiver (10 Hz; a scenario with `gnss:`)"),
    Topic(topics.DRIVER_REQUEST, "traction_msgs/msg/DriverRequest", ("plant_simulator",),
          ("nmpc_controller",), CHAIN_QOS, "step"),
    Topic(topics.VEHICLE_STATE, "traction_msgs/msg/VehicleState", ("state_estimator",),
          ("friction_map_server", "state_predictor"), CHAIN_QOS, "step"),
    Topic(topics.FRICTION_PREVIEW, "traction_msgs/msg/FrictionPreview", ("friction_map_server",),
          ("nmpc_controller",), CHAIN_QOS, "step"),
    Topic(topics.PREDICTED_STATE, "traction_msgs/msg/PredictedState", ("state_predictor",),
          ("nmpc_controller",), CHAIN_QOS, "step"),
    Topic(topics.TORQUE_COMMAND, "traction_msgs/msg/TorqueCommand", ("nmpc_controller",),
          ("plant_simulator", "state_predictor"), CHAIN_QOS, "step"),
    Topic(topics.CONTROLLER_DEBUG, "traction_msgs/msg/ControllerDebug", ("nmpc_controller",),
          (), CHAIN_QOS, "step"),
    Topic(topics.FRICTION_MAP, "traction_msgs/msg/FrictionMap", ("friction_map_server",), (),
          "reliable, transient local, depth 1", "latched"),
    Topic(topics.V2X_FRICTION_MAP, "traction_msgs/msg/FrictionMap", (),
          ("friction_map_server",), "reliable, transient local, depth 1", "external"),
    Topic(topics.GROUND_TRUTH, "traction_msgs/msg/GroundTruth", ("plant_simulator",), (),
          "reliable, keep last 1000 (for the recorder)", "step"),
    Topic(topics.DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray", NODES, (),
          "reliable, depth 50", "diagnostics"),
)

DELAY_SUBSCRIPTIONS = ((topics.FRICTION_PREVIEW, "state_predictor"),)
"""(topic, node): subscriptions only a run whose predictor integrates over a delay has
(:func:`traction_control.sim.stack.predicts_over_delay`). The predictor needs the friction
under the wheels now for that; without a delay it predicts from the state alone, beside
the map server rather than after it."""


V2X_TOPICS = (
    Topic(topics.V2X_FRICTION_MAP, "traction_msgs/msg/FrictionMap", (V2X_BRIDGE,),
          ("friction_map_server",), "reliable, transient local, depth 1", "latched"),
    Topic(topics.V2X_STATUS, "traction_msgs/msg/V2xStatus", (V2X_BRIDGE,), ("friction_map_server",),
          "reliable, keep last 10", "heartbeat"),
    Topic(topics.FRICTION_ESTIMATE, "traction_msgs/msg/FrictionEstimate", ("friction_map_server",),
          (V2X_BRIDGE,), "reliable, keep last 10", "step"),
)
"""What the V2X bridge adds: the verified cloud map, its heartbeat, the on-board estimates."""


def run_nodes(v2x: bool = False) -> tuple[str, ...]:
    """The nodes of a run: :data:`NODES`, plus the bridge with ``v2x``."""
    return ALL_NODES if v2x else NODES


def graph(v2x: bool = False, delay: bool = False) -> tuple[Topic, ...]:
    """The topics of a run: :data:`GRAPH`, with the bridge's (:data:`V2X_TOPICS`) for
    ``v2x``, with :data:`DELAY_SUBSCRIPTIONS` for ``delay`` (the predictor integrates over
    a delay)."""
    out = list(GRAPH)
    for topic, node in DELAY_SUBSCRIPTIONS if delay else ():
        out = [dataclasses.replace(t, subscribers=(node, *t.subscribers)) if t.name == topic
               else t for t in out]
    if not v2x:
        return tuple(out)
    bridge = {t.name: t for t in V2X_TOPICS}
    out = [dataclasses.replace(t, publishers=ALL_NODES) if t.name == topics.DIAGNOSTICS
           else bridge.pop(t.name, t) for t in out]
    return tuple(out) + tuple(bridge.values())


def expected_matches(v2x: bool = False, delay: bool = False) -> dict[str, dict[str, int]]:
    """Per node, the matched count each of its endpoints must reach before the run starts
    (``v2x`` and ``delay`` as in :func:`graph`).

    Keys are the diagnostics keys the nodes report (``pub <topic>``, ``sub <topic>``);
    only the data-flow topics between the nodes of the run are included.
    """
    out: dict[str, dict[str, int]] = {n: {} for n in run_nodes(v2x)}
    for t in graph(v2x, delay):
        if t.name in (topics.CLOCK, topics.DIAGNOSTICS) or not (t.publishers and t.subscribers):
            continue
        for node in t.publishers:
            out[node][f"pub {t.name}"] = len(t.subscribers)
        for node in t.subscribers:
            out[node][f"sub {t.name}"] = len(t.publishers)
    return out


def markdown_table(v2x: bool = False) -> str:
    """The topic table in Markdown (for the README); ``v2x``: with the bridge's topics.
    A subscriber of :data:`DELAY_SUBSCRIPTIONS` is marked ``(with a delay)``."""
    lines = ["| topic | type | publisher | subscribers | QoS | rate |", "|---|---|---|---|---|---|"]
    delayed = set(DELAY_SUBSCRIPTIONS)
    for t in graph(v2x, delay=True):
        subscribers = [f"{n} (with a delay)" if (t.name, n) in delayed else n
                       for n in t.subscribers]
        lines.append(f"| `{t.name}` | {t.type} | {', '.join(t.publishers) or '(V2X bridge)'} | "
                     f"{', '.join(subscribers) or '-'} | {t.qos} | {t.rate} |")
    return "\n".join(lines)
