"""Real-time scheduling: every thread of this process under SCHED_FIFO (Linux).

A SCHED_FIFO thread that becomes runnable preempts every normal (SCHED_OTHER) thread of
its CPU at once and is placed on an idle CPU at once; a normal thread that wakes waits for
the scheduler's fair-share decision and may be queued behind the thread that woke it.
Control software on a vehicle PC is usually run this way: ros2_control's controller manager
puts its loop under SCHED_FIFO at priority 50 (its ``thread_priority`` parameter). The
kernel keeps 5 % of every second for normal threads (``/proc/sys/kernel/sched_rt_runtime_us``
950000 of ``sched_rt_period_us`` 1000000 by default), so a runaway real-time thread cannot
lock the machine.

Why the stack offers it, measured on this project's 2-core virtual machine (lockstep graph of
five node processes, step-mu, three alternated runs each): 0.80 / 0.85 / 0.94x real time as
the machine comes, 1.13 / 1.28 / 1.28x with every node's threads at SCHED_FIFO 10; with the
controller holding a 0 us CPU wake-up latency limit as well
(:mod:`traction_control.cpu_latency`), 1.83 / 1.84 / 1.78x without SCHED_FIFO and 2.01 /
2.39 / 2.41x with it (bench35, at priority 50: 2.53x against 1.97x).

Every thread is set, not only the executor's: a message reaches a node through Fast DDS's
receive threads first. Threads started later by a SCHED_FIFO thread inherit its policy.
Needs root, CAP_SYS_NICE or an rtprio limit (``ulimit -r``) of at least the priority.
"""

from __future__ import annotations

import collections
import os
import threading
from pathlib import Path

from traction_control.errors import TractionError

TASKS = Path("/proc/self/task")
DEFAULT_PRIORITY = 50  # ros2_control's controller manager default (``thread_priority``)


class SchedFifoError(TractionError):
    """SCHED_FIFO could not be set (priority out of range, no permission)."""


def max_priority() -> int:
    """The highest SCHED_FIFO priority of this system (99 on Linux)."""
    return os.sched_get_priority_max(os.SCHED_FIFO)


def run_process_fifo(priority: int, tasks: Path = TASKS) -> int:
    """Put every thread listed in ``tasks`` (this process's) under SCHED_FIFO at ``priority``.

    Returns:
        How many threads were set.

    Raises:
        SchedFifoError: naming the priority and the expected range, or why it was refused
            (the threads stay as they were).
    """
    top = max_priority()
    if isinstance(priority, bool) or not isinstance(priority, int) or not 1 <= priority <= top:
        raise SchedFifoError(f"SCHED_FIFO priority {priority!r}: expected a whole number in "
                             f"[1, {top}]")
    param = os.sched_param(priority)
    count = 0
    for entry in sorted(tasks.iterdir(), key=lambda p: int(p.name)):
        try:
            os.sched_setscheduler(int(entry.name), os.SCHED_FIFO, param)
        except ProcessLookupError:  # the thread ended meanwhile
            continue
        except PermissionError:
            raise SchedFifoError(f"SCHED_FIFO priority {priority} refused: not permitted "
                                 "(needs root, CAP_SYS_NICE or an rtprio limit, ulimit -r, "
                                 f"of at least {priority})") from None
        count += 1
    return count


def fifo_permitted() -> bool:
    """True when this process may run a thread under SCHED_FIFO (tried on a short-lived
    thread of its own, so no other thread changes)."""
    result: list[bool] = []

    def attempt() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
            result.append(True)
        except PermissionError:
            result.append(False)
    thread = threading.Thread(target=attempt)
    thread.start()
    thread.join()
    return result == [True]


def held_report(priority: int) -> str:
    """How a node reports SCHED_FIFO in force on /diagnostics (``scheduling``)."""
    return f"SCHED_FIFO {priority}"


def thread_policies(pid: int | str = "self") -> collections.Counter[tuple[int, int]]:
    """(policy, real-time priority) of every thread of process ``pid``, counted (from
    /proc/PID/task/TID/stat; policy 0 is SCHED_OTHER, 1 SCHED_FIFO)."""
    counts: collections.Counter[tuple[int, int]] = collections.Counter()
    for stat in Path(f"/proc/{pid}/task").glob("*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # the thread ended meanwhile
            continue
        counts[(int(fields[38]), int(fields[37]))] += 1  # stat fields 41 and 40
    return counts
