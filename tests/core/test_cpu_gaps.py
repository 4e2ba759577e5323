"""The machine's CPU gaps: a busy loop per CPU notes when it did not run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np

from traction_control.analysis.cpu_gaps import measure, measure_in_children, summary


def test_the_summary_counts_each_gap_over_each_threshold() -> None:
    out = summary(np.array([0.6, 1.5, 2.6, 7.0, 30.0]), 10.0)
    assert out == {"duration_s": 10.0, "gaps": 5, "total_ms": 41.7, "max_ms": 30.0,
                   "over_1ms": 4, "over_2.5ms": 3, "over_5ms": 2}
    assert summary(np.array([]), 1.0)["max_ms"] == 0.0


def test_a_stopped_loop_reports_the_time_it_was_stopped_as_a_gap() -> None:
    child = subprocess.Popen([sys.executable, "-m", "traction_control.analysis.cpu_gaps",
                              "--duration-s", "1.5", "--cpu", str(min(os.sched_getaffinity(0)))],
                             stdout=subprocess.PIPE, text=True)
    time.sleep(0.5)  # the interpreter has started and the loop runs
    child.send_signal(signal.SIGSTOP)
    time.sleep(0.08)
    child.send_signal(signal.SIGCONT)
    out = json.loads(child.communicate(timeout=30)[0])
    assert child.returncode == 0
    assert 75.0 <= out["max_ms"] < 1000.0
    assert out["over_5ms"] >= 1 and out["total_ms"] >= out["max_ms"]
    assert 1.5 <= out["duration_s"] < 2.5


def test_one_loop_runs_on_each_usable_cpu_and_the_totals_add_up() -> None:
    out = measure_in_children(0.3)
    cpus = sorted(str(cpu) for cpu in os.sched_getaffinity(0))
    assert sorted(out["cpus"]) == cpus
    for key in ("gaps", "over_1ms", "over_2.5ms", "over_5ms"):
        assert out[key] == sum(entry[key] for entry in out["cpus"].values())
    assert out["max_ms"] == max(entry["max_ms"] for entry in out["cpus"].values())
    assert all(entry["duration_s"] >= 0.3 for entry in out["cpus"].values())
    assert out["kernel_threads_ms"] >= sum(out["kernel_threads_top_ms"].values()) >= 0.0
    assert len(out["kernel_threads_top_ms"]) <= 3


def test_a_cpu_that_cannot_be_used_is_refused_by_name() -> None:
    proc = subprocess.run([sys.executable, "-m", "traction_control.analysis.cpu_gaps",
                           "--cpu", "4096"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "--cpu 4096: not a usable CPU" in proc.stderr


def test_in_this_thread_a_short_run_lasts_its_duration() -> None:
    out = measure(0.2)
    assert 0.2 <= out["duration_s"] < 0.5 and out["gaps"] >= 0
