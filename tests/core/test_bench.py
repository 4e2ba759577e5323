"""``traction bench``'s goal check and table: each goal met or missed, and by how much."""

from __future__ import annotations

from tqdm import tqdm

from traction_control.analysis.bench import (ENTRIES, GOALS, _SolverRuns, check_goals,
                                             format_table, measure_interleaved)
from traction_control.analysis.metrics import compute_metrics
from traction_control.sim.experiment import run
from traction_control.sim.scenario import load_scenario


def _entry(median: float, peak: float, rmse: float) -> dict:
    step = {"median": median, "p99": 2 * median, "max": 3 * median, "steps": 1000}
    return {"step_ms": step, "prepare_ms": step, "feedback_ms": step, "peak_slip_fr": peak,
            "rmse_slip_fr": rmse, "solver_failures": 0}


def _bench(fast_ms: float, realtime_misses: int | None) -> dict:
    preset = {"fast": _entry(fast_ms, 0.050, 0.0365),
              "fast_rollout": _entry(fast_ms, 0.050, 0.0364),
              "reference": _entry(36.0, 0.0507, 0.0368)}
    preset.update(speedup_median=36.0 / fast_ms, speedup_feedback_median=36.0 / fast_ms,
                  peak_slip_difference=0.0007, rmse_relative_difference=0.3 / 36.8)
    realtime = None if realtime_misses is None else {
        "latency_ms": {"median": 3.0, "p99": 4.0, "max": 5.0}, "deadline_misses": realtime_misses,
        "deadline_ticks": 12000, "duration_s": 60.0, "rate_hz": 200.0}
    return {"simulation": preset, "experiment": preset, "realtime": realtime,
            "closed_loop": {"inprocess_realtime_factor": 25.0, "lockstep_realtime_factor": 0.5}}


def test_goals_say_met_or_by_how_much_they_are_missed() -> None:
    goals = {g["goal"]: g for g in check_goals(_bench(1.5, 12))}
    assert set(goals) == set(GOALS)
    median = goals["simulation.fast.step_ms.median"]
    assert median["met"] is False and median["note"] == "missed: 5.00x the target"
    assert goals["simulation.speedup_median"]["note"] == "missed: 12.50x short"  # 24x of 300x
    assert goals["simulation.peak_slip_difference"]["met"] is True
    assert goals["closed_loop.inprocess_realtime_factor"]["note"] == "met"
    assert goals["closed_loop.lockstep_realtime_factor"]["note"] == "missed: 4.00x short"
    assert goals["realtime.deadline_misses"]["note"] == "missed by 12"
    bench = _bench(1.5, 12)
    bench["timer_floor_plain"] = {"over_half_period": 28, "duration_s": 60.0}
    bench["cpu_gaps"] = {"over_2.5ms": 67, "duration_s": 60.0}
    goals = {g["goal"]: g for g in check_goals(bench)}
    assert goals["realtime.deadline_misses"]["note"] == (
        "missed by 12 (the machine alone: a bare loop at the same rate woke later than half a "
        "period 28 times in 60 s; a busy loop lost its CPU for more than 2.5 ms 67 times in "
        "60 s)")
    assert goals["simulation.speedup_median"]["note"] == "missed: 12.50x short"
    fast = [g for g in check_goals(_bench(0.1, 0)) if g["goal"].startswith("simulation.fast")]
    assert len(fast) == 2 and all(g["met"] and g["note"] == "met" for g in fast)


def test_a_goal_not_measured_is_said_so_and_the_table_shows_every_goal() -> None:
    bench = _bench(1.5, None)
    bench["goals"] = check_goals(bench)
    realtime = next(g for g in bench["goals"] if g["goal"] == "realtime.deadline_misses")
    assert realtime["met"] is None and realtime["note"] == "not measured"
    table = format_table(bench)
    assert "speed-up (median step) 24.0x" in table
    assert all(goal in table for goal in GOALS)
    assert "realtime graph" not in table  # nothing measured, nothing shown


def test_the_table_shows_the_low_latency_runs_and_says_why_one_was_not_measured() -> None:
    bench = _bench(0.25, 100)
    bench["realtime_low_latency"] = dict(bench["realtime"], deadline_misses=7,
                                         host_steal_ms=40.0, peak_slip_fr=0.0516,
                                         misses_near_host_steal=3,
                                         on_time_near_host_steal_share=0.024,
                                         misses_near_kernel_threads=5,
                                         on_time_near_kernel_threads_share=0.021,
                                         kernel_threads_cpu_ms={"kdamond.0": 412.4,
                                                                "kworker/0:1": 3.0},
                                         misses_answered_within_period=2, misses_unanswered=1)
    bench["realtime_composed_low_latency"] = {"refused": "refused: no permission"}
    bench["cpu_wakeup_latency_system_us"] = 2000000000
    bench["wakeup"] = {"pause_ms": 1.0, "samples": 2000, "busy_us": 5.0, "sleep_us": 84.0,
                       "sleep_low_latency_us": 9.25}
    bench["closed_loop"].update(lockstep_low_latency_realtime_factor=1.4,
                                lockstep_low_latency_realtime_factors=[1.2, 1.4, 1.5],
                                lockstep_low_latency_step_latency_ms={
                                    "median": 2.25, "p99": 6.5, "max": 41.0},
                                lockstep_composed_low_latency_realtime_factor=None,
                                lockstep_composed_low_latency_refused="refused: no device")
    bench["goals"] = check_goals(bench)
    table = format_table(bench).splitlines()
    low = "with a 0 us CPU wake-up latency limit held by nmpc_controller"
    assert (f"lockstep ROS graph {low}: 1.40x real time (median of 1.20, 1.40, 1.50); a "
            "step's chain median 2.25 ms, p99 6.50 ms, max 41.0 ms") in table
    assert f"lockstep, composed, {low}: not measured (refused: no device)" in table
    assert any(line.startswith(f"realtime graph, simulation preset {low} (200 Hz)")
               and line.endswith("deadline misses 7 of 12000 in 60 s, peak slip 0.052 "
                                 "(host steal 40 ms); 3 of the misses with host steal within "
                                 "20 ms (on-time ticks: 2.4 %); 5 with the busiest kernel "
                                 "threads running over 0.5 ms from 2 ms before their tick to 5 "
                                 "ms after (on-time ticks: 2.1 %; kdamond.0 412 ms, "
                                 "kworker/0:1 3 ms); of the misses 2 answered within "
                                 "a period of their sample, 1 never")
               for line in table)
    assert (f"realtime graph, simulation preset, composed, {low}: not measured "
            "(refused: no permission)") in table
    assert "the system's CPU wake-up latency limit in the other runs: 2000000000 us" in table
    assert ("one publish after a 1 ms pause (median of 2000): busy-waiting 5.0 us, sleeping "
            "84.0 us, sleeping with a 0 us wake-up limit 9.2 us") in table
    # the goal is checked on the graph as the machine comes, not on the low-latency runs
    misses = next(g for g in bench["goals"] if g["goal"] == "realtime.deadline_misses")
    assert misses["measured"] == 100


def test_the_table_shows_the_runs_with_real_time_settings() -> None:
    bench = _bench(0.25, 100)
    bench["realtime_composed_rt"] = dict(bench["realtime"], deadline_misses=16)
    bench["realtime_rt"] = {"refused": "refused: SCHED_FIFO priority 50 refused: not permitted"}
    bench["closed_loop"].update(lockstep_rt_realtime_factor=2.4,
                                lockstep_rt_realtime_factors=[2.0, 2.4, 2.45])
    bench["goals"] = check_goals(bench)
    table = format_table(bench).splitlines()
    rt = ("with that limit and every node at SCHED_FIFO 50")
    assert f"lockstep ROS graph {rt}: 2.40x real time (median of 2.00, 2.40, 2.45)" in table
    assert any(line.startswith(f"realtime graph, simulation preset, composed, {rt} (200 Hz)")
               and "deadline misses 16 of 12000" in line for line in table)
    assert (f"realtime graph, simulation preset {rt}: not measured (refused: SCHED_FIFO "
            "priority 50 refused: not permitted)") in table
    # the goals stay on the graph as the machine comes
    goals = {g["goal"]: g for g in bench["goals"]}
    assert goals["closed_loop.lockstep_realtime_factor"]["measured"] == 0.5
    assert goals["realtime.deadline_misses"]["measured"] == 100


def test_the_table_shows_sched_fifo_alone_and_the_cpu_of_a_step() -> None:
    bench = _bench(0.25, 100)
    bench["realtime_fifo"] = dict(bench["realtime"], deadline_misses=40)
    bench["closed_loop"].update(
        lockstep_fifo_realtime_factor=2.05, lockstep_fifo_realtime_factors=[1.95, 2.05, 2.15],
        lockstep_fifo_cpu_ms_per_step={"plant_simulator": 1.1, "state_estimator": 0.58,
                                       "total": 1.68},
        lockstep_fifo_cpus_busy=0.7)
    bench["goals"] = check_goals(bench)
    table = format_table(bench).splitlines()
    fifo = "with every node at SCHED_FIFO 50, no limit"
    assert (f"lockstep ROS graph {fifo}: 2.05x real time (median of 1.95, 2.05, 2.15); CPU "
            "per step 1.68 ms (plant_simulator 1.10, state_estimator 0.58), 0.70 CPUs busy"
            ) in table
    assert any(line.startswith(f"realtime graph, simulation preset {fifo} (200 Hz)")
               and "deadline misses 40 of 12000" in line for line in table)
    goals = {g["goal"]: g for g in bench["goals"]}  # the goal stays on the machine as it comes
    assert goals["closed_loop.lockstep_realtime_factor"]["measured"] == 0.5


def test_the_table_shows_the_lockstep_graphs_floor_beside_the_graph() -> None:
    bench = _bench(0.25, 100)
    bench["closed_loop"].update(
        lockstep_floor_realtime_factor=3.1, lockstep_floor_realtime_factors=[3.0, 3.1, 3.12],
        lockstep_floor_step_latency_ms={"median": 1.55, "p99": 2.7, "max": 13.6},
        lockstep_floor_cpu_ms_per_step={"plant_simulator": 0.58, "total": 2.39},
        lockstep_floor_cpus_busy=1.48)
    bench["goals"] = check_goals(bench)
    table = format_table(bench).splitlines()
    floor = next(i for i, line in enumerate(table) if line.startswith("lockstep graph's floor"))
    assert table[floor] == (
        "lockstep graph's floor (its processes, topics and QoS, callbacks that only forward): "
        "3.10x real time (median of 3.00, 3.10, 3.12); a step's chain median 1.55 ms, p99 "
        "2.70 ms, max 13.6 ms; CPU per step 2.39 ms (plant_simulator 0.58), 1.48 CPUs busy")
    assert table[floor + 1].startswith("lockstep ROS graph: 0.50x real time")
    goals = {g["goal"]: g for g in bench["goals"]}  # the goal is the graph's, not the floor's
    assert goals["closed_loop.lockstep_realtime_factor"]["measured"] == 0.5


def test_the_table_shows_the_timer_floor() -> None:
    bench = _bench(0.25, 100)
    bench["timer_floor"] = {"period_ms": 5.0, "duration_s": 60.0, "wakeups": 12000,
                            "late_ms": {"median": 0.025, "p99": 0.154, "max": 7.27},
                            "over_1ms": 63, "over_half_period": 15, "sched_fifo_priority": 50,
                            "cpu_wakeup_latency_us": 0, "refused": []}
    bench["goals"] = check_goals(bench)
    assert ("a bare 200 Hz loop at SCHED_FIFO 50 with a 0 us wake-up limit (the floor under "
            "the realtime graph): 12000 wake-ups in 60 s, late median 0.025 ms, p99 0.154 ms, "
            "max 7.27 ms; 15 later than half a period") in format_table(bench).splitlines()


def test_the_table_shows_the_timer_floor_as_the_machine_comes() -> None:
    bench = _bench(0.25, 100)
    bench["timer_floor_plain"] = {"period_ms": 5.0, "duration_s": 60.0, "wakeups": 12000,
                                  "late_ms": {"median": 0.111, "p99": 0.266, "max": 18.07},
                                  "over_1ms": 44, "over_half_period": 28,
                                  "sched_fifo_priority": None, "cpu_wakeup_latency_us": None,
                                  "refused": []}
    bench["goals"] = check_goals(bench)
    assert ("a bare 200 Hz loop at normal priority (the floor under the goal's realtime run): "
            "12000 wake-ups in 60 s, late median 0.111 ms, p99 0.266 ms, max 18.07 ms; 28 "
            "later than half a period") in format_table(bench).splitlines()


def test_the_table_shows_the_cpu_gaps() -> None:
    bench = _bench(0.25, 100)
    per_cpu = {"gaps": 150, "total_ms": 290.0, "max_ms": 22.6, "over_1ms": 80,
               "over_2.5ms": 30, "over_5ms": 7}
    bench["cpu_gaps"] = {"duration_s": 60.0, "gap_ms": 0.5, "cpus": {"0": per_cpu, "1": per_cpu},
                         "host_steal_ms": 140.0, "gaps": 300, "total_ms": 580.4,
                         "max_ms": 22.6, "over_1ms": 160, "over_2.5ms": 60, "over_5ms": 14}
    bench["goals"] = check_goals(bench)
    line = ("a busy loop on each of 2 CPUs for 60 s (the machine taking a CPU away): 300 gaps "
            "over 0.5 ms, 160 over 1 ms, 60 over 2.5 ms, 14 over 5 ms, max 22.6 ms, 580 ms in "
            "all (host steal accounted: 140 ms)")
    assert line in format_table(bench).splitlines()  # a bench.json from before 2026-12-24
    bench["cpu_gaps"].update(kernel_threads_ms=421.3,
                             kernel_threads_top_ms={"kdamond.0": 401.2, "kworker/1:1": 9.4})
    assert (line + "; the guest kernel's threads ran 421 ms (kdamond.0 401 ms, kworker/1:1 "
            "9 ms)") in format_table(bench).splitlines()


def test_the_table_names_the_machine() -> None:
    bench = _bench(0.1, 0)
    bench["goals"] = check_goals(bench)
    bench["machine"] = {"cpu_model": "X", "cpus": 2, "kernel": "6.1", "virtual": True,
                        "cpuidle_driver": None, "guest_halt_poll_ns": 0}
    assert "machine: X, 2 CPUs, Linux 6.1, virtual, halt polling 0 ns" in (
        format_table(bench).splitlines())


def test_the_solvers_are_timed_one_seed_each_in_turn() -> None:
    """Real runs of step-mu at the experiment preset (88 steps a seed): two entries, two
    seeds each, alternating; the quality is seed 1's, as a run of its own gives it."""
    entries = [_SolverRuns("experiment", "preview", *row) for row in ENTRIES[:2]]
    with tqdm(disable=True) as bar:
        order = measure_interleaved(entries, 150, bar)
    assert order == [("fast", 1), ("fast_in_caller", 1), ("fast", 2), ("fast_in_caller", 2)]
    fast = entries[0].entry()
    assert fast["runs"] == 2 and fast["step_ms"]["steps"] == 176
    assert fast["prepare_ms"]["steps"] == fast["feedback_ms"]["steps"] == 176
    assert "prepare_ms" in entries[1].entry()
    # the same solver, its preparation in the worker thread or in the caller's
    assert [e.setup.controller.solver.background_preparation for e in entries] == [True, False]
    assert entries[1].entry()["peak_slip_fr"] == fast["peak_slip_fr"]
    setup = entries[0].setup
    alone = run(setup, load_scenario("step-mu"), "preview")
    assert fast["peak_slip_fr"] == compute_metrics(alone.trace, 0)["peak_slip_fr"]
    with tqdm(disable=True) as bar:  # enough steps already: nothing more runs
        assert measure_interleaved(entries, 150, bar) == []
