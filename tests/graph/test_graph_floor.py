"""The lockstep graph's floor: the graph's five processes, step topics and QoS with
callbacks that only forward, run for real over Fast DDS (``traction bench``'s
``lockstep_floor``)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from traction_control.graph.floor import run_floor
from traction_control.graph.processes import GraphError
from traction_control.graph.topology import NODES
from traction_control.nodes import topics
from traction_control.nodes.floor import JOINED, step_topics


def test_the_floor_runs_every_step_in_lockstep_and_says_what_a_step_costs(tmp_path) -> None:
    result = run_floor(tmp_path, steps=300, timeout_s=90.0)
    assert result["steps"] == 300 and result["resends"] == 0
    assert result["realtime_factor"] == pytest.approx(300 * 0.005 / result["wall_time_s"])
    assert 0.0 < result["latency_ms_p50"] <= result["latency_ms_p99"] <= result["latency_ms_max"]
    assert result["latency_ms_max"] < 1e3 * result["wall_time_s"]
    assert set(result["node_cpu_s"]) == set(NODES)
    assert all(0.0 < cpu < 60.0 for cpu in result["node_cpu_s"].values())
    for node in NODES:  # each process was ready (matched) before the plant started
        assert (tmp_path / "control" / f"ready-{node}").exists()


def test_each_node_of_the_floor_has_its_nodes_step_topics() -> None:
    """From the graph's topology: every topic with a message per step that has a
    subscriber (not the ground truth and the controller's debug, which go out only to a
    recorder), and every subscription but /clock (rclpy's time source makes that one)."""
    expected = {
        "plant_simulator": ({topics.CLOCK, topics.WHEEL_SPEEDS, topics.IMU,
                             topics.POWERTRAIN_STATE, topics.DRIVER_REQUEST},
                            {topics.TORQUE_COMMAND}),
        "state_estimator": ({topics.VEHICLE_STATE},
                            {topics.WHEEL_SPEEDS, topics.IMU, topics.POWERTRAIN_STATE}),
        "friction_map_server": ({topics.FRICTION_PREVIEW}, {topics.VEHICLE_STATE}),
        "state_predictor": ({topics.PREDICTED_STATE},
                            {topics.VEHICLE_STATE, topics.TORQUE_COMMAND}),
        "nmpc_controller": ({topics.TORQUE_COMMAND},
                            {topics.DRIVER_REQUEST, topics.FRICTION_PREVIEW,
                             topics.PREDICTED_STATE})}
    for node in NODES:
        published, subscribed = step_topics(node)
        assert ({t.name for t in published}, {t.name for t in subscribed}) == expected[node]
        assert set(JOINED[node]) <= expected[node][1]  # a join it can never complete: stalls


def test_a_floor_process_that_dies_stops_the_run_naming_it(tmp_path, monkeypatch) -> None:
    import traction_control.graph.floor as floor
    monkeypatch.setattr(floor, "MODULE", "traction_control.nodes.no_such_module")
    with pytest.raises(GraphError, match="node plant_simulator exited with status 1"):
        run_floor(tmp_path, steps=10, timeout_s=30.0)


def test_the_floor_modules_usage() -> None:
    out = subprocess.run([sys.executable, "-m", "traction_control.nodes.floor", "--help"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "usage: python -m traction_control.nodes.floor" in out.stderr
    bad = subprocess.run([sys.executable, "-m", "traction_control.nodes.floor", "plant"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "{plant_simulator,state_estimator" in bad.stderr
