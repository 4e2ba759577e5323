"""The ROS graph's part of ``traction bench``: lockstep speed and realtime latency.

* lockstep: the step-mu scenario with the preview controller through the graph;
  simulated seconds per wall second from the plant's run summary; the same with the four
  stack nodes composed in one ``traction_stack`` process;
* realtime: the ``endurance-60s`` scenario (60 s, or ``realtime_s``) at the simulation
  preset (200 Hz) in wall-clock mode; sensor-to-command latency median and p99, jitter and deadline misses;
  the same at the experiment preset (40 Hz, the paper's ECU rate) as ``realtime_experiment``.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import yaml

from traction_control.graph.demo import run_configuration
from traction_control.graph.session import GraphSpec
from traction_control.paths import scenario_file
from traction_control.sim.experiment import Setup


def graph_bench(realtime_s: float = 60.0, configuration: str = "preview") -> dict[str, Any]:
    """Run the graph measurements; returns ``{"closed_loop": {...}, "realtime": {...},
    "realtime_experiment": {...}}``."""
    with tempfile.TemporaryDirectory(prefix="traction-bench-") as tmp:
        lockstep = run_configuration(GraphSpec(configuration, mode="lockstep",
                                               preset="simulation"), Path(tmp) / "lockstep")
        composed = run_configuration(GraphSpec(configuration, mode="lockstep",
                                               preset="simulation", composed=True),
                                     Path(tmp) / "lockstep-composed")
        scenario = Path(tmp) / "endurance.yaml"  # endurance-60s, lasting realtime_s
        data = yaml.safe_load(scenario_file("endurance-60s").read_text(encoding="utf-8"))
        scenario.write_text(yaml.safe_dump({**data, "duration_s": float(realtime_s)}),
                            encoding="utf-8")
        realtime = {preset: _realtime(configuration, preset, str(scenario), realtime_s,
                                      Path(tmp) / preset)
                    for preset in ("simulation", "experiment")}
    return {
        "closed_loop": {"lockstep_realtime_factor": lockstep.get("realtime_factor"),
                        "lockstep_wall_s": lockstep.get("wall_time_s"),
                        "lockstep_composed_realtime_factor": composed.get("realtime_factor")},
        "realtime": realtime["simulation"],
        "realtime_experiment": realtime["experiment"],
    }


def _realtime(configuration: str, preset: str, scenario: str, realtime_s: float,
              out: Path) -> dict[str, Any]:
    """One wall-clock run of ``scenario`` at ``preset``: latency, jitter, misses."""
    run = run_configuration(GraphSpec(configuration, mode="realtime", scenario=scenario,
                                      preset=preset, stall_timeout_s=max(30.0, realtime_s)),
                            out)
    return {"latency_ms": {"median": run.get("latency_ms_p50"), "p99": run.get("latency_ms_p99"),
                           "max": run.get("latency_ms_max")},
            "jitter_ms_std": run.get("jitter_ms_std"),
            "deadline_misses": run.get("deadline_misses"),
            "deadline_ticks": run.get("deadline_ticks"),
            "duration_s": run.get("wall_time_s"),
            "rate_hz": 1.0 / Setup.load(preset=preset).controller.horizon.step_s,
            "peak_slip_fr": run.get("peak_slip_fr")}
