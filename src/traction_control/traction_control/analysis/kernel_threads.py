"""The guest kernel's own threads: which of them use the CPUs, and how much CPU they took.

A kernel thread competes with the nodes for the two CPUs like any thread, and on a kernel
booted with ``preempt=none`` (these machines' kernels are) nothing preempts it while it runs
in the kernel, not even a SCHED_FIFO thread: it gives up its CPU at its next
``cond_resched()``. On these machines DAMON's ``kdamond.0`` (memory access monitoring for
the host's page reclaim, configured under ``/sys/kernel/mm/damon/admin``) wakes every
0.5 s and runs for 1-5 ms: at 200 Hz, a deadline miss whenever the control chain needs its
CPU meanwhile.

CPU time per thread comes from ``/proc/<pid>/schedstat`` (nanoseconds, not clock ticks).
:func:`busiest_kernel_threads` finds the ones that run, :class:`ThreadCpuCounter` sums their
CPU time for :class:`~traction_control.analysis.host_steal.CounterSampler`; :func:`snapshot`
and :func:`ran_since` give what every kernel thread ran over a stretch of time.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

PROC = Path("/proc")
PF_KTHREAD = 0x00200000  # the ``flags`` field of /proc/<pid>/stat marks kernel threads


def kernel_threads(proc: Path = PROC) -> dict[int, str]:
    """PID -> name of every kernel thread (``PF_KTHREAD`` in /proc/<pid>/stat)."""
    found: dict[int, str] = {}
    for entry in proc.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            text = (entry / "stat").read_text(encoding="ascii", errors="replace")
        except OSError:  # ended meanwhile
            continue
        name, _, rest = text.partition(" (")[2].rpartition(") ")
        fields = rest.split()
        if len(fields) > 6 and int(fields[6]) & PF_KTHREAD:  # stat field 9
            found[int(entry.name)] = name
    return found


def _schedstat_s(text: str | bytes) -> float:
    """The run time [s] in a ``schedstat`` (its first field, in ns)."""
    return int(text.split()[0]) * 1e-9


def thread_cpu_s(pid: int, proc: Path = PROC) -> float | None:
    """CPU time thread ``pid`` has run since it started [s] (None: it has ended)."""
    try:
        return _schedstat_s((proc / str(pid) / "schedstat").read_text())
    except (OSError, IndexError, ValueError):
        return None


def snapshot(proc: Path = PROC) -> dict[int, tuple[str, float]]:
    """PID -> (name, CPU time so far [s]) of every kernel thread."""
    found = {}
    for pid, name in kernel_threads(proc).items():
        cpu = thread_cpu_s(pid, proc)
        if cpu is not None:
            found[pid] = (name, cpu)
    return found


def ran_since(before: dict[int, tuple[str, float]], proc: Path = PROC) -> dict[int, float]:
    """PID -> CPU time [s] each kernel thread of ``before`` (a :func:`snapshot`) has run
    since, for those that ran (threads that ended or started meanwhile are left out)."""
    ran = {}
    for pid, (_, start) in before.items():
        now = thread_cpu_s(pid, proc)
        if now is not None and now > start:
            ran[pid] = now - start
    return ran


def busiest_kernel_threads(probe_s: float = 1.0, count: int = 4,
                           proc: Path = PROC) -> dict[int, str]:
    """The (at most ``count``) kernel threads that ran longest during ``probe_s`` of wall
    time from now, longest first; PID -> name."""
    before = snapshot(proc)
    time.sleep(probe_s)
    ran = ran_since(before, proc)
    return {pid: before[pid][0]
            for pid in sorted(ran, key=ran.__getitem__, reverse=True)[:count]}


def cpu_by_name(before: dict[int, tuple[str, float]], ran: dict[int, float],
                count: int = 3) -> dict[str, float]:
    """The ``count`` names that ran longest in ``ran`` (from :func:`ran_since`), with their
    CPU time [ms], longest first; threads of one name (kworkers) summed under their name
    at ``before``."""
    by_name: dict[str, float] = {}
    for pid, seconds in ran.items():
        name = before[pid][0]
        by_name[name] = by_name.get(name, 0.0) + 1e3 * seconds
    return dict(sorted(by_name.items(), key=lambda item: -item[1])[:count])


class ThreadCpuCounter:
    """A reader of the CPU time the threads ``pids`` have run [s], summed: a count that only
    grows (a thread that ends keeps its last value); None when none of them could be
    opened. Each thread's ``schedstat`` stays open between reads: a read then costs about
    2 us here instead of 25 with an open each time, which matters for a sampler running
    every 2 ms beside the graph it watches. :meth:`close` (or leaving a ``with`` block)
    closes the files."""

    def __init__(self, pids: list[int], proc: Path = PROC) -> None:
        self._fds: dict[int, int] = {}
        self._last: dict[int, float] = {}
        for pid in pids:
            try:
                self._fds[pid] = os.open(proc / str(pid) / "schedstat", os.O_RDONLY)
            except OSError:  # ended meanwhile
                continue
            self._last[pid] = 0.0
        self()

    def __call__(self) -> float | None:
        if not self._last:
            return None
        for pid, fd in list(self._fds.items()):
            try:
                self._last[pid] = _schedstat_s(os.pread(fd, 128, 0))
            except (OSError, IndexError, ValueError):  # the thread ended: keep its last
                os.close(self._fds.pop(pid))
        return sum(self._last.values())

    def close(self) -> None:
        """Close every file still open."""
        for fd in self._fds.values():
            os.close(fd)
        self._fds.clear()

    def __enter__(self) -> "ThreadCpuCounter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
