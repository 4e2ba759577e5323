"""``traction bench``: solver step times, control quality and closed-loop speed, one run.

Every figure in ``bench.json`` is measured in the same invocation on the same machine:

* per preset (``experiment`` N=10, ``simulation`` N=50): the step time of the fast RTI
  (preparation, feedback, their sum; condensed QP; the classic split with its preparation
  in the background, the default), of the same with its preparation in the caller's
  thread (``fast_in_caller``: one CPU, where the default hands work to the other), of its
  rollout variant (linearised once x_in is known), of the same RTI with HPIPM as the QP
  solver and of the converged reference (IPOPT), median / p99 / max over at least
  ``min_steps`` control steps of the step-mu scenario (repeated with further noise seeds
  until there are enough; the solvers one seed each in turn, the order in ``order``), the
  ratio of the default's to the reference's, and the control quality (peak and RMSE of the
  front-right slip, seed 1);
* the in-process closed loop's speed (simulated seconds per wall second; the median of
  ``INPROCESS_RUNS`` runs of step-mu, each in ``inprocess_realtime_factors``);
* the lockstep and realtime ROS graph figures when the graph runner is installed
  (:mod:`traction_control.graph`), otherwise ``null`` with the reason.

``machine`` says what it ran on (:mod:`traction_control.analysis.machine`).

Goals from the project's issue are checked and the shortfall stated.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
from tqdm import tqdm

from traction_control.analysis.bench_plot import plot_bench
from traction_control.analysis.cpu_gaps import THRESHOLDS_MS as CPU_GAP_THRESHOLDS_MS
from traction_control.analysis.machine import describe_machine, machine_line
from traction_control.analysis.metrics import compute_metrics
from traction_control.analysis.timing_csv import read_timing
from traction_control.control.nmpc import TractionController
from traction_control.control.solution import SolveResult
from traction_control.cpu_latency import LOW_LATENCY_US
from traction_control.sched_fifo import DEFAULT_PRIORITY
from traction_control.sim.experiment import Setup, run
from traction_control.sim.scenario import load_scenario

ENTRIES = (  # name in bench.json: solver kind, preparation, QP solver of the fast RTI,
    # background preparation (the shift's, in the C step's worker thread)
    ("fast", "fast", "shift", "condensed", True),
    ("fast_in_caller", "fast", "shift", "condensed", False),
    ("fast_rollout", "fast", "rollout", "condensed", True),
    ("fast_hpipm", "fast", "shift", "hpipm", True),
    ("reference", "ipopt", "shift", "condensed", True),
)
INPROCESS_RUNS = 15  # one run is 0.1-0.17 s of wall time: its speed varies up to 1.8x run to
# run, in slow stretches of a second or so (13.5-24.3x within 15 runs here); five runs, 0.5 s,
# could fall in one of them whole
GOALS = {
    "simulation.fast.step_ms.median": ("<=", 0.3),
    "simulation.fast.step_ms.p99": ("<=", 1.0),
    "simulation.speedup_median": (">=", 300.0),
    "simulation.peak_slip_difference": ("<=", 0.005),
    "simulation.rmse_relative_difference": ("<=", 0.05),
    "closed_loop.inprocess_realtime_factor": (">=", 20.0),
    "closed_loop.lockstep_realtime_factor": (">=", 2.0),
    "realtime.deadline_misses": ("<=", 0),
}


def _stats(values_s: list[float]) -> dict[str, float]:
    ms = np.asarray(values_s) * 1e3
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)),
            "max": float(np.max(ms)), "steps": int(ms.size)}


class _SolverRuns:
    """One solver entry of the bench at one preset: its controller, and the step-mu runs
    it has made so far (a new noise seed each), timed step by step."""

    def __init__(self, preset: str, configuration: str, name: str, solver: str,
                 preparation: str, qp_solver: str, background: bool) -> None:
        setup = Setup.load(preset=preset, solver=solver)
        self.name, self.solver, self.configuration = name, solver, configuration
        self.setup = dataclasses.replace(setup, controller=setup.controller.replace(
            solver=dataclasses.replace(setup.controller.solver, preparation=preparation,
                                       qp_solver=qp_solver,
                                       background_preparation=background)))
        self.scenario = load_scenario("step-mu")
        self.controller = TractionController(self.setup.vehicle, self.setup.controller,
                                             configuration)
        self.log: list[SolveResult] = []
        self.quality: dict[str, Any] = {}
        self.seeds = 0

    def run_seed(self, bar: tqdm[Any]) -> None:
        """One more run of step-mu, with the next noise seed (seed 1 gives the quality)."""
        self.seeds += 1
        self.controller.solve_log = self.log
        result = run(self.setup, dataclasses.replace(self.scenario, seed=self.seeds),
                     self.configuration, controller=self.controller)
        if self.seeds == 1:
            self.quality = compute_metrics(result.trace, result.solver_failures)
        bar.update(len(result.trace))

    def entry(self) -> dict[str, Any]:
        """The entry of ``bench.json``."""
        log, quality = self.log, self.quality
        entry = {"step_ms": _stats([r.solve_time_s for r in log]),
                 "peak_slip_fr": quality["peak_slip_fr"], "rmse_slip_fr": quality["rmse_slip_fr"],
                 "peak_slip_fr_low_mu": quality["peak_slip_fr_low_mu"],
                 "solver_failures": int(sum(not r.success for r in log)), "runs": self.seeds}
        if self.solver == "fast":
            entry["prepare_ms"] = _stats([r.prepare_s for r in log])
            entry["feedback_ms"] = _stats([r.feedback_s for r in log])
            entry["stage_lanes"] = self.controller.solver.lanes  # 4: on AVX2 lanes
            entry["stage_lane_mode"] = self.controller.solver.lane_mode
        return entry


def measure_interleaved(entries: list[_SolverRuns], min_steps: int,
                        bar: tqdm[Any]) -> list[tuple[str, int]]:
    """Run every entry one seed at a time, in turn, until each has ``min_steps`` timed steps;
    returns the (name, seed) of each run in the order they ran.

    In turn, so that the fast solvers' steps and the reference's are timed over the same
    stretch of wall time: on this machine the fast step's median over 1000 steps moved
    0.102-0.186 ms within the hour in alternated bench runs of the same code, and a ratio
    of two medians timed minutes apart carries that drift.
    """
    order = []
    while pending := [e for e in entries if len(e.log) < min_steps]:
        for e in pending:
            e.run_seed(bar)
            order.append((e.name, e.seeds))
    return order


def _inprocess_speed(configuration: str) -> dict[str, Any]:
    setup = Setup.load(preset="simulation")
    scenario = load_scenario("step-mu")
    controller = TractionController(setup.vehicle, setup.controller, configuration)
    run(setup, scenario, configuration, controller=controller)  # warm: caches, imports
    walls = []
    for _ in range(INPROCESS_RUNS):
        start = time.perf_counter()
        run(setup, scenario, configuration, controller=controller)
        walls.append(time.perf_counter() - start)
    wall = float(np.median(walls))
    return {"inprocess_realtime_factor": scenario.duration_s / wall,
            "inprocess_realtime_factors": [scenario.duration_s / w for w in walls],
            "inprocess_wall_s": wall, "simulated_s": scenario.duration_s}


def _lookup(bench: dict[str, Any], dotted: str) -> Any:
    value: Any = bench
    for part in dotted.split("."):
        if not isinstance(value, dict) or part not in value:
            return None
        value = value[part]
    return value


def check_goals(bench: dict[str, Any]) -> list[dict[str, Any]]:
    """Each goal with its measured value, whether it is met and by how much it is missed."""
    out = []
    for key, (op, target) in GOALS.items():
        value = _lookup(bench, key)
        if value is None:
            out.append({"goal": key, "target": f"{op} {target}", "measured": None, "met": None,
                        "note": "not measured"})
            continue
        met = value <= target if op == "<=" else value >= target
        if met:
            note = "met"
        elif op == "<=":
            note = f"missed: {value / target:.2f}x the target" if target else f"missed by {value}"
        else:
            note = f"missed: {target / value:.2f}x short" if value else "missed"
        if not met:
            note += _floor_under(bench, key)
        out.append({"goal": key, "target": f"{op} {target}", "measured": value, "met": met,
                    "note": note})
    return out


def _floor_under(bench: dict[str, Any], goal: str) -> str:
    """For the realtime goal: what the machine alone did in the same conditions, as
    ' (...)', from the bare loop as the machine comes and the CPU gaps; else ''."""
    if goal != "realtime.deadline_misses":
        return ""
    parts = []
    floor, gaps = bench.get("timer_floor_plain"), bench.get("cpu_gaps")
    if floor:
        parts.append(f"a bare loop at the same rate woke later than half a period "
                     f"{floor['over_half_period']} times in {floor['duration_s']:.0f} s")
    if gaps:
        parts.append(f"a busy loop lost its CPU for more than 2.5 ms {gaps['over_2.5ms']} "
                     f"times in {gaps['duration_s']:.0f} s")
    return f" (the machine alone: {'; '.join(parts)})" if parts else ""


def run_bench(out_dir: Path, *, min_steps: int = 1000, configuration: str = "preview",
              graph: Callable[[], dict[str, Any]] | None = None,
              realtime_timing: Path | None = None,
              show_progress: bool = True) -> dict[str, Any]:
    """Measure everything and write ``out_dir/bench.json`` and ``out_dir/bench.png``
    (:func:`~traction_control.analysis.bench_plot.plot_bench`; ``realtime_timing``: where
    ``graph`` leaves the realtime run's ``timing.csv``); returns the dictionary."""
    out_dir.mkdir(parents=True, exist_ok=True)
    step_times_ms: dict[str, dict[str, np.ndarray]] = {}
    bench: dict[str, Any] = {"configuration": configuration, "scenario": "step-mu",
                             "machine": describe_machine()}
    with tqdm(total=2 * len(ENTRIES) * min_steps, desc="bench", unit="step",
              disable=not show_progress) as bar:
        for preset in ("experiment", "simulation"):
            bar.set_postfix_str(f"{preset} preset, the solvers in turn")
            entries = [_SolverRuns(preset, configuration, *row) for row in ENTRIES]
            bench[preset] = {"order": measure_interleaved(entries, min_steps, bar)}
            bench[preset].update({e.name: e.entry() for e in entries})
            step_times_ms[preset] = {e.name: 1e3 * np.array([r.solve_time_s for r in e.log])
                                     for e in entries}
    for preset in ("experiment", "simulation"):
        b = bench[preset]
        b["speedup_median"] = b["reference"]["step_ms"]["median"] / b["fast"]["step_ms"]["median"]
        b["speedup_feedback_median"] = (b["reference"]["step_ms"]["median"]
                                        / b["fast"]["feedback_ms"]["median"])
        b["peak_slip_difference"] = abs(b["fast"]["peak_slip_fr"] - b["reference"]["peak_slip_fr"])
        b["rmse_relative_difference"] = (abs(b["fast"]["rmse_slip_fr"]
                                             - b["reference"]["rmse_slip_fr"])
                                         / b["reference"]["rmse_slip_fr"])
    bench["closed_loop"] = _inprocess_speed(configuration)
    if graph is not None:
        graph_results = graph()
        bench["closed_loop"].update(graph_results.get("closed_loop", {}))
        bench["realtime"] = None
        bench.update({k: v for k, v in graph_results.items() if k != "closed_loop"})
    else:
        bench["closed_loop"]["lockstep_realtime_factor"] = None
        bench["realtime"] = None
    bench["goals"] = check_goals(bench)
    with open(out_dir / "bench.json", "w", encoding="utf-8") as stream:
        json.dump(bench, stream, indent=2)
    timing = (read_timing(realtime_timing) if bench["realtime"] and realtime_timing is not None
              and realtime_timing.is_file() else None)
    plot_bench(bench, step_times_ms, GOALS, out_dir / "bench.png", timing)
    return bench


def _interference_at_misses(rt: dict[str, Any]) -> str:
    """'; 5 of the misses with host steal within 20 ms (on-time ticks: 2.4 %); 21 with the
    kernel threads busy near their tick (on-time ticks: 2.0 %; kdamond.0 410 ms)' or ''."""
    out = ""
    near, share = rt.get("misses_near_host_steal"), rt.get("on_time_near_host_steal_share")
    if near is not None and share is not None:
        out += (f"; {near} of the misses with host steal within 20 ms "
                f"(on-time ticks: {100 * share:.1f} %)")
    near = rt.get("misses_near_kernel_threads")
    share = rt.get("on_time_near_kernel_threads_share")
    if near is not None and share is not None:
        busiest = ", ".join(f"{name} {ms:.0f} ms" for name, ms in
                            (rt.get("kernel_threads_cpu_ms") or {}).items())
        out += (f"; {near} with the busiest kernel threads running over 0.5 ms from 2 ms "
                f"before their tick to 5 ms after (on-time ticks: {100 * share:.1f} %"
                + (f"; {busiest}" if busiest else "") + ")")
    return out


def _kernel_threads_ran(gaps: dict[str, Any]) -> str:
    """'; the guest kernel's threads ran 420 ms (kdamond.0 401 ms, ...)' or ''."""
    if gaps.get("kernel_threads_ms") is None:
        return ""
    top = ", ".join(f"{name} {ms:.0f} ms"
                    for name, ms in (gaps.get("kernel_threads_top_ms") or {}).items())
    return (f"; the guest kernel's threads ran {gaps['kernel_threads_ms']:.0f} ms"
            + (f" ({top})" if top else ""))


def _miss_split(rt: dict[str, Any]) -> str:
    """'; of the misses 9 answered within a period of their sample, 4 never' or ''."""
    within, never = rt.get("misses_answered_within_period"), rt.get("misses_unanswered")
    if within is None or never is None or not rt.get("deadline_misses"):
        return ""
    return f"; of the misses {within} answered within a period of their sample, {never} never"


def _cpu_per_step(cpu_ms: dict[str, float] | None, busy: float | None) -> str:
    """'; CPU per step 4.62 ms (plant_simulator 1.10, ...), 1.68 CPUs busy' or ''."""
    if not cpu_ms or busy is None:
        return ""
    nodes = ", ".join(f"{name} {ms:.2f}" for name, ms in cpu_ms.items() if name != "total")
    return f"; CPU per step {cpu_ms['total']:.2f} ms ({nodes}), {busy:.2f} CPUs busy"


def format_table(bench: dict[str, Any]) -> str:
    """A plain-text table of the benchmark."""
    lines = [f"{'preset':11s} {'solver':14s} {'step median':>11s} {'p99':>8s} {'max':>8s} "
             f"{'prep med':>9s} {'fb med':>8s} {'peak':>7s} {'rmse':>8s} {'fail':>5s}"]
    for preset in ("experiment", "simulation"):
        for name in (entry[0] for entry in ENTRIES):
            e = bench[preset].get(name)
            if e is None:
                continue
            prep = e.get("prepare_ms", {}).get("median")
            fb = e.get("feedback_ms", {}).get("median")
            lines.append(
                f"{preset:11s} {name:14s} {e['step_ms']['median']:9.3f}ms "
                f"{e['step_ms']['p99']:6.3f}ms {e['step_ms']['max']:6.2f}ms "
                f"{'' if prep is None else f'{prep:7.3f}ms':>9s} "
                f"{'' if fb is None else f'{fb:6.3f}ms':>8s} {e['peak_slip_fr']:7.4f} "
                f"{e['rmse_slip_fr']:8.5f} {e['solver_failures']:5d}")
        b = bench[preset]
        lines.append(f"{preset:11s} speed-up (median step) {b['speedup_median']:.1f}x, peak "
                     f"difference {b['peak_slip_difference']:.4f}, RMSE difference "
                     f"{100 * b['rmse_relative_difference']:.1f} %")
    cl = bench["closed_loop"]
    each = cl.get("inprocess_realtime_factors")
    lines.append(f"in-process loop: {cl['inprocess_realtime_factor']:.2f}x real time"
                 + (f" (median of {', '.join(f'{f:.2f}' for f in each)})" if each else ""))
    low = f"with a {LOW_LATENCY_US} us CPU wake-up latency limit held by nmpc_controller"
    rt_settings = f"with that limit and every node at SCHED_FIFO {DEFAULT_PRIORITY}"
    fifo = f"with every node at SCHED_FIFO {DEFAULT_PRIORITY}, no limit"
    for key, what in (("lockstep_floor", "lockstep graph's floor (its processes, topics and "
                                         "QoS, callbacks that only forward)"),
                      ("lockstep", "lockstep ROS graph"),
                      ("lockstep_composed", "lockstep ROS graph, stack composed in one process"),
                      ("lockstep_low_latency", f"lockstep ROS graph {low}"),
                      ("lockstep_composed_low_latency", f"lockstep, composed, {low}"),
                      ("lockstep_rt", f"lockstep ROS graph {rt_settings}"),
                      ("lockstep_composed_rt", f"lockstep, composed, {rt_settings}"),
                      ("lockstep_fifo", f"lockstep ROS graph {fifo}"),
                      ("lockstep_composed_fifo", f"lockstep, composed, {fifo}")):
        if cl.get(f"{key}_refused"):
            lines.append(f"{what}: not measured ({cl[f'{key}_refused']})")
        elif cl.get(f"{key}_realtime_factor") is not None:
            each = cl.get(f"{key}_realtime_factors")
            step = cl.get(f"{key}_step_latency_ms")
            lines.append(f"{what}: {cl[f'{key}_realtime_factor']:.2f}x real time"
                         + (f" (median of {', '.join(f'{f:.2f}' for f in each)})" if each
                            else "")
                         + ("" if not step else
                            f"; a step's chain median {step['median']:.2f} ms, p99 "
                            f"{step['p99']:.2f} ms, max {step['max']:.1f} ms")
                         + _cpu_per_step(cl.get(f"{key}_cpu_ms_per_step"),
                                         cl.get(f"{key}_cpus_busy")))
    for key, what in (("realtime", "simulation preset"), ("realtime_experiment",
                                                            "experiment preset"),
                      ("realtime_low_latency", f"simulation preset {low}"),
                      ("realtime_composed_low_latency", f"simulation preset, composed, {low}"),
                      ("realtime_rt", f"simulation preset {rt_settings}"),
                      ("realtime_composed_rt", f"simulation preset, composed, {rt_settings}"),
                      ("realtime_fifo", f"simulation preset {fifo}")):
        rt = bench.get(key)
        if rt and "refused" in rt:
            lines.append(f"realtime graph, {what}: not measured ({rt['refused']})")
        elif rt:
            lines.append(f"realtime graph, {what} ({rt.get('rate_hz') or 0:.0f} Hz): "
                         f"latency median {rt['latency_ms']['median']:.2f} ms, p99 "
                         f"{rt['latency_ms']['p99']:.2f} ms, deadline misses "
                         f"{rt['deadline_misses']} of {rt.get('deadline_ticks')} in "
                         f"{rt['duration_s']:.0f} s"
                         + ("" if rt.get("peak_slip_fr") is None
                            else f", peak slip {rt['peak_slip_fr']:.3f}")
                         + ("" if rt.get("host_steal_ms") is None
                            else f" (host steal {rt['host_steal_ms']:.0f} ms)")
                         + _interference_at_misses(rt) + _miss_split(rt))
    wake = bench.get("wakeup")
    if wake:
        low_us = wake.get("sleep_low_latency_us")
        lines.append(f"one publish after a {wake['pause_ms']:g} ms pause (median of "
                     f"{wake['samples']}): busy-waiting {wake['busy_us']:.1f} us, sleeping "
                     f"{wake['sleep_us']:.1f} us, sleeping with a {LOW_LATENCY_US} us wake-up "
                     "limit " + (f"{low_us:.1f} us" if low_us is not None
                                 else f"not measured ({wake.get('refused')})"))
    for key, what in (("timer_floor", "the floor under the realtime graph"),
                      ("timer_floor_plain", "the floor under the goal's realtime run")):
        floor = bench.get(key)
        if not floor:
            continue
        settings = (f"at SCHED_FIFO {floor['sched_fifo_priority']}"
                    if floor.get("sched_fifo_priority") else "at normal priority")
        if floor.get("cpu_wakeup_latency_us") is not None:
            settings += f" with a {floor['cpu_wakeup_latency_us']} us wake-up limit"
        late = floor["late_ms"]
        lines.append(f"a bare {1e3 / floor['period_ms']:.0f} Hz loop {settings} ({what}): "
                     f"{floor['wakeups']} wake-ups in {floor['duration_s']:.0f} s, late median "
                     f"{late['median']:.3f} ms, p99 {late['p99']:.3f} ms, max "
                     f"{late['max']:.2f} ms; {floor['over_half_period']} later than half a "
                     "period" + (f" (refused: {'; '.join(floor['refused'])})"
                                 if floor.get("refused") else ""))
    gaps = bench.get("cpu_gaps")
    if gaps:
        steal = gaps.get("host_steal_ms")
        lines.append(f"a busy loop on each of {len(gaps['cpus'])} CPUs for "
                     f"{gaps['duration_s']:.0f} s (the machine taking a CPU away): "
                     f"{gaps['gaps']} gaps over {gaps['gap_ms']:g} ms, "
                     + ", ".join(f"{gaps[f'over_{t:g}ms']} over {t:g} ms"
                                 for t in CPU_GAP_THRESHOLDS_MS)
                     + f", max {gaps['max_ms']:.1f} ms, {gaps['total_ms']:.0f} ms in all"
                     + ("" if steal is None else f" (host steal accounted: {steal:.0f} ms)")
                     + _kernel_threads_ran(gaps))
    if bench.get("cpu_wakeup_latency_system_us") is not None:
        lines.append(f"the system's CPU wake-up latency limit in the other runs: "
                     f"{bench['cpu_wakeup_latency_system_us']} us")
    if bench.get("machine"):
        lines.append(machine_line(bench["machine"]))
    lines.append("goals:")
    for g in bench["goals"]:
        lines.append(f"  {g['goal']:40s} {g['target']:>10s}  measured {g['measured']}  "
                     f"{g['note']}")
    return "\n".join(lines)
