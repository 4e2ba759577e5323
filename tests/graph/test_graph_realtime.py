"""Realtime graph: messages flow at the configured rates; stale and garbage inputs are safe.

These run the paper's experiment preset (T_s = 25 ms, N = 10, Table 1), the rate of its
vehicle tests. At the simulation preset's 200 Hz a 2-core machine runs the five Python nodes
at about 145-185 Hz (see the README's timing section); the lockstep tests cover that preset.
"""

from __future__ import annotations

import math
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import serialize_message
from geometry_msgs.msg import TwistWithCovarianceStamped
from sensor_msgs.msg import Imu, NavSatFix, NavSatStatus
from traction_msgs.msg import (DriverRequest, FrictionPreview, PredictedState, TorqueCommand,
                               VehicleState, WheelSpeeds)

from graph_probe import INJECTED, GraphProbe
from graph_scenarios import delayed_step_mu
from traction_control.control.command import MODES
from traction_control.graph.session import GraphSession, GraphSpec
from traction_control.graph.topology import DELAY_SUBSCRIPTIONS, GRAPH, NODES
from traction_control.nodes import convert, qos, topics
from traction_control.sim.experiment import Setup

PRESET = "experiment"
STEP_S = Setup.load(preset=PRESET).controller.horizon.step_s  # [s] T_s = 25 ms


def test_messages_flow_on_every_topic_at_the_configured_rates(tmp_path: Path) -> None:
    spec = GraphSpec("preview", mode="realtime", preset=PRESET)
    with GraphSession(spec, tmp_path) as session:
        probe = GraphProbe(session.domain_id)
        try:
            session.wait_ready()
            session.start()
            started = time.monotonic()
            session.wait_until(lambda s: time.monotonic() - started > 1.8, 10.0, "1.8 s of run")
            window = (started + 0.3, started + 1.8)
            rates = {t.name: probe.rate_hz(t.name, *window) for t in GRAPH}
            session.wait_finished()
            diagnostics = probe.messages(topics.DIAGNOSTICS)
            maps = probe.messages(topics.FRICTION_MAP)
        finally:
            probe.close()
    expected = 1.0 / STEP_S
    step_topics = [t.name for t in GRAPH if t.rate == "step"]
    low = {name: round(rates[name], 1) for name in step_topics
           if not 0.8 * expected <= rates[name] <= 1.1 * expected}
    assert not low, f"topics off the configured {expected:.0f} Hz: {low} (all: {rates})"
    reporters = {s.name for array in diagnostics for s in array.status}
    assert reporters == set(NODES)
    period_s = 0.25  # diagnostics_period_s of the graph runs (see GraphSession)
    assert rates[topics.DIAGNOSTICS] >= 0.8 * len(NODES) / period_s
    assert maps and maps[-1].segments and maps[-1].source == "scenario step-mu"


def _nan_wheels(stamp) -> WheelSpeeds:
    msg = WheelSpeeds(omega_fl=math.nan, omega_fr=1.0, omega_rl=1.0, omega_rr=math.inf)
    msg.header.stamp, msg.header.frame_id = stamp, INJECTED
    return msg


def _garbage(kind: str, stamp, points: int):
    """One injected message of ``kind`` with stamp ``stamp``."""
    if kind == "wheels":
        return _nan_wheels(stamp)
    if kind == "imu":
        msg = Imu()
        msg.linear_acceleration.x = math.nan
    elif kind == "gnss_no_fix":
        msg = NavSatFix(latitude=51.243, longitude=-0.589)
        msg.status.status = NavSatStatus.STATUS_NO_FIX
    elif kind == "gnss_nan":
        msg = NavSatFix(latitude=math.nan, longitude=-0.589)
    elif kind == "gnss_velocity_nan":
        msg = TwistWithCovarianceStamped()
        msg.twist.twist.linear.x = math.nan
    elif kind == "driver_nan":
        msg = DriverRequest(torque=math.nan, pedal=0.5)
    elif kind == "driver_negative":
        msg = DriverRequest(torque=-500.0, pedal=0.5)
    elif kind == "state":
        msg = VehicleState(speed=math.nan, position=1.0)
    elif kind == "preview":
        msg = FrictionPreview(distance=np.zeros(points), mu_left=np.full(points, math.nan),
                              mu_right=np.ones(points), sigma_ref_left=np.ones(points),
                              sigma_ref_right=np.ones(points))
        msg.source_stamp = stamp
    elif kind == "preview_short":
        msg = FrictionPreview(distance=np.zeros(3), mu_left=np.ones(3), mu_right=np.ones(3),
                              sigma_ref_left=np.ones(3), sigma_ref_right=np.ones(3))
        msg.source_stamp = stamp
    elif kind == "predicted":
        msg = PredictedState(torque=math.inf, omega_fl=1.0)
        msg.source_stamp = stamp
    elif kind == "state_truncated":  # bytes that end in the middle of the message
        msg = VehicleState(speed=1.0, position=1.0)
        msg.header.stamp, msg.header.frame_id = stamp, INJECTED
        return serialize_message(msg)[:60]
    else:
        raise ValueError(kind)
    msg.header.stamp, msg.header.frame_id = stamp, INJECTED
    return msg


GARBAGE = {  # kind -> (topic, type, QoS, nodes that must count it rejected); the predictor
    # also hears the preview with a delay to integrate over (DELAY_SUBSCRIPTIONS)
    "wheels": (topics.WHEEL_SPEEDS, WheelSpeeds, qos.SENSOR, ("state_estimator",)),
    "imu": (topics.IMU, Imu, qos.SENSOR, ("state_estimator",)),
    "gnss_no_fix": (topics.GNSS_FIX, NavSatFix, qos.SENSOR, ("state_estimator",)),
    "gnss_nan": (topics.GNSS_FIX, NavSatFix, qos.SENSOR, ("state_estimator",)),
    "gnss_velocity_nan": (topics.GNSS_VELOCITY, TwistWithCovarianceStamped, qos.SENSOR,
                          ("state_estimator",)),
    "driver_nan": (topics.DRIVER_REQUEST, DriverRequest, qos.CONTROL_LATEST, ("nmpc_controller",)),
    "driver_negative": (topics.DRIVER_REQUEST, DriverRequest, qos.CONTROL_LATEST,
                        ("nmpc_controller",)),
    "state": (topics.VEHICLE_STATE, VehicleState, qos.CONTROL_LATEST,
              ("friction_map_server", "state_predictor")),
    "preview": (topics.FRICTION_PREVIEW, FrictionPreview, qos.CONTROL_LATEST,
                ("nmpc_controller",)),
    "preview_short": (topics.FRICTION_PREVIEW, FrictionPreview, qos.CONTROL_LATEST,
                      ("nmpc_controller",)),
    "predicted": (topics.PREDICTED_STATE, PredictedState, qos.CONTROL_LATEST,
                  ("nmpc_controller",)),
    "state_truncated": (topics.VEHICLE_STATE, VehicleState, qos.CONTROL_LATEST,
                        ("friction_map_server", "state_predictor")),
}


def _rejected(diagnostics: list[DiagnosticArray]) -> dict[str, dict[str, int]]:
    """Per node, its latest ``rejected <topic>`` counters."""
    out: dict[str, dict[str, int]] = {}
    for array in diagnostics:
        for status in array.status:
            out[status.name] = {kv.key[len("rejected "):]: int(kv.value) for kv in status.values
                                if kv.key.startswith("rejected ")}
    return out


@pytest.mark.parametrize("delayed", [False, True], ids=["no-delay", "delay40ms"])
def test_garbage_inputs_are_refused_counted_and_never_raise_torque_above_driver(
        tmp_path: Path, delayed: bool) -> None:
    spec = GraphSpec("preview", mode="realtime", preset=PRESET,
                     **({"scenario": delayed_step_mu(tmp_path)} if delayed else {}))
    points = Setup.load(preset=PRESET).controller.horizon.horizon_steps + 1
    with GraphSession(spec, tmp_path) as session:
        probe = GraphProbe(session.domain_id, topics=(topics.TORQUE_COMMAND,
                                                      topics.DRIVER_REQUEST, topics.DIAGNOSTICS))
        try:
            session.wait_ready()
            session.start()
            session.wait_until(lambda s: s.step()[0] > 8, 20.0, "the run to be under way")
            sent = 0
            for _ in range(30):  # about 0.9 s of injection, every kind each round
                # stamps of the live samples, so that garbage competes with real data
                live = probe.messages(topics.DRIVER_REQUEST)
                stamp = live[-1].header.stamp if live else convert.stamp(0.0)
                for kind, (topic, msg_type, profile, _) in GARBAGE.items():
                    probe.publisher(topic, msg_type, profile).publish(
                        _garbage(kind, stamp, points))
                    sent += 1
                session.spin_for(0.03)
            session.wait_finished()
            session.spin_for(0.6)
            commands = probe.messages(topics.TORQUE_COMMAND)
            requests = {convert.nanoseconds(m.header.stamp): m.torque
                        for m in probe.messages(topics.DRIVER_REQUEST)}
            rejected = _rejected(probe.messages(topics.DIAGNOSTICS))
        finally:
            probe.close()
        trace = session.result().trace
    assert sent == 30 * len(GARBAGE)
    for kind, (topic, _, _, nodes) in GARBAGE.items():
        if delayed:
            nodes = (*(n for t, n in DELAY_SUBSCRIPTIONS if t == topic), *nodes)
        for node in nodes:
            assert rejected.get(node, {}).get(topic, 0) >= 1, (
                f"{node} did not count any rejected message on {topic} ({kind}): {rejected}")
    assert rejected["nmpc_controller"][topics.DRIVER_REQUEST] >= 20
    # without a delay the predictor does not subscribe the preview at all
    assert (topics.FRICTION_PREVIEW in rejected["state_predictor"]) == delayed
    assert len(commands) > 60
    torque = np.array([c.torque_mod for c in commands])
    driver = np.array([c.torque_driver for c in commands])
    assert np.all(np.isfinite(torque)) and np.all(torque >= 0.0)
    assert np.all(torque <= driver), "a command exceeded the driver's request it was made for"
    for c in commands:  # and never above what the plant's driver asked at that instant
        request = requests.get(convert.nanoseconds(c.source_stamp))
        if request is not None:
            assert c.torque_mod <= request + 1e-9
    assert np.all(np.isfinite(trace["torque_mod_nm"][np.isfinite(trace["torque_driver_nm"])]))


def _reverted_since(plant: dict[str, str], since_s: float) -> bool:
    """The plant's status reports a revert to the driver's torque after ``since_s``."""
    return float(plant.get("reverted_at_monotonic_s", "-inf")) > since_s


def test_killing_the_controller_makes_the_plant_revert_within_its_timeout(tmp_path: Path) -> None:
    timeout_s = 0.05
    spec = GraphSpec("nmpc", mode="realtime", preset=PRESET,
                     overrides={"plant_simulator": {"command_timeout_s": timeout_s}})
    with GraphSession(spec, tmp_path) as session:
        session.wait_ready()
        session.start()
        session.wait_until(lambda s: s.step()[0] > 30, 20.0, "0.75 s of run")
        plant = session.monitor.plant()
        assert plant["torque_source"] == "controller"
        killed_at = time.monotonic()
        controller = session.processes.kill("nmpc_controller", signal.SIGKILL)
        # a revert after the kill: under load a late command can make the plant revert
        # before it, and the report keeps the last revert's time (the same monotonic clock)
        session.wait_until(lambda s: _reverted_since(s.monitor.plant(), killed_at), 5.0,
                           "the plant to report reverting to the driver's torque")
        reverted_at = float(session.monitor.plant()["reverted_at_monotonic_s"])
        assert session.monitor.plant()["torque_source"] == "driver"
        session.wait_finished()
        trace = session.result().trace
        summary = session.summary()
    assert controller.popen.wait(timeout=5) == -signal.SIGKILL
    measured = reverted_at - killed_at
    print(f"\nplant reverted {measured * 1e3:.1f} ms after the controller was killed "
          f"(timeout {timeout_s * 1e3:.0f} ms, T_s {STEP_S * 1e3:.0f} ms)")
    assert 0.0 < measured <= timeout_s + 2 * STEP_S + 0.02
    assert summary["steps_driver_torque"] > 40
    # after the kill every remaining step applied exactly the driver's torque
    tail = slice(-40, None)
    np.testing.assert_array_equal(trace["torque_mod_nm"][tail], trace["torque_driver_nm"][tail])
    assert np.all(trace["mode"][tail] == MODES.index("passthrough"))
    assert np.any(trace["mode"][:30] == MODES.index("nmpc"))


@pytest.fixture(autouse=True)
def _isolated_range(monkeypatch: pytest.MonkeyPatch) -> None:
    """The probe's context joins with loopback-only discovery, as the graph's nodes do."""
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_STATIC_PEERS", "")


def test_a_controller_with_stale_inputs_passes_the_driver_torque_through(tmp_path: Path) -> None:
    spec = GraphSpec("preview", mode="realtime", preset=PRESET)
    with GraphSession(spec, tmp_path) as session:
        probe = GraphProbe(session.domain_id, topics=(topics.TORQUE_COMMAND, topics.DIAGNOSTICS))
        try:
            session.wait_ready()
            session.start()
            session.wait_until(lambda s: s.step()[0] > 30, 20.0, "0.75 s of run")
            killed_at = time.monotonic()
            session.processes.kill("state_predictor", signal.SIGKILL)
            session.wait_finished()
            session.spin_for(0.6)
            received = list(probe.received[topics.TORQUE_COMMAND])
            statuses = [s for _, a in probe.received[topics.DIAGNOSTICS] for s in a.status
                        if s.name == "nmpc_controller"]
        finally:
            probe.close()
        summary = session.summary()
    after = [m for t, m in received if t > killed_at + 0.1]
    assert len(after) > 20, "the controller stopped commanding when its inputs went stale"
    assert all(m.mode == TorqueCommand.MODE_PASSTHROUGH and m.torque_mod == m.torque_driver
               for m in after)
    assert any(m.torque_mod > 50.0 for m in after)  # the driver's torque, not a cut to 0
    before = [m for t, m in received if t < killed_at]
    assert any(m.mode == TorqueCommand.MODE_PREVIEW for m in before)
    warned = [s for s in statuses if s.level == s.WARN and "predicted" in s.message]
    assert warned, [s.message for s in statuses]
    assert summary.get("steps_driver_torque", 0) <= 3  # commands kept coming: no plant revert
