"""The lockstep graph's floor: its five processes, topics, message types and QoS, with
callbacks that only join their inputs by stamp and forward a message.

What the lockstep graph costs before the nodes do any work of their own: each role
subscribes and publishes what its node does in lockstep (``/clock`` to the four stack
nodes under ``use_sim_time``, the three sensor streams reliable, the control chain
reliable with depth 10, the preview with N+1 points per array), spun by the same
executor (:func:`traction_control.nodes.runtime.make_executor`), the messages read from and
written to their bytes as the nodes do (:mod:`~traction_control.nodes.wire`). Nothing is
estimated, sampled, predicted or solved: each node publishes one message, built once, with
the stamp of the step. The plant publishes step k+1 once the command of step k arrives, like the
lockstep plant, and times each step's chain.

Run by :func:`traction_control.graph.floor.run_floor` (``traction bench``), one process per
role: ``python -m traction_control.nodes.floor ROLE --ros-args -p control_dir:=DIR ...``.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.subscription import Subscription
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu
from traction_msgs.msg import (DriverRequest, FrictionPreview, PowertrainState, PredictedState,
                               TorqueCommand, VehicleState, WheelSpeeds)

from traction_control.graph.topology import GRAPH, Topic, expected_matches
from traction_control.nodes import qos, topics, wire
from traction_control.nodes.convert import BODY_FRAME, NS_PER_S, doubles, nanoseconds
from traction_control.nodes.matching import StampMatcher
from traction_control.nodes.params import ParamSpec
from traction_control.nodes.runtime import run_node

STEP_NS = 5_000_000  # T_s of the simulation preset [ns]
RESEND_S = 2.0  # [s] wall time without the step's command before the plant sends it again
CONTROL = qos.control_profile(True)  # in lockstep also the sensor streams' profile
assert qos.sensor_profile(True) == CONTROL

TYPES: dict[str, type] = {
    topics.CLOCK: ClockMsg, topics.WHEEL_SPEEDS: WheelSpeeds, topics.IMU: Imu,
    topics.POWERTRAIN_STATE: PowertrainState, topics.DRIVER_REQUEST: DriverRequest,
    topics.VEHICLE_STATE: VehicleState, topics.FRICTION_PREVIEW: FrictionPreview,
    topics.PREDICTED_STATE: PredictedState, topics.TORQUE_COMMAND: TorqueCommand}
JOINED = {  # the inputs each node joins by stamp before it publishes; the others it only
    # hears (the predictor the command, as the real one records it)
    "plant_simulator": (topics.TORQUE_COMMAND,),
    "state_estimator": (topics.WHEEL_SPEEDS, topics.IMU, topics.POWERTRAIN_STATE),
    "friction_map_server": (topics.VEHICLE_STATE,),
    "state_predictor": (topics.VEHICLE_STATE,),
    "nmpc_controller": (topics.DRIVER_REQUEST, topics.FRICTION_PREVIEW,
                        topics.PREDICTED_STATE)}


def step_topics(node: str) -> tuple[list[Topic], list[Topic]]:
    """What ``node`` publishes and subscribes once per step in the graph
    (:data:`~traction_control.graph.topology.GRAPH`): the topics it publishes that have a
    subscriber, and those it subscribes but ``/clock`` (rclpy's time source subscribes
    that under ``use_sim_time``)."""
    step = [t for t in GRAPH if t.rate == "step"]
    return ([t for t in step if node in t.publishers and t.subscribers],
            [t for t in step if node in t.subscribers and t.name != topics.CLOCK])


def set_stamp(msg: Any, stamp_ns: int) -> None:
    """Put ``stamp_ns`` [ns] into ``msg.header.stamp``."""
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, NS_PER_S)


class FloorNode(Node):
    """One node of the floor: the step topics the graph gives it, its inputs joined by
    stamp, each of its messages built once. It writes ``ready-<name>`` into
    ``control_dir`` once its endpoints have the matches the graph's run waits for
    (:func:`~traction_control.graph.topology.expected_matches`: a message sent before
    would be lost)."""

    PARAMETERS = (ParamSpec("points", 51, "points of each preview array, N + 1 [-]",
                            limits=(1, 10000)),
                  ParamSpec("control_dir", "", "directory of the ready files"))
    ROLE = ""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(self.ROLE, **kwargs)
        self.control_dir = Path(str(self.declare_parameter("control_dir", "").value))
        points = int(self.declare_parameter("points", 51).value)
        self.matcher = StampMatcher(JOINED[self.ROLE])
        expected = expected_matches()[self.ROLE]
        self.peers: list[tuple[Publisher | Subscription, int]] = []
        self.outputs: list[tuple[Publisher, Any]] = []
        published, subscribed = step_topics(self.ROLE)
        for topic in published:
            msg = TYPES[topic.name]()
            if hasattr(msg, "header"):
                msg.header.frame_id = BODY_FRAME
            if topic.name == topics.FRICTION_PREVIEW:
                for field in ("distance", "mu_left", "mu_right", "sigma_ref_left",
                              "sigma_ref_right"):
                    setattr(msg, field, doubles(np.full(points, 0.5)))
            profile = qos.CLOCK if topic.name == topics.CLOCK else CONTROL
            publisher = self.create_publisher(TYPES[topic.name], topic.name, profile)
            self.outputs.append((publisher, msg))
            self.peers.append((publisher, expected.get(f"pub {topic.name}", 0)))
        for topic in subscribed:
            subscription = self.create_subscription(
                TYPES[topic.name], topic.name,
                wire.decoding(TYPES[topic.name], self._callback(topic.name), self._refuse),
                CONTROL, raw=True)
            self.peers.append((subscription, expected.get(f"sub {topic.name}", 0)))
        self.ready = False
        # steady: a node on simulated time sees none pass before the plant starts
        self.create_timer(0.01, self.supervise, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _callback(self, topic: str) -> Callable[[Any], None]:
        if topic not in self.matcher.names:
            return lambda msg: None

        def on_message(msg: Any) -> None:
            stamp_ns = nanoseconds(msg.header.stamp)
            if self.matcher.put(topic, stamp_ns, msg) is not None:
                self.on_set(stamp_ns)
        return on_message

    def _refuse(self, why: str) -> None:
        self.get_logger().error(f"undecodable message: {why}")

    def on_set(self, stamp_ns: int) -> None:
        """All inputs of ``stamp_ns`` are there: publish with that stamp (and as the source
        stamp, where the message has one)."""
        for publisher, msg in self.outputs:
            set_stamp(msg, stamp_ns)
            if hasattr(msg, "source_stamp"):
                msg.source_stamp = msg.header.stamp
            publisher.publish(wire.encoded(msg))

    def matched(self) -> bool:
        """True when every endpoint has all its peers."""
        return all((e.get_subscription_count() if isinstance(e, Publisher)
                    else e.get_publisher_count()) >= n for e, n in self.peers)

    def supervise(self) -> None:
        """Announce readiness once :meth:`matched`."""
        if not self.ready and self.matched():
            self.ready = True
            (self.control_dir / f"ready-{self.ROLE}").touch()


class FloorPlant(FloorNode):
    """plant_simulator's step topics: /clock and the four streams of a sample out, the
    command in (and the state and preview heard). Once ready it starts when ``go``
    appears in ``control_dir``, publishes step k+1 when the command of step k arrives, and
    after ``steps`` steps writes ``result.json`` there: wall time, realtime factor, the
    chain's latencies (from the sample going out to its command) and ``resends`` (steps
    sent again after :data:`RESEND_S` without their command: 0 in a healthy run)."""

    PARAMETERS = (ParamSpec("steps", 2000, "lockstep steps to run [-]", limits=(1, 10**7)),
                  ParamSpec("control_dir", "", "directory of the ready, go and result files"))
    ROLE = "plant_simulator"

    def __init__(self) -> None:
        super().__init__()  # on the wall clock, as the lockstep plant
        self.steps = int(self.declare_parameter("steps", 2000).value)
        self.step = -1  # the step whose command is awaited; -1: not started
        self.latencies_s = np.zeros(self.steps)
        self.sent_at = self.started_at = 0.0
        self.resends = 0

    def supervise(self) -> None:
        """Announce readiness, start on ``go``, resend a late step."""
        if not self.ready:
            super().supervise()
        elif self.step < 0 and (self.control_dir / "go").exists():
            self.started_at = time.perf_counter()
            self.send(0)
        elif 0 <= self.step < self.steps and time.perf_counter() - self.sent_at > RESEND_S:
            self.resends += 1
            self.send(self.step)

    def send(self, step: int) -> None:
        """Publish /clock and the sample of ``step``."""
        self.step = step
        stamp_ns = step * STEP_NS
        self.sent_at = time.perf_counter()
        for publisher, msg in self.outputs:
            if isinstance(msg, ClockMsg):
                msg.clock.sec, msg.clock.nanosec = divmod(stamp_ns, NS_PER_S)
            else:
                set_stamp(msg, stamp_ns)
            publisher.publish(wire.encoded(msg))

    def on_set(self, stamp_ns: int) -> None:
        """A command: if it is the awaited step's, time its chain, then the next step (or
        the end)."""
        if stamp_ns != self.step * STEP_NS or not 0 <= self.step < self.steps:
            return
        now = time.perf_counter()
        self.latencies_s[self.step] = now - self.sent_at
        if self.step + 1 < self.steps:
            self.send(self.step + 1)
            return
        self.step = self.steps
        wall = now - self.started_at
        ms = 1e3 * self.latencies_s
        result = {"steps": self.steps, "wall_time_s": wall,
                  "realtime_factor": self.steps * STEP_NS / NS_PER_S / wall,
                  "latency_ms_p50": float(np.median(ms)),
                  "latency_ms_p99": float(np.percentile(ms, 99)),
                  "latency_ms_max": float(ms.max()), "resends": self.resends}
        path = self.control_dir / "result.json"
        path.with_suffix(".tmp").write_text(json.dumps(result), encoding="utf-8")
        path.with_suffix(".tmp").replace(path)


def _stack_role(name: str) -> type[FloorNode]:
    def init(self: FloorNode) -> None:
        FloorNode.__init__(self, parameter_overrides=[Parameter("use_sim_time", value=True)])
    return type(f"Floor_{name}", (FloorNode,), {
        "ROLE": name, "__init__": init,
        "__doc__": f"{name}'s step topics, on simulated time.\n\n{FloorNode.__doc__}"})


ROLES: dict[str, type[FloorNode]] = {
    "plant_simulator": FloorPlant,
    **{name: _stack_role(name) for name in JOINED if name != "plant_simulator"}}


def main(args: Sequence[str] | None = None) -> int:
    """``python -m traction_control.nodes.floor ROLE [--ros-args ...]``."""
    argv = list(sys.argv if args is None else args)
    if len(argv) < 2 or argv[1] not in ROLES:
        print(f"usage: python -m traction_control.nodes.floor {{{','.join(ROLES)}}} "
              "[--ros-args -p NAME:=VALUE ...]\n\n" + (__doc__ or ""), file=sys.stderr)
        return 0 if {"-h", "--help"} & set(argv[1:2]) else 2
    role = argv.pop(1)
    return run_node(ROLES[role], f"floor {role}", argv)


if __name__ == "__main__":
    sys.exit(main())
