"""How often this machine takes a CPU away from a thread that wants it: the floor under
the realtime graph's deadline misses that no setting of the graph removes.

One child process per CPU, pinned to it, reads ``CLOCK_MONOTONIC`` in a busy loop and notes
every gap between two reads longer than :data:`GAP_MS` (a read takes well under a
microsecond here). A gap is time the loop did not run although it never slept: on a
virtual machine mostly the host running something else on that virtual CPU (steal time,
which Linux shows only in 10 ms ticks), besides interrupts and any other task the kernel ran
there. A chain hop that falls into a gap longer than what the chain leaves of the period
(5 ms at 200 Hz) misses its deadline however fast the graph is.

It keeps both CPUs busy for the whole run, so nothing else should run meanwhile
(``traction bench`` runs it after the graph). ``python -m traction_control.analysis.cpu_gaps
--help`` runs it alone.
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

from traction_control.analysis.host_steal import host_steal_s
from traction_control.analysis.kernel_threads import cpu_by_name, ran_since, snapshot
from traction_control.argtypes import positive_float

GAP_MS = 0.5
"""Shorter interruptions (timer interrupts, page faults) are not counted [ms]."""
THRESHOLDS_MS = (1.0, 2.5, 5.0)
"""Gaps longer than each are counted: 2.5 ms is half, 5 ms one period at 200 Hz [ms]."""


def measure(duration_s: float) -> dict[str, Any]:
    """Busy-read the monotonic clock in this thread for ``duration_s`` [s]; the gaps longer
    than :data:`GAP_MS` [ms]."""
    clock = time.monotonic_ns
    limit = int(GAP_MS * 1e6)
    gaps: list[int] = []
    start = last = clock()
    end = start + int(duration_s * 1e9)
    while last < end:
        now = clock()
        if now - last > limit:
            gaps.append(now - last)
        last = now
    return summary(np.array(gaps, dtype=float) * 1e-6, (last - start) * 1e-9)


def summary(gaps_ms: np.ndarray, duration_s: float) -> dict[str, Any]:
    """Counts over :data:`THRESHOLDS_MS`, the total and the longest of ``gaps_ms``."""
    out: dict[str, Any] = {"duration_s": duration_s, "gaps": int(gaps_ms.size),
                           "total_ms": float(gaps_ms.sum()),
                           "max_ms": float(gaps_ms.max()) if gaps_ms.size else 0.0}
    for threshold in THRESHOLDS_MS:
        out[f"over_{threshold:g}ms"] = int(np.sum(gaps_ms > threshold))
    return out


def measure_in_children(duration_s: float) -> dict[str, Any]:
    """:func:`measure` in one child process per usable CPU, pinned to it, all at once:
    ``{"cpus": {cpu: summary}, "over_<t>ms": sum over the CPUs, ...}``, with
    ``host_steal_ms``, the steal Linux accounted meanwhile (None where it cannot be read),
    and ``kernel_threads_ms``, the CPU time the guest kernel's threads ran meanwhile (time
    the loops lost inside the guest), with the three that ran longest
    (``kernel_threads_top_ms``)."""
    cpus = sorted(os.sched_getaffinity(0))
    steal_before = host_steal_s()
    kthreads = snapshot()
    children = {cpu: subprocess.Popen(
        [sys.executable, "-m", "traction_control.analysis.cpu_gaps", "--duration-s",
         repr(duration_s), "--cpu", str(cpu)], stdout=subprocess.PIPE, text=True)
        for cpu in cpus}
    per_cpu = {}
    for cpu, child in children.items():
        stdout, _ = child.communicate(timeout=duration_s + 60.0)
        if child.returncode:
            raise RuntimeError(f"cpu_gaps on CPU {cpu} exited with {child.returncode}")
        per_cpu[str(cpu)] = json.loads(stdout)
    steal_after = host_steal_s()
    ran = ran_since(kthreads)
    out: dict[str, Any] = {"duration_s": duration_s, "gap_ms": GAP_MS, "cpus": per_cpu,
                           "host_steal_ms": None if steal_before is None or steal_after is None
                           else (steal_after - steal_before) * 1e3,
                           "kernel_threads_ms": 1e3 * sum(ran.values()),
                           "kernel_threads_top_ms": cpu_by_name(kthreads, ran)}
    for key in ("gaps", "total_ms", *(f"over_{t:g}ms" for t in THRESHOLDS_MS)):
        out[key] = sum(entry[key] for entry in per_cpu.values())
    out["max_ms"] = max(entry["max_ms"] for entry in per_cpu.values())
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Print :func:`measure`'s result as JSON (on one CPU with ``--cpu``)."""
    parser = argparse.ArgumentParser(
        prog="python -m traction_control.analysis.cpu_gaps",
        description="Gaps in a busy loop's clock reads: how long and how often this machine "
                    "took the CPU away, as JSON.")
    parser.add_argument("--duration-s", type=positive_float, default=10.0)
    parser.add_argument("--cpu", type=int, default=None,
                        help="pin the loop to this CPU (default: run on every usable CPU "
                             "at once, one child process each)")
    args = parser.parse_args(argv)
    if args.cpu is None:
        print(json.dumps(measure_in_children(args.duration_s)))
        return 0
    if args.cpu not in os.sched_getaffinity(0):
        parser.error(f"--cpu {args.cpu}: not a usable CPU (usable: "
                     f"{sorted(os.sched_getaffinity(0))})")
    os.sched_setaffinity(0, {args.cpu})
    print(json.dumps(measure(args.duration_s)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
