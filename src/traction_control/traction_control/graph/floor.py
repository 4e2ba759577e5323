"""The floor under the lockstep graph's speed: :mod:`traction_control.nodes.floor` run as
five processes on a DDS domain of their own.

The floor has the graph's processes, topics, types, QoS and executor, and no work in its
callbacks; what it costs per step is what rclpy and Fast DDS cost this machine for the
lockstep graph's traffic. The lockstep graph's own figures minus the floor's are what the
nodes' work costs in the graph.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

from traction_control.graph.dds import write_profile
from traction_control.graph.domains import DomainLease
from traction_control.graph.processes import GraphError, ProcessGroup
from traction_control.graph.session import isolated_environment
from traction_control.nodes.floor import ROLES

MODULE = "traction_control.nodes.floor"


def run_floor(out_dir: Path, steps: int = 2000, timeout_s: float = 120.0) -> dict[str, Any]:
    """Run the floor for ``steps`` lockstep steps (the simulation preset's 5 ms each).

    Returns the plant's result (``steps``, ``wall_time_s``, ``realtime_factor``,
    ``latency_ms_p50``/``p99``/``max`` of a step's chain, ``resends``) with ``node_cpu_s``,
    the CPU time each process used over the steps [s]. The processes' logs go to
    ``out_dir/logs``.

    Raises:
        GraphError: a process exited, or the floor did not get ready or finish within
            ``timeout_s``.
    """
    control = out_dir / "control"
    control.mkdir(parents=True, exist_ok=True)
    for path in control.iterdir():
        path.unlink()
    with DomainLease() as lease, ProcessGroup() as group:
        env = isolated_environment(lease.domain_id, write_profile(out_dir))
        for role in ROLES:
            group.start(role, [sys.executable, "-m", MODULE, role, "--ros-args", "-p",
                               f"steps:={steps}", "-p", f"control_dir:={control}"],
                        env, out_dir / "logs" / f"{role}.log")
        deadline = time.monotonic() + timeout_s
        for role in ROLES:
            _wait_for(control / f"ready-{role}", group, deadline,
                      f"to match its endpoints ({role})")
        before = group.cpu_s()
        (control / "go").touch()
        _wait_for(control / "result.json", group, deadline, f"to run {steps} steps")
        after = group.cpu_s()
    result: dict[str, Any] = json.loads((control / "result.json").read_text(encoding="utf-8"))
    result["node_cpu_s"] = {name: after[name] - before[name] for name in ROLES
                            if name in before and name in after}
    return result


def _wait_for(path: Path, group: ProcessGroup, deadline: float, what: str) -> None:
    while not path.exists():
        group.check_alive()
        if time.monotonic() > deadline:
            raise GraphError(f"the lockstep floor took too long {what}: no {path}")
        time.sleep(0.01)
