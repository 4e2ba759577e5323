"""``traction demo``: the step-mu experiment through the ROS 2 node graph.

For each configuration a fresh graph (five node processes on an isolated domain) runs the
scenario; the plant's trace becomes ``DIR/<configuration>/{metrics.json, trace.csv, fig3.png}``
exactly as ``traction sim`` writes them, plus the nodes' logs, parameters, final diagnostics,
(realtime) per-tick timing and, by default, a bag of every topic (``DIR/<configuration>/bag``,
rosbag2 with MCAP storage; ``traction report`` on it gives the same metrics). Then a
comparison plot and ``DIR/report.md`` with the paper's numbers, and the graph's timing:
realtime factor in lockstep; sensor-to-command latency, jitter and deadline misses in
realtime. With ``--timeline`` each run also gets ``timeline.md`` and ``timeline.png``: its
typical step, node by node (:mod:`traction_control.analysis.timeline`).
"""

from __future__ import annotations

import json
import math
import signal
import threading
from pathlib import Path
from typing import Any, Callable, Iterator

from tqdm import tqdm

from traction_control.analysis.plots import plot_runs
from traction_control.analysis.report import write_step_mu_report
from traction_control.analysis.timeline import write_report as write_timeline_report
from traction_control.analysis.trace import Trace
from traction_control.graph.session import GraphSession, GraphSpec, with_cpu_wakeup_latency
from traction_control.sim.experiment import Setup, write_run

AfterRun = Callable[[GraphSession], dict[str, Any]]

DEMO_CONFIGURATIONS = ("passive", "nmpc", "preview")
TIMING_KEYS = ("realtime_factor", "wall_time_s", "latency_ms_p50", "latency_ms_p99",
               "latency_ms_max", "jitter_ms_std", "jitter_ms_p99", "deadline_misses",
               "deadline_ticks", "misses_answered_within_period", "misses_unanswered",
               "steps_driver_torque", "command_timeouts")


class _TerminateAsInterrupt:
    """SIGTERM raises KeyboardInterrupt while active, so the nodes are stopped either way."""

    def __enter__(self) -> "_TerminateAsInterrupt":
        self._previous = None
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGTERM, self._raise)
        return self

    @staticmethod
    def _raise(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    def __exit__(self, *exc: object) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGTERM, self._previous)


def run_configuration(spec: GraphSpec, out_dir: Path, *, bar: tqdm[Any] | None = None,
                      after: AfterRun | None = None) -> dict[str, Any]:
    """Run one configuration through the graph; write its results; return metrics + timing.

    Args:
        after: called with the session once the run has finished (nodes still up); what
            it returns is added to the metrics.
    """
    setup = Setup.load(preset=spec.preset, solver=spec.solver)
    with GraphSession(spec, out_dir) as session:
        if bar is not None:
            bar.set_postfix_str("starting nodes")
        session.wait_ready()
        session.start()
        if bar is not None:
            bar.set_postfix_str(f"running (domain {session.domain_id})")

        def progress(done: int, total: int) -> None:
            if bar is not None:
                bar.total = total
                bar.n = done
                bar.refresh()
        session.wait_finished(progress)
        result = session.result()
        summary = session.summary()
        added = after(session) if after is not None else {}
        added["node_cpu_s"] = session.node_cpu_s()
    timing = {k: summary[k] for k in TIMING_KEYS if k in summary}
    if spec.timeline:
        write_timeline_report(out_dir, title=f"{spec.configuration} ({spec.mode}, "
                              f"{'composed' if spec.composed else 'five processes'}): one "
                              "step of the graph")
    return write_run(result, out_dir, extra={
        "preset": setup.controller.preset, "solver": setup.controller.solver.kind,
        "runner": "ros2 graph", "timing_mode": spec.mode, **timing, **added})


def run_v2x_configuration(spec: GraphSpec, out_dir: Path, *,
                          bar: tqdm[Any] | None = None) -> dict[str, Any]:
    """One configuration with its map from a seeded cloud service through the bridge
    (see :mod:`traction_control.graph.v2x`); uploads what the wheels felt at the end."""
    from traction_control.graph import v2x

    with v2x.demo_cloud(spec, out_dir / "cloud") as (v2x_spec, cloud):
        if bar is not None:
            bar.set_postfix_str(f"cloud seeded ({cloud.seeded} observations)")
        metrics = run_configuration(v2x_spec, out_dir, bar=bar,
                                    after=lambda session: v2x.after_run(session, cloud))
    return metrics


def run_graph_demo(out_dir: Path, *, mode: str = "lockstep",
                   configurations: tuple[str, ...] = DEMO_CONFIGURATIONS,
                   scenario: str = "step-mu", preset: str | None = None,
                   show_progress: bool = True, record: bool = True,
                   v2x: bool = False, composed: bool = False,
                   cpu_wakeup_latency_us: int | None = None,
                   sched_fifo_priority: int = 0,
                   timeline: bool = False) -> dict[str, dict[str, Any]]:
    """Run ``configurations`` through the graph; write per-run results, plot and report.

    Args:
        record: record a bag of each run (``DIR/<configuration>/bag``).
        v2x: the friction map from a real cloud service process through the v2x_bridge
            (:mod:`traction_control.graph.v2x`); the report compares with the file map.
        composed: the four stack nodes in one ``traction_stack`` process.
        cpu_wakeup_latency_us: nmpc_controller's ``cpu_wakeup_latency_us`` (None: the
            parameter file's).
        sched_fifo_priority: every node's ``sched_fifo_priority`` (0: the system's
            scheduling).
        timeline: the nodes time their callbacks and publishes; each run gets
            ``timeline.md`` and ``timeline.png``.

    Returns:
        Metrics (with timing) per configuration.
    """
    preset_name = Setup.load(preset=preset).controller.preset
    results: dict[str, dict[str, Any]] = {}
    traces = {}
    with _TerminateAsInterrupt():
        for configuration in configurations:
            spec = with_cpu_wakeup_latency(GraphSpec(
                configuration, mode=mode, scenario=scenario, preset=preset, record=record,
                composed=composed, sched_fifo_priority=sched_fifo_priority,
                timeline=timeline),
                cpu_wakeup_latency_us)
            with tqdm(desc=f"{configuration} ({mode})", unit="step",
                      disable=not show_progress) as bar:
                runner = run_v2x_configuration if v2x else run_configuration
                results[configuration] = runner(spec, out_dir / configuration, bar=bar)
            traces[configuration] = Trace.read_csv(out_dir / configuration / "trace.csv")
    plot_runs(traces, out_dir / "fig3_compare.png",
              f"{scenario} through the ROS 2 graph ({mode}), preset {preset_name}")
    note = (f"Runs made through the ROS 2 node graph: every node its own process, Fast DDS on "
            f"loopback, timing mode `{mode}`"
            + (" (deterministic; tested to give the same trace as `traction sim`, to the bit)."
               if mode == "lockstep" else " (wall-clock rates)."))
    write_step_mu_report(out_dir / "report.md", {preset_name: results}, note=note)
    with open(out_dir / "report.md", "a", encoding="utf-8") as stream:
        stream.write("\n" + "\n".join(timing_section(results, mode)) + "\n")
        if v2x:
            from traction_control.graph.v2x import references, report_section
            files, arbiters = references(results, scenario, preset)
            stream.write("\n" + "\n".join(report_section(results, files, arbiters)) + "\n")
    with open(out_dir / "summary.json", "w", encoding="utf-8") as stream:
        json.dump(results, stream, indent=2, default=lambda v: None)
    return results


def _f(value: Any, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}f}" if isinstance(value, float) else str(value)


def timing_section(results: dict[str, dict[str, Any]], mode: str) -> Iterator[str]:
    """The report's section on the graph's timing (one row per configuration)."""
    yield f"## Timing of the graph ({mode})"
    yield ""
    if mode == "lockstep":
        yield ("Lockstep: the plant publishes `/clock`, then waits for each step's command; "
               "simulated time advances only when the loop has closed. The realtime factor is "
               "simulated time / wall time on this machine; a step's chain is the wall time "
               "from publishing its sample to receiving its command.")
        yield ""
        yield ("| configuration | wall time [s] | realtime factor | a step's chain p50 / p99 / "
               "max [ms] | solve median / max [ms] |")
        yield "|---|---|---|---|---|"
        for name, m in results.items():
            yield (f"| {name} | {_f(m.get('wall_time_s'))} | {_f(m.get('realtime_factor'))} | "
                   f"{_f(m.get('latency_ms_p50'))} / {_f(m.get('latency_ms_p99'))} / "
                   f"{_f(m.get('latency_ms_max'))} | "
                   f"{_f(m.get('solve_ms_median'))} / {_f(m.get('solve_ms_max'))} |")
    else:
        yield ("Realtime: the plant integrates on a wall-clock timer at T_s with the latest "
               "command. Latency: from publishing a sensor sample to receiving the command "
               "computed for it (five hops and the solve). A deadline miss is a tick at which "
               "the command for the previous sample had not arrived.")
        yield ""
        yield ("| configuration | latency p50 / p99 / max [ms] | jitter std / p99 [ms] | "
               "deadline misses | driver-torque steps |")
        yield "|---|---|---|---|---|"
        for name, m in results.items():
            yield (f"| {name} | {_f(m.get('latency_ms_p50'))} / {_f(m.get('latency_ms_p99'))} / "
                   f"{_f(m.get('latency_ms_max'))} | {_f(m.get('jitter_ms_std'))} / "
                   f"{_f(m.get('jitter_ms_p99'))} | {m.get('deadline_misses', '-')} of "
                   f"{m.get('deadline_ticks', '-')} | {m.get('steps_driver_torque', 0)} |")
    yield ""
