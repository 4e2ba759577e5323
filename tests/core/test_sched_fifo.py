"""SCHED_FIFO for every thread of a process: set, refused with the reason, range checked.

Each case runs in a child process, so the test process keeps its own scheduling.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from traction_control.sched_fifo import (SchedFifoError, fifo_permitted, max_priority,
                                         run_process_fifo)

_CHILD = """
import json, os, resource, sys, threading
from traction_control.sched_fifo import SchedFifoError, run_process_fifo, thread_policies
if sys.argv[2] == "drop" and os.geteuid() == 0:  # no capability, no rtprio limit
    resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
    os.setgid(65534)
    os.setuid(65534)
stop = threading.Event()
threads = [threading.Thread(target=stop.wait) for _ in range(3)]
for t in threads:
    t.start()
try:
    result = {"set": run_process_fifo(int(sys.argv[1]))}
except SchedFifoError as exc:
    result = {"refused": str(exc)}
result["policies"] = [[list(k), n] for k, n in thread_policies().items()]
stop.set()
print(json.dumps(result))
"""


def _child(priority: int, mode: str) -> dict:
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(priority), mode],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.mark.skipif(not fifo_permitted(), reason="SCHED_FIFO not permitted here (needs root or "
                    "CAP_SYS_NICE); the refusal is tested below")
def test_every_thread_of_the_process_runs_under_sched_fifo_at_the_priority() -> None:
    result = _child(7, "keep")
    assert result["set"] == 4  # the main thread and three others
    assert result["policies"] == [[[1, 7], 4]]  # (SCHED_FIFO, priority 7) x 4


def test_without_permission_it_is_refused_with_the_reason_and_nothing_changes() -> None:
    if os.geteuid() != 0 and fifo_permitted():
        pytest.skip("this user may set SCHED_FIFO (rtprio limit) and cannot drop it")
    result = _child(10, "drop")
    assert "SCHED_FIFO priority 10 refused: not permitted" in result["refused"]
    assert "CAP_SYS_NICE" in result["refused"]
    assert result["policies"] == [[[0, 0], 4]]  # SCHED_OTHER, as before


@pytest.mark.parametrize("priority", [0, -1, max_priority() + 1, True, 10.0, "10"])
def test_a_priority_out_of_range_is_refused_naming_the_range(priority) -> None:
    expected = rf"expected a whole number in \[1, {max_priority()}\]"
    with pytest.raises(SchedFifoError, match=expected):
        run_process_fifo(priority)


def test_the_permission_check_leaves_the_calling_thread_as_it_was() -> None:
    before = os.sched_getscheduler(0)
    fifo_permitted()
    assert os.sched_getscheduler(0) == before
