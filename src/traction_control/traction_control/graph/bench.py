"""The ROS graph's part of ``traction bench``: lockstep speed and realtime latency.

* lockstep: the step-mu scenario with the preview controller through the graph;
  simulated seconds per wall second from the plant's run summary;
* realtime: the 60 s ``endurance-60s`` scenario at the simulation preset (200 Hz) in
  wall-clock mode; sensor-to-command latency median and p99, jitter and deadline misses.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from traction_control.graph.demo import run_configuration
from traction_control.graph.session import GraphSpec


def graph_bench(realtime_s: float = 60.0, configuration: str = "preview") -> dict[str, Any]:
    """Run both graph measurements; returns ``{"closed_loop": {...}, "realtime": {...}}``."""
    with tempfile.TemporaryDirectory(prefix="traction-bench-") as tmp:
        lockstep = run_configuration(GraphSpec(configuration, mode="lockstep",
                                               preset="simulation"), Path(tmp) / "lockstep")
        realtime = run_configuration(GraphSpec(configuration, mode="realtime",
                                               scenario="endurance-60s", preset="simulation",
                                               stall_timeout_s=max(30.0, realtime_s)),
                                     Path(tmp) / "realtime")
    return {
        "closed_loop": {"lockstep_realtime_factor": lockstep.get("realtime_factor"),
                        "lockstep_wall_s": lockstep.get("wall_time_s")},
        "realtime": {"latency_ms": {"median": realtime.get("latency_ms_p50"),
                                    "p99": realtime.get("latency_ms_p99"),
                                    "max": realtime.get("latency_ms_max")},
                     "jitter_ms_std": realtime.get("jitter_ms_std"),
                     "deadline_misses": realtime.get("deadline_misses"),
                     "deadline_ticks": realtime.get("deadline_ticks"),
                     "duration_s": realtime.get("wall_time_s"),
                     "rate_hz": 200.0,
                     "peak_slip_fr": realtime.get("peak_slip_fr")},
    }
