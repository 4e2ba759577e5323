"""The timer floor: a bare periodic loop's wake-up lateness, measured in a child process."""

from __future__ import annotations

import os

from traction_control.analysis.timer_floor import measure, measure_in_child
from traction_control.sched_fifo import fifo_permitted


def test_a_bare_loop_wakes_once_per_period_and_never_early() -> None:
    result = measure(0.5, 0.01)  # this thread, no settings
    assert result["wakeups"] == 50
    late = result["late_ms"]
    assert 0.0 <= late["median"] <= late["p99"] <= late["max"] < 500.0
    assert 0 <= result["over_half_period"] <= result["over_1ms"] <= 50
    assert result["sched_fifo_priority"] is None and result["refused"] == []


def test_in_a_child_the_settings_apply_there_and_the_caller_keeps_its_own() -> None:
    before = os.sched_getscheduler(0)
    result = measure_in_child(0.3, 0.005, priority=20, latency_us=None)
    assert os.sched_getscheduler(0) == before
    assert result["wakeups"] == 60 and result["period_ms"] == 5.0
    if fifo_permitted():
        assert result["sched_fifo_priority"] == 20 and result["refused"] == []
    else:
        assert result["sched_fifo_priority"] is None
        assert result["refused"] == ["SCHED_FIFO 20: not permitted"]
