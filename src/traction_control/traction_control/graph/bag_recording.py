"""A run's bag: the recorder node started with the graph, matched before the plant starts,
and given time to receive the last step before it is stopped (``GraphSpec.record``).

The recorder takes the run's parameter files (so ``use_sim_time`` follows the timing mode,
and in lockstep the bag is stamped in sim time) and a file of its own naming the bag
(``<out_dir>/bag``) and the run (scenario, configuration, preset, solver, mode), which it
stores in the bag's custom_data.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import Any, Callable

import yaml

from traction_control.control.settings import load_controller_settings
from traction_control.graph.monitor import GraphMonitor
from traction_control.graph.processes import GraphError, ProcessGroup, node_command
from traction_control.nodes import topics
from traction_control.nodes.recorder import RUN_INFO_KEY, expected_publishers, unmatched

RECORDER = "recorder"
BAG_DIR = "bag"
QUIET_S = 0.6  # [s] no new message for this long after the last step: all is recorded


def run_info(spec: Any) -> dict[str, Any]:
    """What the bag says about the run (``spec`` is a GraphSpec): preset and solver as
    controller.yaml resolves them, as the run's metrics.json names them."""
    settings = load_controller_settings(preset=spec.preset, solver=spec.solver)
    return {"scenario": spec.scenario, "configuration": spec.configuration, "mode": spec.mode,
            "preset": settings.preset, "solver": settings.solver.kind,
            "step_s": settings.horizon.step_s,
            "overrides": {k: dict(v) for k, v in spec.overrides.items()}}


def start_recorder(processes: ProcessGroup, spec: Any, out_dir: Path, env: dict[str, str],
                   params_files: list[Path]) -> Path:
    """Start the recorder of the run; returns the bag's path (an old bag there is replaced)."""
    bag = out_dir / BAG_DIR
    if bag.exists():
        shutil.rmtree(bag)
    own = out_dir / "recorder.yaml"
    own.write_text(yaml.safe_dump({RECORDER: {"ros__parameters": {
        "bag_path": str(bag.resolve()),
        "run_info": json.dumps(run_info(spec), sort_keys=True)}}}), encoding="utf-8")
    command = node_command(RECORDER, f"traction_control.nodes.{RECORDER}") + ["--ros-args"]
    for path in [*params_files, own]:
        command += ["--params-file", str(path)]
    processes.start(RECORDER, command, env, out_dir / "logs" / f"{RECORDER}.log")
    return bag


def wait_recorder_ready(monitor: GraphMonitor, timeout_s: float,
                        alive: Callable[[], None]) -> None:
    """Wait until the recorder is subscribed to every published topic of the graph.

    Raises:
        GraphError: not within ``timeout_s``, naming the topics still unmatched.
    """
    expected = expected_publishers()
    deadline = time.monotonic() + timeout_s
    while True:
        values = monitor.status.get(RECORDER)
        missing = ["no status"] if values is None else unmatched(values, expected)
        if not missing:
            return
        alive()
        if time.monotonic() > deadline:
            raise GraphError(f"recorder not subscribed after {timeout_s:.0f} s: "
                             + "; ".join(missing))
        monitor.spin_for(0.1)


def _received(values: dict[str, str]) -> int:
    """Messages received on every topic but /diagnostics (which never goes quiet)."""
    return sum(int(v) for k, v in values.items()
               if k.startswith("received ") and k != f"received {topics.DIAGNOSTICS}")


def wait_recorded(monitor: GraphMonitor, steps: int, timeout_s: float = 20.0) -> None:
    """After the plant finished: wait until the recorder has every step's ground truth and
    has received nothing new (but diagnostics) for ``QUIET_S``.

    Raises:
        GraphError: the recorder falls behind for longer than ``timeout_s``.
    """
    key = f"received {topics.GROUND_TRUTH}"
    deadline = time.monotonic() + timeout_s
    last, since = -1, time.monotonic()
    while True:
        values = monitor.status.get(RECORDER, {})
        total = _received(values)
        if total != last:
            last, since = total, time.monotonic()
        elif int(values.get(key, "0")) >= steps and time.monotonic() - since >= QUIET_S:
            return
        if time.monotonic() > deadline:
            raise GraphError(f"recorder still receiving {timeout_s:.0f} s after the run: "
                             f"{values.get(key, '0')}/{steps} steps of {topics.GROUND_TRUTH}")
        monitor.spin_for(0.1)


__all__ = ["BAG_DIR", "RUN_INFO_KEY", "run_info", "start_recorder", "wait_recorded",
           "wait_recorder_ready"]
