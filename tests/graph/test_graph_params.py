"""Node executables: --help, parameters refused with a message naming them, live changes."""

from __future__ import annotations

import math
import os
import subprocess
import time
from pathlib import Path

import pytest
import rclpy
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from graph_probe import GraphProbe

from traction_control.cpu_latency import DEVICE, system_limit_us
from traction_control.graph.processes import ProcessGroup
from traction_control.graph.topology import NODES, STACK_EXECUTABLE, STACK_NODES
from traction_control.nodes import topics
from traction_control.nodes.context import load_context
from traction_control.nodes.runtime import EXIT_CONFIG_ERROR
from traction_control.sched_fifo import fifo_permitted, thread_policies


def _params_file(repo: Path) -> list[str]:
    return ["--ros-args", "--params-file", str(repo / "config" / "traction_control.yaml")]


def test_every_executable_has_help_and_exits_without_spinning(node_executables: Path,
                                                              isolated_env: dict) -> None:
    started = time.monotonic()
    runs = {name: subprocess.Popen([str(node_executables / name), "--help"], env=isolated_env,
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for name in (*NODES, STACK_EXECUTABLE)}
    for name, process in runs.items():
        out, err = process.communicate(timeout=60)
        assert process.returncode == 0, err
        assert f"ros2 run traction_control {name}" in out
        for node in STACK_NODES if name == STACK_EXECUTABLE else (name,):
            assert f"Parameters of {node} (-p {node}:NAME:=VALUE" in out, (name, node)
        assert "configuration = 'preview'" in out and "[0.05, 10.0]" in out, out
    assert time.monotonic() - started < 60


@pytest.mark.parametrize("node,override,named,with_file", [
    ("nmpc_controller", "configuration:=bogus", "configuration='bogus': expected one of", True),
    ("plant_simulator", "plant_simulator:command_timeout_s:=-1.0",
     "command_timeout_s out of range", True),
    ("friction_map_server", "friction_map_server:map_max_age_s:=1", "'map_max_age_s'", True),
    ("state_estimator", "input_timeout_s:=fast", "'input_timeout_s' to 'fast'", False),
    ("state_predictor", "scenario:=no-such-scenario", "scenario 'no-such-scenario' not found",
     True),
    ("nmpc_controller", "nmpc_controller:cpu_wakeup_latency_us:=-2", "cpu_wakeup_latency_us",
     True),
    ("state_predictor", "timeline_dir:=/proc/no/such",
     "timeline_dir='/proc/no/such': cannot make the folder", True),
    ("state_estimator", "road_file:=/no/such/road.yaml", "/no/such/road.yaml: file not found",
     True),
])
def test_an_invalid_parameter_is_refused_naming_it(node: str, override: str, named: str,
                                                   with_file: bool, node_executables: Path,
                                                   repo: Path, isolated_env: dict) -> None:
    files = _params_file(repo) if with_file else ["--ros-args"]
    process = subprocess.run([str(node_executables / node), *files, "-p", override],
                             env=isolated_env, capture_output=True, text=True, timeout=60)
    assert process.returncode == EXIT_CONFIG_ERROR, (process.stdout, process.stderr)
    assert named in process.stderr and f"{node}: error:" in process.stderr, process.stderr


def test_the_road_comes_from_road_file_then_the_scenario_then_road_yaml(tmp_path: Path) -> None:
    """What every node's context takes as the road: a ``road_file`` wins over the
    scenario's ``geometry:``, which wins over config/road.yaml."""
    road_file = tmp_path / "road.yaml"
    road_file.write_text("points: [[51.0, 0.0], [51.001, 0.0], [51.002, 0.001]]\n",
                         encoding="utf-8")
    params = {"preset": "", "solver": "", "configuration": "preview", "road_file": ""}
    def road(**changes: str):
        return load_context({**params, **changes}).road
    file_road = road(scenario="winding-road-gnss", road_file=str(road_file))
    assert file_road.to_geodetic(0.0) == pytest.approx((51.0, 0.0))
    # 0.001 deg of latitude is 111.25 m there, of longitude 70.0 m
    assert file_road.length_m == pytest.approx(111.25 + math.hypot(111.25, 70.0), abs=0.5)
    winding = road(scenario="winding-road-gnss")
    assert winding.length_m == pytest.approx(2500.0, abs=0.01)
    straight = road(scenario="step-mu")
    assert straight.length_m == math.inf and straight.to_geodetic(0.0) == pytest.approx(
        (51.243, -0.589))
    assert road(scenario="").length_m == math.inf


def _value(value: float) -> ParameterValue:
    return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)


def _call(node: Node, executor: SingleThreadedExecutor, client, request, timeout_s: float = 20,
          resend_s: float = 3.0):
    """Call a parameter service; the (idempotent) request is sent again every ``resend_s``
    without an answer: Fast DDS can drop the first response to a new client ("failed to send
    response (timeout)" in the node's log, seen once in a fresh clone)."""
    assert client.wait_for_service(timeout_sec=timeout_s), client.srv_name
    futures = [client.call_async(request)]
    deadline = sent_at = time.monotonic()
    deadline += timeout_s
    while not any(f.done() for f in futures) and time.monotonic() < deadline:
        if time.monotonic() - sent_at > resend_s:
            futures.append(client.call_async(request))
            sent_at = time.monotonic()
        executor.spin_once(timeout_sec=0.05)
    done = [f for f in futures if f.done()]
    assert done, f"no answer from {client.srv_name}"
    return done[0].result()


def test_a_live_parameter_change_is_validated_and_the_node_keeps_running(
        node_executables: Path, repo: Path, domain_env: dict, tmp_path: Path) -> None:
    with ProcessGroup() as group:
        process = group.start("friction_map_server",
                              [str(node_executables / "friction_map_server"), *_params_file(repo)],
                              domain_env, tmp_path / "friction_map_server.log")
        context = Context()
        rclpy.init(context=context, domain_id=int(domain_env["ROS_DOMAIN_ID"]),
                   signal_handler_options=SignalHandlerOptions.NO)
        try:
            node = Node("param_test", context=context)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            setter = node.create_client(SetParameters, "/friction_map_server/set_parameters")
            getter = node.create_client(GetParameters, "/friction_map_server/get_parameters")
            refused = _call(node, executor, setter, SetParameters.Request(parameters=[
                Parameter(name="map_max_age_s", value=_value(-5.0))])).results[0]
            assert not refused.successful and "map_max_age_s" in refused.reason
            read_only = _call(node, executor, setter, SetParameters.Request(parameters=[
                Parameter(name="configuration", value=ParameterValue(
                    type=ParameterType.PARAMETER_STRING, string_value="nmpc"))])).results[0]
            assert not read_only.successful and "configuration" in read_only.reason
            accepted = _call(node, executor, setter, SetParameters.Request(parameters=[
                Parameter(name="map_max_age_s", value=_value(30.0))])).results[0]
            assert accepted.successful, accepted.reason
            values = _call(node, executor, getter, GetParameters.Request(
                names=["map_max_age_s", "configuration"])).values
            assert values[0].double_value == 30.0 and values[1].string_value == "preview"
            assert process.running()
        finally:
            context.try_shutdown()


def _wait(condition, timeout_s: float, what: str) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def _reported(probe: GraphProbe, node: str, key: str):  # type: ignore[no-untyped-def]
    """A function returning the first value ``node`` reported as ``key`` on /diagnostics
    ('' before any)."""
    def value() -> str:
        return next((kv.value for array in probe.messages(topics.DIAGNOSTICS)
                     for status in array.status if status.name == node
                     for kv in status.values if kv.key == key), "")
    return value


@pytest.mark.skipif(not os.access(DEVICE, os.W_OK), reason=f"{DEVICE} not writable (needs root)")
def test_the_controller_holds_the_cpu_wakeup_latency_while_it_runs(
        node_executables: Path, repo: Path, domain_env: dict, tmp_path: Path) -> None:
    before = system_limit_us()
    assert before > 0  # nobody else holds 0 us now (else this test proves nothing)
    probe = GraphProbe(int(domain_env["ROS_DOMAIN_ID"]), topics=(topics.DIAGNOSTICS,))
    try:
        with ProcessGroup() as group:
            group.start("nmpc_controller", [str(node_executables / "nmpc_controller"),
                                            *_params_file(repo), "-p",
                                            "nmpc_controller:cpu_wakeup_latency_us:=0"],
                        domain_env, tmp_path / "nmpc_controller.log")
            reported = _reported(probe, "nmpc_controller", "cpu_wakeup_latency")
            _wait(lambda: reported() != "", 120.0, "the controller's diagnostics")
            assert reported() == "held at 0 us"
            assert system_limit_us() == 0
        _wait(lambda: system_limit_us() == before, 10.0, "the request to be withdrawn")
    finally:
        probe.close()


@pytest.mark.skipif(not fifo_permitted(), reason="SCHED_FIFO not permitted (needs root or "
                    "CAP_SYS_NICE)")
def test_a_node_runs_every_thread_under_sched_fifo_when_asked(
        node_executables: Path, repo: Path, domain_env: dict, tmp_path: Path) -> None:
    probe = GraphProbe(int(domain_env["ROS_DOMAIN_ID"]), topics=(topics.DIAGNOSTICS,))
    try:
        with ProcessGroup() as group:
            node = group.start("state_estimator", [str(node_executables / "state_estimator"),
                                                   *_params_file(repo), "-p",
                                                   "sched_fifo_priority:=20"],
                               domain_env, tmp_path / "state_estimator.log")
            reported = _reported(probe, "state_estimator", "scheduling")
            _wait(lambda: reported() != "", 120.0, "the estimator's diagnostics")
            assert reported() == "SCHED_FIFO 20"
            policies = thread_policies(node.popen.pid)
            assert set(policies) == {(1, 20)} and sum(policies.values()) > 3, policies
    finally:
        probe.close()
