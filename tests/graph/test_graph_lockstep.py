"""Lockstep: the graph of five node processes gives the in-process loop's numbers.

This is what proves the wiring: every block runs in its own process, every number crosses
Fast DDS as float64, and the metrics equal those of ``traction_control.sim.experiment.run``
to 6 significant digits; in fact the traces are identical to the bit (the in-process
plant's time is taken to the nanosecond, as a stamp carries it).
"""

from __future__ import annotations

import dataclasses
import json
import math
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from traction_msgs.msg import VehicleState

from traction_control.analysis.metrics import compute_metrics
from traction_control.analysis.timing_csv import read_timing
from traction_control.analysis.trace import Trace
from graph_probe import GraphProbe
from graph_scenarios import delayed_step_mu, gnss_step_mu
from traction_control.graph.processes import GraphError
from traction_control.graph.session import GraphSession, GraphSpec
from traction_control.graph.topology import NODES, graph
from traction_control.nodes import convert, qos, topics
from traction_control.sim.experiment import Setup, run
from traction_control.sim.scenario import load_scenario

SIGNIFICANT = 6


def _agree(a: float, b: float) -> bool:
    """Equal to SIGNIFICANT significant digits (NaN equals NaN)."""
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return abs(a - b) <= 0.5 * 10 ** (1 - SIGNIFICANT) * max(abs(a), abs(b), 1e-300)


@pytest.mark.parametrize("configuration,scenario_name,composed",
                         [("nmpc", "step-mu", False), ("preview", "step-mu", False),
                          ("preview", "delayed", False), ("preview", "delayed", True),
                          ("preview", "brake-on-ice", False), ("preview", "gnss", False)],
                         ids=["nmpc", "preview", "preview-delay40ms",
                              "preview-delay40ms-composed", "preview-brake-on-ice",
                              "preview-gnss"])
def test_lockstep_graph_equals_in_process_run(configuration: str, scenario_name: str,
                                               composed: bool, tmp_path: Path) -> None:
    """``composed``: the four stack nodes as one traction_stack process; ``delayed``:
    step-mu with a 40 ms delay; brake-on-ice: the plant's brakes and the car's ABS; gnss:
    step-mu with a receiver, its fixes on /vehicle/gnss/fix correcting S."""
    delayed = scenario_name == "delayed"
    if delayed:
        scenario_name = delayed_step_mu(tmp_path)
    gnss = scenario_name == "gnss"
    if gnss:
        scenario_name = gnss_step_mu(tmp_path)
    scenario = load_scenario(scenario_name)
    spec = GraphSpec(configuration, mode="lockstep", scenario=scenario_name, composed=composed)
    with GraphSession(spec, tmp_path / "graph") as session:
        probe = GraphProbe(session.domain_id, topics=(topics.DIAGNOSTICS,))
        try:
            session.wait_ready()
            session.start()
            started = time.monotonic()
            session.wait_finished()
            wall_s = time.monotonic() - started
            stamps = {}  # node -> stamps of its statuses [s], on the node's own clock
            for array in probe.messages(topics.DIAGNOSTICS):
                for status in array.status:
                    stamps.setdefault(status.name, []).append(convert.seconds(array.header.stamp))
        finally:
            probe.close()
        graph = session.result()
        summary = session.summary()
        started = sorted(session.processes.processes)
        cpu_s = session.node_cpu_s()
    assert started == (["plant_simulator", "traction_stack"] if composed else sorted(NODES))
    # each process's CPU time over the run, read from /proc: every node worked on every step,
    # and no process used more than both CPUs for the whole wall time
    assert sorted(cpu_s) == started
    for node, used in cpu_s.items():
        assert 0.05 <= used <= 2.0 * wall_s + 0.02, (node, used, wall_s)
    # use_sim_time: the stack's nodes run on the plant's /clock, the plant on the wall clock
    for node in ("state_estimator", "friction_map_server", "state_predictor", "nmpc_controller"):
        assert 0.0 < max(stamps[node]) <= scenario.duration_s + 0.5, (node, max(stamps[node]))
    assert min(stamps["plant_simulator"]) > 1e9
    reference = run(Setup.load(), scenario, configuration)
    expected = compute_metrics(reference.trace, reference.solver_failures)
    measured = compute_metrics(graph.trace, graph.solver_failures)

    # every step closed through the graph: no timeouts, no missing commands or estimates
    assert summary["steps"] == len(reference.trace) == len(graph.trace)
    assert summary.get("command_timeouts", 0) == 0
    assert summary.get("steps_driver_torque", 0) == 0
    assert summary["rows_without_command"] == 0 and summary["rows_without_estimate"] == 0
    compared = [k for k in expected if not k.startswith("solve_ms")]
    different = {k: (expected[k], measured[k]) for k in compared
                 if not _agree(expected[k], measured[k])}
    assert not different, f"lockstep metrics differ from the in-process run: {different}"
    assert expected["peak_slip_fr"] > 0.0 and expected["steps"] > 400
    # and the whole trace, column by column, to the bit (solver wall times aside)
    for column in reference.trace.arrays():
        if column != "solve_ms":
            np.testing.assert_array_equal(graph.trace[column], reference.trace[column],
                                          err_msg=column)
    # with a receiver, the estimator's GNSS counters as its last /diagnostics gave them
    # (floats there to 6 digits)
    if gnss:
        assert reference.gnss is not None and graph.gnss is not None
        assert sorted(graph.gnss) == sorted(reference.gnss)
        assert reference.gnss["gnss_fixes_applied"] > 0
        for key, value in reference.gnss.items():
            assert type(graph.gnss[key]) is type(value), key
            assert graph.gnss[key] == pytest.approx(value, rel=1e-5, abs=1e-12), key
    else:
        assert graph.gnss is None
    if delayed:
        assert summary["sim_time_s"] == pytest.approx(scenario.duration_s)
    if gnss:  # the fixes did correct S (the same correction as in process, by the above)
        without = run(Setup.load(), dataclasses.replace(scenario, gnss=None), configuration)
        moved = np.abs(without.trace["position_est_m"] - graph.trace["position_est_m"])
        assert moved.max() > 1e-3
    assert (summary["antilock_cycles"] > 20) == (scenario_name == "brake-on-ice")
    print(f"\n{configuration}{' delay 40 ms' if delayed else ''}: lockstep wall {wall_s:.2f} s "
          f"for {summary['sim_time_s']:.2f} s simulated, realtime factor "
          f"{summary['realtime_factor']:.2f}")


def test_a_plant_stopped_before_the_end_writes_the_steps_it_ran(tmp_path: Path) -> None:
    """Ctrl-C (the session's SIGINT) mid-run: trace.csv, timing.csv and run.json of the
    samples so far, ``"state": "interrupted"``, and those rows are the in-process run's."""
    spec = GraphSpec("nmpc", mode="lockstep", scenario="step-mu")
    out = tmp_path / "graph"
    with GraphSession(spec, out) as session:
        session.wait_ready()
        session.start()
        session.wait_until(lambda s: s.step()[0] >= 100, 120.0, "100 lockstep steps")
        assert not (out / "run.json").exists()
    # the session has stopped every node (SIGINT first): the plant wrote what it had
    summary = json.loads((out / "run.json").read_text(encoding="utf-8"))
    trace = Trace.read_csv(out / "trace.csv")
    timing = read_timing(out / "timing.csv")
    ticks, on_time = timing["tick_s"], timing["on_time"]
    published = summary["steps_published"]
    assert summary["state"] == "interrupted"
    assert 100 <= published < summary["steps"]
    assert len(trace) == published
    # the signal ends the nodes between callbacks, never inside one (a callback that takes
    # a command also publishes the next sample): the last sample waits for its command,
    # untimed, and the plant stands at its time
    waiting = summary["rows_without_command"]
    assert waiting == 1 and len(ticks) == published - 1 and on_time.all()
    assert summary["sim_time_s"] == pytest.approx((published - 1) * summary["step_s"])
    for log in (out / "logs").glob("*.log"):
        assert "Exception in" not in log.read_text(encoding="utf-8"), log.name
    reference = run(Setup.load(), load_scenario("step-mu"), "nmpc").trace
    done = published - waiting
    for column in reference.arrays():
        if column != "solve_ms":
            np.testing.assert_array_equal(trace[column][:done], reference[column][:done],
                                          err_msg=column)


def _controller_count(session: GraphSession, key: str) -> int:
    return int(session.monitor.status.get("nmpc_controller", {}).get(key, "0"))


def test_a_controller_whose_inputs_went_stale_steps_again_once_they_come_back(
        tmp_path: Path) -> None:
    """The predictor stopped (SIGSTOP) for a while: the plant waits ``lockstep_wait_s`` for
    each command, the controller's inputs go stale and it passes the driver's torque through;
    once the predictor runs again (SIGCONT), the controller steps the NMPC again."""
    spec = GraphSpec("preview", mode="lockstep", scenario="endurance-60s", preset="simulation",
                     overrides={"plant_simulator": {"lockstep_wait_s": 0.1}})
    with GraphSession(spec, tmp_path) as session:
        predictor = session.processes.processes["state_predictor"]
        session.wait_ready()
        session.start()
        session.wait_until(lambda s: s.step()[0] > 100, 60.0, "100 lockstep steps")
        assert _controller_count(session, "mode passthrough") == 0
        predictor.signal(signal.SIGSTOP)
        try:
            session.wait_until(lambda s: _controller_count(s, "mode passthrough") > 20, 30.0,
                               "the controller to pass the driver's torque through")
        finally:
            predictor.signal(signal.SIGCONT)
        stepped = _controller_count(session, "mode preview")
        session.wait_until(lambda s: _controller_count(s, "mode preview") > stepped + 100, 30.0,
                           "the controller to step the NMPC again")
        assert session.monitor.status["nmpc_controller"]["stale"] == ""


def test_a_publisher_of_another_graph_on_the_domain_stops_the_run_before_it_starts(
        tmp_path: Path) -> None:
    """A foreign /vehicle/state publisher on the run's domain: the run refuses to start,
    naming the domain and the subscriptions that hear it, instead of mixing its messages."""
    spec = GraphSpec("nmpc", mode="lockstep", scenario="step-mu")
    hearing = next(t.subscribers for t in graph() if t.name == topics.VEHICLE_STATE)
    with GraphSession(spec, tmp_path) as session:
        probe = GraphProbe(session.domain_id, topics=())
        try:
            foreign = probe.publisher(topics.VEHICLE_STATE, VehicleState,
                                      qos.control_profile(True))
            deadline = time.monotonic() + 60.0  # until the nodes' subscriptions hear it
            while (foreign.get_subscription_count() < len(hearing)
                   and time.monotonic() < deadline):
                time.sleep(0.05)
            assert foreign.get_subscription_count() == len(hearing)
            with pytest.raises(GraphError) as refused:
                session.wait_ready()
        finally:
            probe.close()
        assert session.step()[0] == 0  # never started
    message = str(refused.value)
    assert f"another ROS 2 graph publishes on DDS domain {session.domain_id}" in message
    for node in hearing:
        assert f"{node} sub {topics.VEHICLE_STATE} 2/1" in message
