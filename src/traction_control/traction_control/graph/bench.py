"""The ROS graph's part of ``traction bench``: lockstep speed and realtime latency.

* floor: the lockstep graph's processes, topics, types and QoS with callbacks that only
  forward (:mod:`traction_control.graph.floor`), 2000 steps, :data:`LOCKSTEP_RUNS` runs, as
  ``lockstep_floor_*``: what rclpy and Fast DDS alone cost the lockstep graph here;
* lockstep: the step-mu scenario with the preview controller through the graph;
  simulated seconds per wall second from the plant's run summary, the median of
  :data:`LOCKSTEP_RUNS` runs (each run's in ``*_realtime_factors``: the graph's speed varies
  from run to run on these machines far more than the solver's), and the time a step's
  chain takes, from its sample going out to its command (``*_step_latency_ms``: the runs'
  median of medians and of p99s, and the largest); the same with the four stack nodes
  composed in one ``traction_stack`` process;
* realtime: the ``endurance-60s`` scenario (60 s, or ``realtime_s``) at the simulation
  preset (200 Hz) in wall-clock mode; sensor-to-command latency median and p99, jitter and
  deadline misses;
  the same at the experiment preset (40 Hz, the paper's ECU rate) as ``realtime_experiment``;
* low latency: the lockstep runs and the 200 Hz realtime run (five processes and composed)
  again with nmpc_controller holding a CPU wake-up latency limit of 0 us
  (``cpu_wakeup_latency_us``, :mod:`traction_control.cpu_latency`), as ``*_low_latency``;
  where the request was refused, the entry says why instead of giving figures;
* real-time settings: the same runs with every node's threads under SCHED_FIFO at
  priority 50 as well (``sched_fifo_priority``, :mod:`traction_control.sched_fifo`), as
  ``*_rt``; and under SCHED_FIFO 50 without the limit (the lockstep runs and the 200 Hz run
  of five processes), as ``*_fifo``: the one of the two settings that burns no CPU.

Each lockstep entry also says how much CPU a step costs (``*_cpu_ms_per_step``: per node
process, all its threads, and in all, the runs' medians, from /proc in 10 ms ticks) and
``*_cpus_busy``, that CPU time over the wall time: how many CPUs the graph kept busy.

``wakeup`` is what a sleep costs the next message here (:func:`wakeup_cost`);
``timer_floor`` how late a bare 200 Hz loop under the same real-time settings wakes up over
``realtime_s`` (:mod:`traction_control.analysis.timer_floor`), ``timer_floor_plain`` the
same loop as the machine comes (normal priority, no limit: the goal's conditions), and
``cpu_gaps`` how often and how long the machine took a CPU away from a busy loop on each
CPU over ``realtime_s`` (:mod:`traction_control.analysis.cpu_gaps`): the floors under the
realtime runs' misses.

Each realtime entry has ``host_steal_ms``: the CPU time the hypervisor took from this
virtual machine during the run (from /proc/stat), which no setting of the graph avoids;
and ``misses_near_host_steal``: the deadline misses with steal accounted within 20 ms of
their tick, with ``on_time_near_host_steal_share``, the same for the on-time ticks; and the
same for the guest kernel's busiest threads (``misses_near_kernel_threads``, with
``kernel_threads_cpu_ms``, :mod:`traction_control.analysis.kernel_threads`), which on a
kernel without preemption hold their CPU until they yield.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import rclpy
import yaml
from rclpy.context import Context
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Header

from traction_control.analysis.cpu_gaps import measure_in_children as cpu_gaps
from traction_control.analysis.host_steal import CounterSampler, host_steal_s, increase_near
from traction_control.analysis.kernel_threads import (ThreadCpuCounter, busiest_kernel_threads,
                                                      cpu_by_name)
from traction_control.analysis.timer_floor import measure_in_child
from traction_control.analysis.timing_csv import read_timing
from traction_control.cpu_latency import (LOW_LATENCY_US, CpuLatencyError, CpuLatencyRequest,
                                          held_report, system_limit_us)
from traction_control.graph.demo import run_configuration
from traction_control.graph.domains import DomainLease
from traction_control.graph.floor import run_floor
from traction_control.graph.session import (GraphSpec, isolated_environment, join_environment,
                                            restore_environment, with_cpu_wakeup_latency)
from traction_control.errors import TractionError
from traction_control.paths import scenario_file
from traction_control.sched_fifo import DEFAULT_PRIORITY
from traction_control.sched_fifo import held_report as fifo_report
from traction_control.sim.experiment import Setup


LOCKSTEP_RUNS = 3
RUNS = (  # key in the result: timing mode, preset, composed stack, wake-up latency limit [us],
    # SCHED_FIFO priority of every node (0: the system's scheduling)
    ("lockstep", "lockstep", "simulation", False, None, 0),
    ("lockstep_composed", "lockstep", "simulation", True, None, 0),
    ("realtime", "realtime", "simulation", False, None, 0),
    ("realtime_experiment", "realtime", "experiment", False, None, 0),
    ("lockstep_low_latency", "lockstep", "simulation", False, LOW_LATENCY_US, 0),
    ("lockstep_composed_low_latency", "lockstep", "simulation", True, LOW_LATENCY_US, 0),
    ("realtime_low_latency", "realtime", "simulation", False, LOW_LATENCY_US, 0),
    ("realtime_composed_low_latency", "realtime", "simulation", True, LOW_LATENCY_US, 0),
    ("lockstep_rt", "lockstep", "simulation", False, LOW_LATENCY_US, DEFAULT_PRIORITY),
    ("lockstep_composed_rt", "lockstep", "simulation", True, LOW_LATENCY_US, DEFAULT_PRIORITY),
    ("realtime_rt", "realtime", "simulation", False, LOW_LATENCY_US, DEFAULT_PRIORITY),
    ("realtime_composed_rt", "realtime", "simulation", True, LOW_LATENCY_US, DEFAULT_PRIORITY),
    ("lockstep_fifo", "lockstep", "simulation", False, None, DEFAULT_PRIORITY),
    ("lockstep_composed_fifo", "lockstep", "simulation", True, None, DEFAULT_PRIORITY),
    ("realtime_fifo", "realtime", "simulation", False, None, DEFAULT_PRIORITY),
)

LOCKSTEP_FIELDS = ("realtime_factor", "realtime_factors", "step_latency_ms", "cpu_ms_per_step",
                   "cpus_busy")
"""What each lockstep entry gives ``closed_loop``, as ``<key>_<field>``."""


def graph_bench(realtime_s: float = 60.0, configuration: str = "preview",
                work_dir: Path | None = None) -> dict[str, Any]:
    """Run the graph measurements; returns ``{"closed_loop": {...}, "realtime": {...},
    "realtime_experiment": {...}, "realtime_low_latency": {...},
    "realtime_composed_low_latency": {...}}``. Each run's output (metrics, trace, timing,
    diagnostics, node logs) stays in ``work_dir/<key>`` when given, else in a temporary
    directory that is removed."""
    runs: dict[str, dict[str, Any]] = {}
    try:  # the setting the runs without a request of their own get
        system_latency: int | None = system_limit_us()
    except CpuLatencyError:
        system_latency = None
    with contextlib.ExitStack() as stack:
        if work_dir is None:
            tmp = stack.enter_context(tempfile.TemporaryDirectory(prefix="traction-bench-"))
        else:
            work_dir.mkdir(parents=True, exist_ok=True)
            tmp = str(work_dir)
        scenario = Path(tmp) / "endurance.yaml"  # endurance-60s, lasting realtime_s
        data = yaml.safe_load(scenario_file("endurance-60s").read_text(encoding="utf-8"))
        scenario.write_text(yaml.safe_dump({**data, "duration_s": float(realtime_s)}),
                            encoding="utf-8")
        floor_dir = Path(tmp) / "lockstep_floor"
        runs["lockstep_floor"] = median_run([run_floor(floor_dir / f"run{i + 1}")
                                             for i in range(LOCKSTEP_RUNS)])
        for key, mode, preset, composed, latency, priority in RUNS:
            spec = GraphSpec(configuration, mode=mode, preset=preset, composed=composed,
                             sched_fifo_priority=priority)
            if mode == "realtime":
                spec = dataclasses.replace(spec, scenario=str(scenario),
                                           stall_timeout_s=max(30.0, realtime_s))
            if mode == "lockstep":
                runs[key] = _lockstep(spec, Path(tmp) / key, latency)
            else:
                runs[key] = _run(spec, Path(tmp) / key, latency)
    closed_loop: dict[str, Any] = {"lockstep_wall_s": runs["lockstep"].get("wall_time_s")}
    out: dict[str, Any] = {"closed_loop": closed_loop,
                           "cpu_wakeup_latency_system_us": system_latency,
                           "wakeup": wakeup_cost(),
                           "timer_floor": measure_in_child(realtime_s),
                           "timer_floor_plain": measure_in_child(realtime_s, priority=0,
                                                                 latency_us=None),
                           "cpu_gaps": cpu_gaps(realtime_s)}
    for key in ("lockstep_floor", *(k for k, mode, *_ in RUNS if mode == "lockstep")):
        for field in LOCKSTEP_FIELDS:
            closed_loop[f"{key}_{field}"] = runs[key].get(field)
        if "refused" in runs[key]:
            closed_loop[f"{key}_refused"] = runs[key]["refused"]
    for key, mode, preset, *_ in RUNS:
        if mode == "realtime":
            out[key] = _realtime(runs[key], preset)
    return out


def _run(spec: GraphSpec, out: Path, latency_us: int | None) -> dict[str, Any]:
    """One graph run; with ``latency_us``, nmpc_controller holds that wake-up latency limit
    (the summary gets ``refused`` with the reason when the request failed). A realtime
    run's misses are compared with the host's steal time and the kernel threads' CPU time
    around them (:func:`interference_at_misses`)."""
    spec = with_cpu_wakeup_latency(spec, latency_us)
    steal_before = host_steal_s()
    # realtime runs only: a lockstep run has no ticks to match with
    sampler, kthreads = None, {}
    with contextlib.ExitStack() as stack:
        if spec.mode == "realtime":
            kthreads = busiest_kernel_threads()
            sampler = CounterSampler({"steal": host_steal_s, **{
                f"{KTHREAD}{pid}": stack.enter_context(ThreadCpuCounter([pid]))
                for pid in kthreads}})
            stack.enter_context(sampler)  # left first: the counters close after it
        run = dict(run_configuration(spec, out))
    steal_after = host_steal_s()
    if steal_before is not None and steal_after is not None:
        run["host_steal_s"] = steal_after - steal_before
    if sampler is not None:
        run.update(interference_at_misses(sampler, kthreads, out))
    if latency_us is not None or spec.sched_fifo_priority:
        with open(out / "diagnostics.json", encoding="utf-8") as stream:
            controller = json.load(stream).get("nmpc_controller", {})
        for key, asked in (("cpu_wakeup_latency", latency_us is not None
                            and held_report(latency_us)),
                           ("scheduling", spec.sched_fifo_priority
                            and fifo_report(spec.sched_fifo_priority))):
            if asked and controller.get(key) != asked:
                return {"refused": controller.get(key) or "no report from nmpc_controller"}
    return run


STEAL_WINDOW_S = 0.02  # [s] either side of a tick: two of /proc/stat's 10 ms ticks
KERNEL_WINDOW_S = (0.002, 0.005)  # [s] before a tick (one sample) and after it (a period)
KERNEL_BUSY_S = 0.0005  # [s] the kernel threads' CPU time in that window that counts
KTHREAD = "kthread "  # the sampler's counter of kernel thread <pid>


def interference_at_misses(sampler: CounterSampler, kthreads: dict[int, str],
                           out: Path) -> dict[str, Any]:
    """A realtime run's deadline misses against what else took the CPUs, each with the
    share of the on-time ticks that had the same (the base rate to compare with):

    * ``misses_near_host_steal``, ``on_time_near_host_steal_share``: host steal accounted
      within :data:`STEAL_WINDOW_S` of the tick (the count ``steal``);
    * ``misses_near_kernel_threads``, ``on_time_near_kernel_threads_share``: the kernel
      threads ``kthreads`` (PID -> name; counts ``kthread <pid>``) ran for more than
      :data:`KERNEL_BUSY_S` from 2 ms before the tick to 5 ms after it, in all; and
      ``kernel_threads_cpu_ms``: each one's CPU time over the run, by name.

    Empty when the run left no timing or nothing was sampled."""
    try:
        with open(out / "run.json", encoding="utf-8") as stream:
            first = float(json.load(stream)["first_sample_monotonic_s"])
        timing = read_timing(out / "timing.csv")
    except (OSError, KeyError, ValueError, TractionError):
        return {}
    if not timing["tick_s"].size or not sampler.times_s or not np.isfinite(first):
        return {}
    ticks = first + timing["tick_s"]
    missed = ~timing["on_time"]
    times = np.asarray(sampler.times_s)
    during = (times >= ticks[0]) & (times <= ticks[-1])
    per_thread = {pid: c for pid in kthreads  # not one that could not be read
                  if (c := np.asarray(sampler.counts.get(f"{KTHREAD}{pid}", []))).size
                  == times.size and np.all(np.isfinite(c))}
    result: dict[str, Any] = {}
    if per_thread and np.any(during):
        start = {pid: (kthreads[pid], float(c[during][0])) for pid, c in per_thread.items()}
        ran = {pid: float(c[during][-1]) - start[pid][1] for pid, c in per_thread.items()}
        result["kernel_threads_cpu_ms"] = cpu_by_name(start, ran, count=len(ran))
    sources = [("host_steal", np.asarray(sampler.counts.get("steal", [])),
                (STEAL_WINDOW_S, STEAL_WINDOW_S), 0.0)]
    if per_thread:
        sources.append(("kernel_threads", np.sum(list(per_thread.values()), axis=0),
                        KERNEL_WINDOW_S, KERNEL_BUSY_S))
    for key, counts, window, least in sources:
        if counts.size != times.size or not np.any(np.isfinite(counts)):
            continue
        near = np.nan_to_num(increase_near(times, counts, ticks, *window)) > least
        result[f"misses_near_{key}"] = int(np.count_nonzero(near & missed))
        result[f"on_time_near_{key}_share"] = (float(np.mean(near[~missed]))
                                               if np.any(~missed) else None)
    return result


def _lockstep(spec: GraphSpec, out: Path, latency_us: int | None) -> dict[str, Any]:
    """:data:`LOCKSTEP_RUNS` lockstep runs: the first run's summary with the median
    realtime factor and wall time, and every run's factor (or the first refusal)."""
    runs = [_run(spec, out / f"run{i + 1}", latency_us) for i in range(LOCKSTEP_RUNS)]
    refused = next((r for r in runs if "refused" in r), None)
    if refused is not None:
        return refused
    return median_run(runs)


def median_run(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Lockstep runs in one entry: the first run's summary with the median realtime factor
    and wall time, every run's factor, the medians of the chain's latencies and the CPU a
    step costs (:func:`cpu_per_step`)."""
    if any(r.get("realtime_factor") is None for r in runs):
        return runs[0]
    factors = [float(r["realtime_factor"]) for r in runs]
    out = {**runs[0], "realtime_factor": float(np.median(factors)),
           "realtime_factors": factors,
           "wall_time_s": float(np.median([r["wall_time_s"] for r in runs]))}
    if all(r.get("latency_ms_p50") is not None for r in runs):
        out["step_latency_ms"] = {
            "median": float(np.median([r["latency_ms_p50"] for r in runs])),
            "p99": float(np.median([r["latency_ms_p99"] for r in runs])),
            "max": float(max(r["latency_ms_max"] for r in runs))}
    out.update(cpu_per_step(runs))
    return out


def cpu_per_step(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The CPU a lockstep step costs, from runs' ``node_cpu_s`` and ``steps``: per node and
    in all (``total``), the runs' medians [ms] (``cpu_ms_per_step``), and that total over the
    wall time of a step (``cpus_busy``); empty when a run has no figures."""
    per_run = []
    for r in runs:
        cpu, steps, wall = r.get("node_cpu_s"), r.get("steps"), r.get("wall_time_s")
        if not cpu or not steps or not wall:
            return {}
        ms = {name: 1e3 * used / steps for name, used in cpu.items()}
        ms["total"] = sum(ms.values())
        per_run.append((ms, ms["total"] / (1e3 * wall / steps)))
    names = per_run[0][0].keys()
    return {"cpu_ms_per_step": {n: float(np.median([ms[n] for ms, _ in per_run])) for n in names},
            "cpus_busy": float(np.median([busy for _, busy in per_run]))}


def _realtime(run: dict[str, Any], preset: str) -> dict[str, Any]:
    """Latency, jitter and misses of one wall-clock run at ``preset``."""
    if "refused" in run:
        return {"refused": run["refused"]}
    return {"latency_ms": {"median": run.get("latency_ms_p50"), "p99": run.get("latency_ms_p99"),
                           "max": run.get("latency_ms_max")},
            "jitter_ms_std": run.get("jitter_ms_std"),
            "deadline_misses": run.get("deadline_misses"),
            "deadline_ticks": run.get("deadline_ticks"),
            "misses_answered_within_period": run.get("misses_answered_within_period"),
            "misses_unanswered": run.get("misses_unanswered"),
            "misses_near_host_steal": run.get("misses_near_host_steal"),
            "on_time_near_host_steal_share": run.get("on_time_near_host_steal_share"),
            "misses_near_kernel_threads": run.get("misses_near_kernel_threads"),
            "on_time_near_kernel_threads_share": run.get("on_time_near_kernel_threads_share"),
            "kernel_threads_cpu_ms": run.get("kernel_threads_cpu_ms"),
            "duration_s": run.get("wall_time_s"),
            "rate_hz": 1.0 / Setup.load(preset=preset).controller.horizon.step_s,
            "peak_slip_fr": run.get("peak_slip_fr"),
            "host_steal_ms": None if run.get("host_steal_s") is None
            else 1e3 * run["host_steal_s"]}


def wakeup_cost(samples: int = 2000, pause_s: float = 1e-3) -> dict[str, Any]:
    """Median wall time of one rclpy publish of an empty std_msgs/Header (no subscriber) [us],
    each after a pause of ``pause_s``: busy-waiting (``busy_us``), sleeping (``sleep_us``),
    and sleeping while a ``LOW_LATENCY_US`` wake-up latency limit is held
    (``sleep_low_latency_us``; None with ``refused`` when it cannot be held). Every node
    sleeps between its messages, so ``sleep_us`` is what each message pays on this machine."""
    lease = DomainLease()
    domain_id = lease.domain_id
    saved = join_environment(isolated_environment(domain_id))  # loopback discovery only
    context = Context()
    rclpy.init(context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    out: dict[str, Any] = {"pause_ms": pause_s * 1e3, "samples": samples}
    try:
        node = Node("wakeup_cost", context=context)
        publisher = node.create_publisher(Header, "wakeup_cost", 10)
        message = Header()

        def median_us(pause: Callable[[], None]) -> float:
            times = []
            for _ in range(samples):
                start = time.perf_counter()
                publisher.publish(message)
                times.append(time.perf_counter() - start)
                pause()
            return float(np.median(times) * 1e6)

        def busy() -> None:
            end = time.perf_counter() + pause_s
            while time.perf_counter() < end:
                pass

        out["busy_us"] = median_us(busy)
        out["sleep_us"] = median_us(lambda: time.sleep(pause_s))
        try:
            with CpuLatencyRequest(LOW_LATENCY_US):
                out["sleep_low_latency_us"] = median_us(lambda: time.sleep(pause_s))
        except CpuLatencyError as exc:
            out.update(sleep_low_latency_us=None, refused=str(exc))
        node.destroy_node()
    finally:
        context.try_shutdown()
        restore_environment(saved)
        lease.release()
    return out
