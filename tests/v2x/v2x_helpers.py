"""Helpers of the V2X tests: a real cloud service process, real node processes, a probe.

Everything is real: ``traction cloud serve --insecure-loopback`` as a subprocess (plain TCP on
127.0.0.1, signed maps), ``v2x_bridge`` and ``friction_map_server`` as their ament
executables on an isolated ROS domain, and a probe participant (its own rclpy context,
spun in a thread) that publishes vehicle states and records what the nodes publish.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path
from typing import Any, Callable, Iterable

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger
from traction_msgs.msg import (FrictionEstimate, FrictionMap, FrictionPreview, V2xStatus,
                               VehicleState)

from traction_control.cloud.client import ClientSettings, FrictionCloudClient
from traction_control.cloud.errors import CloudConnectionError
from traction_control.cloud.signing import load_public_key, write_key_pair
from traction_control.cloud.zenoh_config import insecure_config
from traction_control.graph.processes import ProcessGroup
from traction_control.nodes import convert, qos, topics

ROAD = "step-mu"
OK, WARN = 0, 1  # diagnostic_msgs/DiagnosticStatus levels, as the probe reports them
SERVICE_ID = "svc-test"


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def wait_for(condition: Callable[[], Any], timeout_s: float, what: str) -> Any:
    """Poll ``condition()`` until it returns something true; returns it."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = condition()
        if value:
            return value
        assert time.monotonic() < deadline, f"timed out after {timeout_s} s waiting for {what}"
        time.sleep(0.02)


class CloudService:
    """``traction cloud serve`` on a fixed loopback endpoint; can be killed and restarted
    with the same store and signing key."""

    def __init__(self, work_dir: Path) -> None:
        work_dir.mkdir(parents=True, exist_ok=True)
        self.work_dir = work_dir
        self.key, self.public = work_dir / "map_signing.key", work_dir / "map_signing.pub"
        write_key_pair(self.key, self.public)
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.proc: subprocess.Popen[bytes] | None = None
        self.starts = 0

    def start(self, timeout_s: float = 30.0) -> None:
        """Start the service and wait for its ``ready`` line."""
        self.starts += 1
        log = self.work_dir / f"service-{self.starts}.log"
        self._log = open(log, "wb")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "traction_control.cloud.cli", "serve", "--insecure-loopback",
             "--listen", self.endpoint, "--db", str(self.work_dir / "friction.sqlite"),
             "--signing-key", str(self.key), "--service-id", SERVICE_ID, "--roads", ROAD],
            stdout=subprocess.DEVNULL, stderr=self._log, start_new_session=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"})
        wait_for(lambda: "ready" in log.read_text(errors="replace") or self.proc.poll() is not None,
                 timeout_s, "the cloud service")
        assert self.proc.poll() is None, log.read_text(errors="replace")

    def kill(self) -> None:
        """SIGKILL (a crash: no clean-up, the vehicles' TCP links drop)."""
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=10)
        self._log.close()

    def stop(self) -> None:
        """SIGTERM (SIGKILL if it does not end)."""
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.kill()
        if not self._log.closed:
            self._log.close()

    def client(self, vehicle_id: str) -> FrictionCloudClient:
        """A connected loopback client trusting this service's key."""
        settings = ClientSettings(vehicle_id=vehicle_id,
                                  trusted_keys=(load_public_key(self.public),))
        return wait_for(lambda: _try_connect(self.endpoint, settings), 10.0, "a client session")

    def seed(self, pieces: Iterable[tuple[float, float, float]]) -> None:
        """Submit (start_m, end_m, mu) for both wheel tracks, confidence 1, acknowledged."""
        with self.client("seeder") as client:
            for start, end, mu in pieces:
                ack = client.submit(ROAD, start, end, "both", mu=mu, confidence=1.0)
                assert ack.get("accepted"), ack

    def bridge_params(self) -> dict[str, Any]:
        """v2x_bridge parameters that connect to this service."""
        return {"insecure_loopback": True, "connect": self.endpoint,
                "trusted_keys": str(self.public), "vehicle_id": "veh-test"}


def _try_connect(endpoint: str, settings: ClientSettings) -> FrictionCloudClient | None:
    try:
        return FrictionCloudClient.connect(insecure_config(mode="client", connect=[endpoint]),
                                           settings)
    except CloudConnectionError:
        return None


def _ros_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


def start_v2x_nodes(group: ProcessGroup, executables: Path, repo: Path, env: dict[str, str],
                    log_dir: Path, *, bridge: dict[str, Any] | None,
                    map_server: dict[str, Any] | None = None) -> None:
    """Start friction_map_server (V2X only, realtime, preview) and, unless ``bridge`` is None,
    v2x_bridge with these parameters."""
    shared = {"lockstep": False, "use_sim_time": False, "configuration": "preview",
              "diagnostics_period_s": 0.2}
    server = {"v2x_enabled": True, "scenario_map": False, **(map_server or {})}
    nodes = [("friction_map_server", server)] + ([("v2x_bridge", bridge)] if bridge else [])
    for name, params in nodes:
        args = [str(executables / name), "--ros-args", "--params-file",
                str(repo / "config/traction_control.yaml")]
        for key, value in {**shared, **params}.items():
            args += ["-p", f"{name}:{key}:={_ros_value(value)}"]
        group.start(name, args, env, log_dir / f"{name}.log")


def wait_connected(probe: "Probe", bridge: bool = True, timeout_s: float = 30.0) -> None:
    """Wait until the probe hears the map server (and, with ``bridge``, the bridge's status
    and the map server reports the link up: it has heard a heartbeat with link_up itself, so
    the first preview is not refused for "V2X link down")."""
    wait_for(lambda: probe.status("friction_map_server"), timeout_s, "the map server's status")
    if bridge:
        wait_for(lambda: probe.messages(topics.V2X_STATUS), timeout_s, "the bridge's heartbeat")
        wait_for(lambda: probe.status("v2x_bridge"), timeout_s, "the bridge's status")
        wait_for(lambda: probe.value("friction_map_server", "link") == "up", timeout_s,
                 "the map server to hear the link up")


def vehicle_state(time_s: float, position_m: float, speed_mps: float) -> VehicleState:
    """A plausible state estimate rolling without slip (radius 0.3 m)."""
    omega = speed_mps / 0.3
    msg = VehicleState(speed=speed_mps, position=position_m, acceleration=0.0, omega_fl=omega,
                       omega_fr=omega, slip_speed_fl=0.0, slip_speed_fr=0.0, slip_ratio_fl=0.0,
                       slip_ratio_fr=0.0, fz_fl=3900.0, fz_fr=3900.0, motor_torque=50.0)
    msg.header.stamp = convert.stamp(time_s)
    msg.header.frame_id = "probe"
    return msg


DEEP_RELIABLE = QoSProfile(depth=500, reliability=ReliabilityPolicy.RELIABLE)
DEEP_BEST_EFFORT = QoSProfile(depth=500, reliability=ReliabilityPolicy.BEST_EFFORT)
"""For the realtime control chain, whose writers are best effort."""


class Probe:
    """A participant on the test's domain: records the V2X topics, publishes states."""

    TOPICS = ((topics.V2X_FRICTION_MAP, FrictionMap, qos.LATCHED),
              (topics.FRICTION_MAP, FrictionMap, qos.LATCHED),
              (topics.V2X_STATUS, V2xStatus, DEEP_RELIABLE),
              (topics.FRICTION_PREVIEW, FrictionPreview, DEEP_BEST_EFFORT),
              (topics.FRICTION_ESTIMATE, FrictionEstimate, DEEP_RELIABLE),
              (topics.DIAGNOSTICS, DiagnosticArray, DEEP_RELIABLE))

    def __init__(self, domain_id: int) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node("v2x_probe", context=self.context)
        self._arrived = threading.Condition()  # guards received; notified on each message
        self.received: dict[str, list[tuple[float, Any]]] = defaultdict(list)
        for topic, msg_type, profile in self.TOPICS:
            self.node.create_subscription(msg_type, topic, lambda m, t=topic: self._on(t, m),
                                          profile)
        self.state_pub = self.node.create_publisher(VehicleState, topics.VEHICLE_STATE,
                                                    qos.CONTROL)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._drive: threading.Thread | None = None
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _on(self, topic: str, msg: Any) -> None:
        with self._arrived:
            self.received[topic].append((time.monotonic(), msg))
            self._arrived.notify_all()

    def wait_count(self, topic: str, count: int, timeout_s: float, what: str) -> None:
        """Wait until ``count`` messages have arrived on ``topic``; fail naming ``what``."""
        with self._arrived:
            assert self._arrived.wait_for(lambda: len(self.received[topic]) >= count,
                                          timeout_s), \
                f"timed out after {timeout_s} s waiting for {what}"

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def timed(self, topic: str) -> list[tuple[float, Any]]:
        """(monotonic receipt time [s], message) on ``topic`` so far."""
        with self._arrived:
            return list(self.received[topic])

    def messages(self, topic: str) -> list[Any]:
        """Messages received on ``topic`` so far."""
        return [m for _, m in self.timed(topic)]

    def status(self, node: str) -> tuple[int, str, dict[str, str]] | None:
        """The latest (level, message, values) of ``node`` on /diagnostics."""
        for array in reversed(self.messages(topics.DIAGNOSTICS)):
            for status in array.status:
                if status.name == node:
                    level = status.level
                    level = level[0] if isinstance(level, bytes) else int(level)
                    return level, status.message, {kv.key: kv.value for kv in status.values}
        return None

    def value(self, node: str, key: str, default: str = "") -> str:
        """One key of ``node``'s latest status."""
        status = self.status(node)
        return status[2].get(key, default) if status else default

    def drive(self, states: Callable[[float], tuple[float, float]], rate_hz: float = 50.0) -> None:
        """Publish states in a thread: ``states(t) -> (position_m, speed_mps)``, t wall [s]."""
        def run() -> None:
            start = time.monotonic()
            k = 0
            while not self._stop.is_set():
                t = k / rate_hz
                position, speed = states(t)
                self.state_pub.publish(vehicle_state(t, position, speed))
                k += 1
                time.sleep(max(0.0, start + k / rate_hz - time.monotonic()))
        self._drive = threading.Thread(target=run, daemon=True)
        self._drive.start()

    def replay(self, messages: list[VehicleState], step_s: float,
               answered_on: str | None = None, timeout_s: float = 5.0) -> None:
        """Publish recorded states at their pace (one every ``step_s`` [s]), then return.

        With ``answered_on``, each state waits for the answer to the one before on that
        topic (one message per state, as the graph's lockstep does; a slower receiver then
        delays the replay instead of losing states from the lockstep QoS's ten-deep
        history), and a state without an answer within ``timeout_s`` fails the test.
        """
        answered = len(self.timed(answered_on)) if answered_on else 0
        start = time.monotonic()
        for k, msg in enumerate(messages):
            self.state_pub.publish(msg)
            if answered_on:
                self.wait_count(answered_on, answered + k + 1, timeout_s,
                                f"an answer on {answered_on} to state {k + 1} of "
                                f"{len(messages)}")
            time.sleep(max(0.0, start + (k + 1) * step_s - time.monotonic()))

    def trigger(self, service: str, timeout_s: float = 10.0) -> Trigger.Response:
        """Call a std_srvs/Trigger service."""
        client = self.node.create_client(Trigger, service)
        assert client.wait_for_service(timeout_sec=timeout_s), service
        future = client.call_async(Trigger.Request())
        wait_for(future.done, timeout_s, f"an answer from {service}")
        return future.result()

    def close(self) -> None:
        """Stop publishing and spinning; leave the domain."""
        self._stop.set()
        if self._drive is not None:
            self._drive.join(timeout=5.0)
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()
