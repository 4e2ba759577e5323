"""The nodes' glue without processes: message conversion, trace recording, matching, params."""

from __future__ import annotations

import ast
import csv
import json
import os
import dataclasses
import math
import types
from pathlib import Path

import numpy as np
import pytest
from rclpy.exceptions import InvalidParameterValueException  # noqa: F401  (rclpy importable)
from sensor_msgs.msg import NavSatFix, NavSatStatus

from traction_control.control.predictor import DelayPredictor
from traction_control.control.reference_slip import ReferenceSlipMap
from traction_control.control.command import TorqueCommand
from traction_control.cpu_latency import DEVICE, system_limit_us
from traction_control.errors import FrictionMapError
from traction_control.estimation.gnss import GnssReading
from traction_control.estimation.gnss_speed import GnssVelocityReading
from traction_control.estimation.speed import SpeedEstimator
from traction_control.friction.map import FrictionMap, FrictionSegment
from traction_control.friction.preview import PreviewSampler
from traction_control.analysis.host_steal import CounterSampler
from traction_control.analysis.timing_csv import read_timing
from traction_control.graph import bench as graph_bench
from traction_control.graph.bench import KTHREAD, interference_at_misses, wakeup_cost
from traction_control.graph.demo import TIMING_KEYS
from traction_control.graph.session import GraphSpec
from traction_control.graph.topology import (ALL_NODES, GRAPH, NODES, TOOLS, expected_matches,
                                             markdown_table)
from traction_control.model.plant import Plant
from traction_control.nodes import convert
from traction_control.nodes.matching import CommandGate, StampMatcher
from traction_control.nodes.params import CONFIGURATION, INPUT_TIMEOUT, ParamSpec
from traction_control.nodes.recording import TraceRecorder
from traction_control.nodes.timing import RECENT_SAMPLES, TimingStats, sorted_percentile
from traction_control.sim.experiment import Setup
from traction_control.sim.loop import PLANT_STEP_S, trace_row
from traction_control.sim.scenario import load_scenario
from traction_control.sim.sensors import Sensors
from traction_control.sim.stack import VehicleStack, compensated_delay


@pytest.fixture(scope="module")
def setup() -> Setup:
    return Setup.load(preset="experiment")


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("step-mu")


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Bit-for-bit equal arrays of the same shape."""
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def test_stamps_are_within_one_ulp_of_the_plant_time() -> None:
    for steps in range(0, 100_000, 7):
        time_s = steps * PLANT_STEP_S
        back = convert.seconds(convert.stamp(time_s))
        assert abs(back - time_s) <= math.ulp(time_s), steps
    t = convert.stamp(12.345678901)
    assert (t.sec, t.nanosec) == (12, 345678901)
    assert convert.nanoseconds(t) == 12_345_678_901


def test_state_preview_prediction_and_command_cross_the_edge_unchanged(setup, scenario) -> None:
    vehicle = scenario.vehicle(setup.vehicle)
    plant = Plant(vehicle, scenario.road, PLANT_STEP_S, 3.0)
    for _ in range(40):
        plant.step(150.0)
    sample = Sensors(setup.sensors, 4).sample(plant)
    state = SpeedEstimator(vehicle, setup.estimator, 3.0).update(sample)
    assert state is not None
    back = convert.vehicle_state(convert.vehicle_state_msg(state, 7))
    assert dataclasses.astuple(back)[1:] == dataclasses.astuple(state)[1:]
    assert abs(back.time_s - state.time_s) <= math.ulp(state.time_s)

    hz = setup.controller.horizon
    sampler = PreviewSampler(ReferenceSlipMap(vehicle.tire, setup.controller.reference_slip),
                             hz.horizon_steps, hz.step_s)
    preview = sampler.sample(scenario.controller_map, 0.9, 8.0, np.array([3900.0, 3950.0]),
                             preview=True, dt_delay=compensated_delay("preview", vehicle))
    msg = convert.preview_msg(preview, convert.stamp(state.time_s), 3, mode=0)
    back_preview = convert.friction_preview(msg)
    for field in ("distances_m", "mu", "sigma_ref", "mu_now", "sigma_ref_now"):
        assert _same(getattr(back_preview, field), getattr(preview, field)), field
    assert (back_preview.dt_delay, back_preview.dx_delay, back_preview.preview) == \
        (preview.dt_delay, preview.dx_delay, True)
    assert np.any(preview.mu[0] < 1.0) and preview.mu[0, 0] == 1.0  # the step is ahead
    checked, problem = convert.checked_preview(msg, hz.horizon_steps + 1)
    assert problem == "" and _same(checked.mu, preview.mu)
    assert "points" in convert.checked_preview(msg, hz.horizon_steps + 2)[1]
    msg.mu_right[3] = math.nan
    assert convert.checked_preview(msg, hz.horizon_steps + 1) == (None, "non-finite value")
    msg.mu_right[3], msg.mu_now_left = 0.5, math.inf
    assert convert.checked_preview(msg, hz.horizon_steps + 1) == (None, "non-finite value")
    msg.distance = msg.distance[:-1]  # the plant and a bag report refuse it as well
    with pytest.raises(ValueError, match="differ"):
        convert.friction_preview(msg)

    from traction_control.control.nmpc import make_model
    predictor = DelayPredictor(make_model(vehicle, setup.controller), 0.02,
                               hz.integration_step_s, setup.controller.integrator)
    predictor.record_command(state.time_s - 0.02, 120.0)
    predicted = predictor.predict(state, preview.mu_now, preview.sigma_ref_now)
    assert predicted.dt_delay > 0.0
    state_msg = convert.vehicle_state_msg(state, 4)
    pmsg = convert.predicted_msg(predicted, 1, state_msg)
    back_predicted = convert.predicted_state(pmsg)
    assert convert.vehicle_state(pmsg.state) == state  # the controller's state input
    assert _same(back_predicted.x_phys, predicted.x_phys)
    assert _same(back_predicted.e_int_increment, predicted.e_int_increment)
    assert (back_predicted.dt_delay, back_predicted.dx_delay, back_predicted.speed_mps,
            back_predicted.position_m) == (predicted.dt_delay, predicted.dx_delay,
                                           predicted.speed_mps, predicted.position_m)

    for mode, status in (("preview", "ok"), ("fallback", "failed"), ("passthrough", "not_run")):
        command = TorqueCommand(state.time_s, 87.25, 212.0, mode, status, 0.0031, 4)
        cmsg = convert.command_msg(command, msg.source_stamp, 9)
        assert convert.command_problem(cmsg) == ""
        again = convert.torque_command(cmsg)
        assert (again.torque_mod, again.torque_driver, again.mode, again.solver_status,
                again.solve_time_s, again.solver_failures) == (87.25, 212.0, mode, status,
                                                               0.0031, 4)
        # what it was computed for (the plant's trace takes it from there), NaN without
        assert all(math.isnan(v) for v in (cmsg.state_speed, cmsg.state_position,
                                           cmsg.sigma_ref_fl, cmsg.sigma_ref_fr))
        based = convert.command_msg(command, msg.source_stamp, 9, state, preview)
        assert (based.state_speed, based.state_position, based.sigma_ref_fl,
                based.sigma_ref_fr) == (state.speed_mps, state.position_m,
                                        *preview.sigma_ref_now)
    cmsg.torque_mod = math.nan
    assert convert.command_problem(cmsg) == "non-finite torque"
    cmsg.torque_mod = -1.0
    assert "< 0" in convert.command_problem(cmsg)


def test_friction_map_round_trip_and_refusal() -> None:
    fmap = FrictionMap([FrictionSegment(0.0, 1.0, 1.0, 0.9),
                        FrictionSegment(1.0, 50.0, 0.3, 0.35, confidence=0.8, source="v2x",
                                        valid_until_s=120.5)], default_mu=0.8)
    msg = convert.friction_map_msg(fmap, road_id="r1", source="test", version=2,
                                   now=convert.stamp(3.0))
    back = convert.friction_map(msg)
    assert back.segments == fmap.segments and back.default_mu == 0.8
    msg.segments[1].mu_left = 2.5
    with pytest.raises(FrictionMapError, match="mu_left=2.5"):
        convert.friction_map(msg)
    msg.segments[1].mu_left = math.nan
    with pytest.raises(FrictionMapError, match="not finite"):
        convert.friction_map(msg)


def test_recorded_rows_equal_the_in_process_trace_rows(setup, scenario) -> None:
    """Truth at the sample + stack columns joined later == sim.loop.trace_row."""
    vehicle = scenario.vehicle(setup.vehicle)
    plant = Plant(vehicle, scenario.road, PLANT_STEP_S, 0.0)
    sensors = Sensors(setup.sensors, scenario.seed)
    stack = VehicleStack(vehicle, setup.controller, "nmpc", scenario.controller_map,
                         setup.estimator)
    reference = ReferenceSlipMap(vehicle.tire, setup.controller.reference_slip)
    recorder = TraceRecorder(reference)
    from_commands = TraceRecorder(reference)  # as the plant node: the command's basis
    expected = []
    substeps = int(round(setup.controller.horizon.step_s / PLANT_STEP_S))
    for _ in range(12):
        sample = sensors.sample(plant)
        stamp_ns = convert.nanoseconds(convert.stamp(plant.time_s))
        recorder.truth(stamp_ns, plant)
        from_commands.truth(stamp_ns, plant)
        torque_driver = scenario.driver.torque_request(
            plant.time_s, vehicle.powertrain.gear_ratio * 0.5 * plant.omega[:2].sum(),
            vehicle.powertrain)
        out = stack.step(sample, torque_driver)
        expected.append(trace_row(plant, out, reference))
        recorder.preview(stamp_ns, out.preview)
        recorder.command(stamp_ns, out.command)
        recorder.estimate(stamp_ns, out.state)
        cmsg = convert.command_msg(out.command, convert.stamp(plant.time_s), 1, out.state,
                                   out.preview)
        from_commands.command(stamp_ns, convert.torque_command(cmsg))
        from_commands.command_basis(stamp_ns, cmsg.state_speed, cmsg.state_position,
                                    (cmsg.sigma_ref_fl, cmsg.sigma_ref_fr))
        for _ in range(substeps):
            plant.step(out.command.torque_mod)
    assert any(row["solver_ok"] == 1 for row in expected)
    for rec in (recorder, from_commands):
        trace = rec.trace()
        assert rec.missing() == {"rows_without_command": 0, "rows_without_estimate": 0}
        for column in expected[0]:
            assert _same(trace[column], np.array([row[column] for row in expected],
                                                 dtype=float)), column
    nan = math.nan
    from_commands.command_basis(stamp_ns, nan, nan, (nan, nan))  # passed through: not noted
    assert from_commands.trace()["speed_est_mps"][-1] == expected[-1]["speed_est_mps"]


def test_stamp_matcher_joins_by_stamp_whatever_the_order() -> None:
    matcher = StampMatcher(("state", "preview"))
    assert matcher.put("preview", 20, "p20") is None
    assert matcher.put("state", 10, "s10") is None
    assert matcher.put("state", 20, "s20") == {"preview": "p20", "state": "s20"}
    assert matcher.dropped == 1  # stamp 10 can never complete now
    assert matcher.put("preview", 10, "p10") is None  # older than the last released
    assert matcher.dropped == 2 and matcher.pending() == 0


def test_command_gate_holds_the_next_prediction_until_the_last_ones_command() -> None:
    predicted: list[str] = []
    gate = CommandGate(True, predicted.append)
    gate.ready(10, "s10")
    gate.ready(20, "s20")  # waits for the command of 10
    assert predicted == ["s10"]
    gate.command(10)
    assert predicted == ["s10", "s20"]
    gate.ready(30, "s30")
    gate.ready(40, "s40")  # 20's command never came, the plant went on: 30 goes, 40 waits
    assert predicted == ["s10", "s20", "s30"]
    gate.command(30)
    assert predicted == ["s10", "s20", "s30", "s40"]


def test_command_gate_does_not_wait_for_a_command_that_came_before_its_prediction() -> None:
    """The controller passed the driver's torque through for 20 before 20's prediction
    went out: the next step must not wait for a command that has come already."""
    predicted: list[str] = []
    gate = CommandGate(True, predicted.append)
    gate.command(20)
    gate.ready(20, "s20")
    gate.ready(30, "s30")
    assert predicted == ["s20", "s30"] and gate.awaiting == 30


def test_command_gate_holds_nothing_in_realtime() -> None:
    predicted: list[str] = []
    gate = CommandGate(False, predicted.append)
    for stamp in (10, 20, 30):
        gate.ready(stamp, f"s{stamp}")
    assert predicted == ["s10", "s20", "s30"] and gate.awaiting is None


def test_parameter_specs_refuse_out_of_range_wrong_type_and_unknown_choices() -> None:
    assert INPUT_TIMEOUT.problem(0.1) == ""
    assert "outside [0.001, 10.0]" in INPUT_TIMEOUT.problem(-1.0)
    assert "expected a floating-point number" in INPUT_TIMEOUT.problem(1)
    assert "expected one of" in CONFIGURATION.problem("bogus")
    assert CONFIGURATION.problem("preview-nocomp") == ""
    descriptor = INPUT_TIMEOUT.descriptor()
    assert descriptor.floating_point_range[0].from_value == 0.001
    assert descriptor.floating_point_range[0].to_value == 10.0
    assert not descriptor.read_only and CONFIGURATION.descriptor().read_only
    assert ParamSpec("n", 3, "count", limits=(1, 9)).descriptor().integer_range[0].to_value == 9


def test_timing_stats_percentiles_and_deadlines(tmp_path: Path) -> None:
    stats = TimingStats(0.005)
    ticks = 50.0 + np.arange(0.0, 0.1, 0.005) + 0.0002 * (np.arange(20) % 2)
    for k in range(100):
        stats.published(k, float(ticks[k]) if k < 20 else None)
    sent = {k: stats._published[k] for k in range(100)}
    for k in range(100):
        stats.command(k, sent[k] + 0.001 * (1 + k % 10))
    for k, tick in enumerate(ticks):
        stats.tick(float(tick))
        stats.applied(k, on_time=k % 4 != 0)
    summary = stats.summary()
    assert summary["latency_ms_p50"] == pytest.approx(5.5)
    assert summary["latency_ms_max"] == pytest.approx(10.0)
    assert summary["deadline_misses"] == 5 and summary["deadline_ticks"] == 20
    assert summary["jitter_ms_p99"] == pytest.approx(0.2, abs=1e-9)
    stats.write_csv(tmp_path / "timing.csv")
    rows = list(csv.DictReader((tmp_path / "timing.csv").open(encoding="utf-8")))
    assert len(rows) == 20  # one per sample, timed by when it went out (its tick)
    assert [float(r["tick_s"]) for r in rows] == pytest.approx(list(ticks - ticks[0]))
    assert stats.first_published_s() == ticks[0]  # tick_s + this: the monotonic tick
    assert math.isnan(float(rows[0]["interval_ms"]))
    assert [float(r["interval_ms"]) for r in rows[1:4]] == pytest.approx([5.2, 4.8, 5.2])
    assert [r["on_time"] for r in rows[:5]] == ["0", "1", "1", "1", "0"]
    assert [float(r["latency_ms"]) for r in rows[:3]] == pytest.approx([1.0, 2.0, 3.0])
    timing = read_timing(tmp_path / "timing.csv")  # what the bench and its figure read back
    assert timing["tick_s"] == pytest.approx(ticks - ticks[0])
    assert timing["on_time"].tolist() == [r["on_time"] == "1" for r in rows]
    assert timing["latency_ms"][:3] == pytest.approx([1.0, 2.0, 3.0])


def test_timing_stats_split_the_misses_by_whether_and_when_their_command_came() -> None:
    """Five samples 5 ms apart: 0 and 4 on time; 1 missed with its command 4 ms after it
    (the next tick came early, after a late one); 2 missed with it 7 ms after; 3 never
    answered."""
    stats = TimingStats(0.005)
    for k, latency_s in enumerate((0.002, 0.004, 0.007, None, 0.001)):
        stats.published(k, 10.0 + 0.005 * k)
        if latency_s is not None:
            stats.command(k, 10.0 + 0.005 * k + latency_s)
        stats.applied(k, on_time=k in (0, 4))
    summary = stats.summary()
    assert summary["deadline_misses"] == 3
    assert summary["misses_answered_within_period"] == 1 and summary["misses_unanswered"] == 1
    assert "misses_unanswered" not in stats.summary(recent=True)  # the run's, not a window's


def test_the_bench_gets_the_realtime_figures_the_plant_writes() -> None:
    """The plant's run summary, as the run hands it on (TIMING_KEYS), to the bench's
    realtime entry: the miss split included."""
    stats = TimingStats(0.005)
    for k in range(3):
        stats.published(k, 1.0 + 0.005 * k)
        stats.command(k, 1.0 + 0.005 * k + 0.004)
        stats.tick(1.0 + 0.005 * k)
        stats.applied(k, on_time=k != 1)
    summary = stats.summary()
    run = {key: summary[key] for key in TIMING_KEYS if key in summary}
    entry = graph_bench._realtime(run, "simulation")
    assert entry["deadline_misses"] == 1 and entry["deadline_ticks"] == 3
    assert entry["misses_answered_within_period"] == 1 and entry["misses_unanswered"] == 0
    assert entry["latency_ms"]["median"] == pytest.approx(4.0)


def test_sorted_percentile_equals_numpys_default() -> None:
    rng = np.random.default_rng(7)
    for n in (1, 2, 3, 10, 999, 1000):
        values = np.sort(rng.standard_normal(n))
        for q in (0, 1, 25, 50, 73.5, 99, 100):
            assert sorted_percentile(values, q) == pytest.approx(np.percentile(values, q),
                                                                 rel=1e-12, abs=1e-15)
            assert sorted_percentile(list(values), q) == sorted_percentile(values, q)
    assert math.isnan(sorted_percentile([], 50))


def test_timing_stats_recent_window_for_the_diagnostics() -> None:
    stats = TimingStats(0.005)
    n = RECENT_SAMPLES + 500
    for k in range(n):  # the first 500 samples slow (9 ms, 6 ms ticks), the rest 2 ms, 5 ms
        slow = k < 500
        stats.published(k, 0.005 * k)
        stats.command(k, 0.005 * k + (0.009 if slow else 0.002))
        stats.tick(0.005 * k + (0.001 * (k % 2) if slow else 0.0))
        stats.applied(k, on_time=not slow)
    whole, recent = stats.summary(), stats.summary(recent=True)
    assert whole["latency_ms_max"] == pytest.approx(9.0)
    assert recent["latency_ms_max"] == pytest.approx(2.0)       # only the last 1000
    assert recent["latency_ms_p50"] == pytest.approx(2.0)
    assert recent["jitter_ms_p99"] == pytest.approx(0.0, abs=1e-9)
    assert whole["jitter_ms_p99"] == pytest.approx(1.0)
    for summary in (whole, recent):                              # counts: the whole run's
        assert summary["deadline_misses"] == 500 and summary["deadline_ticks"] == n
        assert summary["commands_timed"] == n


def test_misses_are_matched_with_the_host_steal_and_kernel_threads_around_their_tick(
        tmp_path: Path) -> None:
    stats = TimingStats(0.005)
    ticks = 100.0 + 0.005 * np.arange(20)
    for k, tick in enumerate(ticks):
        stats.published(k, float(tick))
        stats.applied(k, on_time=k % 4 != 0)                     # misses at 0, 4, 8, 12, 16
    stats.write_csv(tmp_path / "timing.csv")
    (tmp_path / "run.json").write_text(json.dumps(
        {"first_sample_monotonic_s": stats.first_published_s()}), encoding="utf-8")
    kthreads = {350: "kdamond.0", 7: "rcu_preempt"}
    sampler = CounterSampler({"steal": lambda: None, f"{KTHREAD}350": lambda: None,
                              f"{KTHREAD}7": lambda: None})  # filled by hand, not started
    sampler.times_s = list(99.9 + 0.002 * np.arange(150))
    times = np.array(sampler.times_s)
    sampler.counts["steal"] = list(5.0 + 0.01 * (times > 100.041))  # 10 ms, seen at 100.042
    # kdamond.0 runs 1 ms, seen at 100.024 (ticks 100.019 .. 100.026 see it: k = 4 and 5),
    # and 3 ms, seen at 100.062 (ticks 100.057 .. 100.064: k = 12); rcu_preempt 0.2 ms,
    # seen at 100.018: alone (k = 3) below the 0.5 ms that counts
    sampler.counts[f"{KTHREAD}350"] = list(2.0 + 0.001 * (times > 100.023)
                                           + 0.003 * (times > 100.061))
    sampler.counts[f"{KTHREAD}7"] = list(1.0 + 0.0002 * (times > 100.017))
    # ticks within 20 ms of the sample at 100.042: k = 5 .. 12 (misses 8 and 12)
    assert interference_at_misses(sampler, kthreads, tmp_path) == {
        "misses_near_host_steal": 2, "on_time_near_host_steal_share": 6 / 15,
        "misses_near_kernel_threads": 2, "on_time_near_kernel_threads_share": 1 / 15,
        "kernel_threads_cpu_ms": {"kdamond.0": pytest.approx(4.0),
                                  "rcu_preempt": pytest.approx(0.2)}}
    unread = CounterSampler({})  # a thread that ended before it could be read: all NaN
    unread.times_s, unread.counts = sampler.times_s, {
        **sampler.counts, f"{KTHREAD}8": [float("nan")] * len(sampler.times_s)}
    assert interference_at_misses(unread, {**kthreads, 8: "gone"}, tmp_path) == (
        interference_at_misses(sampler, kthreads, tmp_path))  # a thread never read: left out
    steal_only = CounterSampler({"steal": lambda: None})
    steal_only.times_s, steal_only.counts["steal"] = sampler.times_s, sampler.counts["steal"]
    assert interference_at_misses(steal_only, {}, tmp_path) == {
        "misses_near_host_steal": 2, "on_time_near_host_steal_share": 6 / 15}
    assert interference_at_misses(CounterSampler({}), {}, tmp_path) == {}  # nothing sampled
    (tmp_path / "run.json").write_text("{}", encoding="utf-8")
    assert interference_at_misses(sampler, kthreads, tmp_path) == {}  # no origin


def test_lockstep_runs_are_summarised_by_their_medians(monkeypatch: pytest.MonkeyPatch,
                                                       tmp_path: Path) -> None:
    runs = iter([{"realtime_factor": f, "wall_time_s": 2.2 / f, "latency_ms_p50": p50,
                  "latency_ms_p99": p99, "latency_ms_max": top}
                 for f, p50, p99, top in ((1.0, 3.0, 7.0, 12.0), (1.5, 2.0, 5.0, 30.0),
                                          (1.2, 2.5, 6.0, 9.0))])
    monkeypatch.setattr(graph_bench, "_run", lambda spec, out, latency: next(runs))
    out = graph_bench._lockstep(GraphSpec("preview"), tmp_path, None)
    assert out["realtime_factor"] == 1.2 and out["realtime_factors"] == [1.0, 1.5, 1.2]
    assert out["wall_time_s"] == pytest.approx(2.2 / 1.2)
    assert out["step_latency_ms"] == {"median": 2.5, "p99": 6.0, "max": 30.0}
    assert "cpu_ms_per_step" not in out  # runs without CPU figures give none


def test_the_cpu_of_a_step_is_the_runs_median_per_node_and_in_all() -> None:
    def run(plant: float, stack: float, wall: float) -> dict:
        return {"node_cpu_s": {"plant_simulator": plant, "traction_stack": stack},
                "steps": 400, "wall_time_s": wall}
    # per step: plant 1, 2, 1.5 ms; stack 2, 2, 4 ms; wall 4, 2, 5 ms
    out = graph_bench.cpu_per_step([run(0.4, 0.8, 1.6), run(0.8, 0.8, 0.8),
                                    run(0.6, 1.6, 2.0)])
    assert out["cpu_ms_per_step"] == pytest.approx(
        {"plant_simulator": 1.5, "traction_stack": 2.0, "total": 4.0})
    assert out["cpus_busy"] == pytest.approx(1.1)  # median of 0.75, 2.0 and 1.1
    assert graph_bench.cpu_per_step([run(0.4, 0.8, 1.6), {"steps": 400}]) == {}


def test_topology_names_every_node_and_matches_are_consistent() -> None:
    names = {t.name for t in GRAPH}
    assert {"/vehicle/wheel_speeds", "/vehicle/imu", "/powertrain/state", "/driver/torque_request",
            "/vehicle/state", "/traction/friction_preview", "/traction/predicted_state",
            "/powertrain/torque_command", "/traction/controller_debug", "/friction/map",
            "/diagnostics", "/clock"} <= names
    matches = expected_matches()
    assert set(matches) == set(NODES)
    assert matches["state_estimator"]["pub /vehicle/state"] == 2
    assert "sub /vehicle/state" not in matches["plant_simulator"]  # the command carries it
    assert "sub /vehicle/state" not in matches["nmpc_controller"]  # the prediction carries it
    assert matches["nmpc_controller"]["sub /traction/predicted_state"] == 1
    # the predictor joins the preview only when it integrates over a delay
    assert "sub /traction/friction_preview" not in matches["state_predictor"]
    assert matches["friction_map_server"]["pub /traction/friction_preview"] == 1
    delayed = expected_matches(delay=True)
    assert delayed["state_predictor"]["sub /traction/friction_preview"] == 1
    assert delayed["friction_map_server"]["pub /traction/friction_preview"] == 2
    assert {n: {k: v for k, v in m.items() if "friction_preview" not in k}
            for n, m in delayed.items()} == {
        n: {k: v for k, v in m.items() if "friction_preview" not in k}
        for n, m in matches.items()}
    assert expected_matches(v2x=True, delay=True)["state_predictor"] == \
        delayed["state_predictor"]
    assert markdown_table().count("\n") == len(GRAPH) + 1
    assert "| state_predictor (with a delay), nmpc_controller |" in markdown_table()
    readme = (Path(__file__).parents[2] / "README.md").read_text(encoding="utf-8")
    assert markdown_table() in readme  # the README's topic table is the topology's


def _setup_nodes(repo: Path) -> list[str]:
    tree = ast.parse((repo / "src/traction_control/setup.py").read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "NODES"
                                                for t in node.targets):
            return [name for name, _ in ast.literal_eval(node.value)]
    raise AssertionError("setup.py has no NODES")


def test_launch_file_starts_every_node_with_the_parameter_file(repo: Path) -> None:
    path = repo / "src/traction_control/launch/traction_control.launch.py"
    tree = ast.parse(path.read_text(encoding="utf-8"))
    strings = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)
               and isinstance(n.value, str)}
    functions = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    imports = {(n.module, a.name) for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
               for a in n.names}
    assert "generate_launch_description" in functions
    assert ("launch_ros.actions", "Node") in imports
    assert set(_setup_nodes(repo)) - set(TOOLS) == set(ALL_NODES) <= strings  # + v2x_bridge
    assert "traction_control.yaml" in strings and (repo / "config/traction_control.yaml").is_file()
    assert {"configuration", "lockstep", "use_sim_time", "params_file"} <= strings


def test_docker_files_build_the_workspace_and_run_every_node(repo: Path) -> None:
    import yaml
    dockerfile = (repo / "docker/Dockerfile").read_text(encoding="utf-8")
    assert dockerfile.startswith("#") and "\nFROM ros:jazzy\n" in dockerfile
    assert "colcon build" in dockerfile
    assert 'CMD ["traction", "demo", "--out", "/out"]' in dockerfile
    for line in dockerfile.replace("\\\n", " ").splitlines():
        if line.startswith("COPY "):
            for source in line.split()[1:-1]:
                assert (repo / source).exists(), f"Dockerfile copies missing {source}"
    compose = yaml.safe_load((repo / "docker/compose.yaml").read_text(encoding="utf-8"))
    services = compose["services"]
    assert set(NODES) <= set(services)
    for name in NODES:
        assert services[name]["entrypoint"][-3:] == ["run", "traction_control", name]
    assert (repo / "docker/entrypoint.sh").stat().st_mode & 0o111


def test_actuation_interval_applies_a_command_from_its_arrival() -> None:
    from traction_control.nodes.actuation import ActuationInterval
    pieces: list[tuple[int, float]] = []
    interval = ActuationInterval(substeps=10, substep_s=0.0005)
    interval.held = 50.0
    interval.open(100.0)
    interval.change(100.0 + 0.0012, 80.0)  # arrives during sub-step 3: acts from sub-step 3
    interval.close(lambda n, torque: pieces.append((n, torque)))
    assert pieces == [(3, 50.0), (7, 80.0)] and interval.done and interval.held == 80.0
    pieces.clear()
    interval.open(200.0)
    interval.change(200.1, 90.0)  # after the interval's end: none of it
    interval.close(lambda n, torque: pieces.append((n, torque)))
    assert pieces == [(10, 80.0)] and interval.held == 90.0
    interval.change(201.0, 70.0)  # between intervals: in force from the next start
    pieces.clear()
    interval.open(202.0)
    interval.override(0.0)
    interval.close(lambda n, torque: pieces.append((n, torque)))
    assert pieces == [(10, 0.0)]


def test_the_wakeup_cost_is_measured_three_ways_and_leaves_no_request_behind() -> None:
    writable = os.access(DEVICE, os.W_OK)
    before = system_limit_us() if writable else None
    environment = dict(os.environ)
    cost = wakeup_cost(samples=50)
    assert dict(os.environ) == environment  # joined the isolated domain's settings, and back
    assert cost["samples"] == 50 and cost["pause_ms"] == 1.0
    for key in ("busy_us", "sleep_us") + (("sleep_low_latency_us",) if writable else ()):
        assert math.isfinite(cost[key]) and 0.0 < cost[key] < 1e5, (key, cost)
    if writable:
        assert system_limit_us() == before  # the request ended with the measurement
    else:
        assert cost["sleep_low_latency_us"] is None and str(DEVICE) in cost["refused"]


class _FakeNode:
    """What ``runtime.schedule`` reads of a node: its parameters, diagnostics and logger."""

    def __init__(self, priority: int | None) -> None:
        self.params = {} if priority is None else {"sched_fifo_priority": priority}
        self.diag = types.SimpleNamespace(values={})
        self.warnings: list[str] = []
        self.get_logger = lambda: types.SimpleNamespace(warning=self.warnings.append)


def test_schedule_asks_for_the_highest_priority_and_a_refusal_leaves_the_nodes_running(
        monkeypatch) -> None:
    from traction_control.nodes import runtime
    from traction_control.sched_fifo import SchedFifoError

    asked = []
    monkeypatch.setattr(runtime, "run_process_fifo", lambda p: asked.append(p) or 5)
    nodes = [_FakeNode(20), _FakeNode(40), _FakeNode(None)]
    runtime.schedule(nodes)
    assert asked == [40] and {n.diag.values["scheduling"] for n in nodes} == {"SCHED_FIFO 40"}

    def refuse(priority: int) -> int:
        raise SchedFifoError(f"SCHED_FIFO priority {priority} refused: not permitted")
    monkeypatch.setattr(runtime, "run_process_fifo", refuse)
    nodes = [_FakeNode(50)]
    runtime.schedule(nodes)  # no exception: the node runs on
    assert nodes[0].diag.values["scheduling"] == ("refused: SCHED_FIFO priority 50 refused: "
                                                  "not permitted")
    assert nodes[0].warnings == ["SCHED_FIFO priority 50 refused: not permitted"]
    nodes = [_FakeNode(0)]
    runtime.schedule(nodes)
    assert nodes[0].diag.values["scheduling"] == "system default"


@pytest.mark.parametrize("scheduling,refused", [("SCHED_FIFO 50", False),
                                                ("refused: not permitted", True), ("", True)])
def test_a_bench_run_whose_sched_fifo_was_not_held_says_so(
        scheduling: str, refused: bool, monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    def fake_run(spec: GraphSpec, out: Path) -> dict:
        out.mkdir(parents=True, exist_ok=True)
        report = {"cpu_wakeup_latency": "held at 0 us", "scheduling": scheduling}
        (out / "diagnostics.json").write_text(json.dumps({"nmpc_controller": report}))
        assert spec.sched_fifo_priority == 50
        return {"realtime_factor": 2.0}
    monkeypatch.setattr(graph_bench, "run_configuration", fake_run)
    spec = GraphSpec("preview", sched_fifo_priority=50)
    run = graph_bench._run(spec, tmp_path / "run", 0)
    if refused:
        assert run == {"refused": scheduling or "no report from nmpc_controller"}
    else:
        assert run["realtime_factor"] == 2.0


def test_a_gnss_reading_crosses_navsatfix_unchanged_and_an_unknown_covariance_is_nan() -> None:
    reading = GnssReading(12.3, 51.2431234567891, -0.5881234567891, 2.25, 1.21)
    msg = convert.nav_sat_fix_msg(reading)
    assert msg.position_covariance_type == NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
    assert math.isnan(msg.altitude) and msg.header.frame_id == convert.GNSS_FRAME
    assert convert.gnss_reading(msg) == reading
    msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_UNKNOWN
    msg.status.status = NavSatStatus.STATUS_NO_FIX
    back = convert.gnss_reading(msg)
    assert math.isnan(back.var_east_m2) and math.isnan(back.var_north_m2) and not back.has_fix
    msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_KNOWN
    msg.position_covariance[1] = msg.position_covariance[3] = 0.5
    assert convert.gnss_reading(msg).cov_east_north_m2 == 0.5
    no_fix = convert.nav_sat_fix_msg(dataclasses.replace(reading, has_fix=False,
                                                         var_east_m2=math.nan))
    assert no_fix.status.status == NavSatStatus.STATUS_NO_FIX
    assert no_fix.position_covariance_type == NavSatFix.COVARIANCE_TYPE_UNKNOWN


def test_a_gnss_velocity_crosses_twist_with_covariance_unchanged() -> None:
    reading = GnssVelocityReading(12.3, 11.234567890123, -6.54321098765, 0.0025, 0.0036,
                                  0.0012)
    msg = convert.gnss_velocity_msg(reading)
    assert msg.header.frame_id == convert.GNSS_FRAME and msg.twist.covariance[14] == -1.0
    assert msg.twist.covariance[1] == msg.twist.covariance[6] == 0.0012
    assert convert.gnss_velocity(msg) == reading
    msg.twist.covariance[0] = -1.0  # not measured
    unmeasured = convert.gnss_velocity(msg)
    assert math.isnan(unmeasured.var_east_m2s2) and unmeasured.cov_east_north_m2s2 == 0.0
