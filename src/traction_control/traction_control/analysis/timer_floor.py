"""How late a bare periodic loop wakes up on this machine: the floor under the realtime graph.

A loop that sleeps to absolute deadlines one period apart (as a cyclictest thread, or
ros2_control's control loop) and does nothing else, under SCHED_FIFO with a 0 us CPU
wake-up latency limit held: what is left of its lateness is the machine's (on a virtual
machine, mostly the host's), not any node's. A realtime tick that comes late by more than
what the graph's chain leaves of the period makes a deadline miss however fast the graph
is; ``over_half_period`` counts the wake-ups later than half a period.

Run in a child process (:func:`measure_in_child`), so the caller keeps its scheduling;
``python -m traction_control.analysis.timer_floor --help`` runs it alone.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from typing import Any, Sequence

import numpy as np

from traction_control.argtypes import int_between, positive_float
from traction_control.cpu_latency import CpuLatencyError, CpuLatencyRequest
from traction_control.sched_fifo import DEFAULT_PRIORITY


def measure(duration_s: float, period_s: float, priority: int = 0,
            latency_us: int | None = None) -> dict[str, Any]:
    """Sleep to ``period_s`` deadlines for ``duration_s`` in this thread, under SCHED_FIFO
    ``priority`` (0: as it is) with a ``latency_us`` wake-up limit held (None: none), and
    return the wake-ups' lateness [ms]; a setting that was refused is named in ``refused``
    and the loop runs without it."""
    refused = []
    if priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))  # this thread
        except PermissionError:
            refused.append(f"SCHED_FIFO {priority}: not permitted")
            priority = 0
    request = None
    if latency_us is not None:
        try:
            request = CpuLatencyRequest(latency_us)
        except CpuLatencyError as exc:
            refused.append(str(exc))
    late = []
    try:
        start = time.monotonic()
        for i in range(1, round(duration_s / period_s) + 1):
            deadline = start + i * period_s
            while (left := deadline - time.monotonic()) > 0:
                time.sleep(left)
            late.append(time.monotonic() - deadline)
    finally:
        if request is not None:
            request.close()
    ms = np.array(late) * 1e3
    return {"period_ms": period_s * 1e3, "duration_s": duration_s, "wakeups": int(ms.size),
            "late_ms": {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)),
                        "max": float(ms.max())},
            "over_1ms": int(np.sum(ms > 1.0)),
            "over_half_period": int(np.sum(ms > 0.5 * period_s * 1e3)),
            "sched_fifo_priority": priority or None,
            "cpu_wakeup_latency_us": None if request is None else latency_us,
            "refused": refused}


def measure_in_child(duration_s: float, period_s: float = 0.005,
                     priority: int = DEFAULT_PRIORITY, latency_us: int | None = 0
                     ) -> dict[str, Any]:
    """:func:`measure` in a child process (the caller's scheduling stays as it is)."""
    command = [sys.executable, "-m", "traction_control.analysis.timer_floor",
               "--duration-s", repr(duration_s), "--period-s", repr(period_s),
               "--priority", str(priority)]
    if latency_us is not None:
        command += ["--cpu-wakeup-latency-us", str(latency_us)]
    proc = subprocess.run(command, capture_output=True, text=True, check=True,
                          timeout=duration_s + 60.0)
    return json.loads(proc.stdout)


def main(argv: Sequence[str] | None = None) -> int:
    """Print :func:`measure`'s result as JSON."""
    parser = argparse.ArgumentParser(
        prog="python -m traction_control.analysis.timer_floor",
        description="Wake-up lateness of a bare periodic loop (cyclictest-like), as JSON.")
    parser.add_argument("--duration-s", type=positive_float, default=10.0)
    parser.add_argument("--period-s", type=positive_float, default=0.005)
    parser.add_argument("--priority", type=int_between(0, 99), default=DEFAULT_PRIORITY,
                        help="SCHED_FIFO priority of the loop (0: the system's scheduling)")
    parser.add_argument("--cpu-wakeup-latency-us", type=int_between(0, 1_000_000),
                        default=None, help="hold this wake-up latency limit (default: none)")
    args = parser.parse_args(argv)
    print(json.dumps(measure(args.duration_s, args.period_s, args.priority,
                             args.cpu_wakeup_latency_us)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
