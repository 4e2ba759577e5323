"""Host steal time read from /proc/stat; counts sampled in a thread and attributed to instants."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from traction_control.analysis.host_steal import CounterSampler, host_steal_s, increase_near


def test_host_steal_time_is_read_from_proc_stat_in_seconds() -> None:
    with open("/proc/stat", encoding="ascii") as stream:
        jiffies = int(stream.readline().split()[8])
    steal = host_steal_s()
    assert steal is not None and steal >= jiffies / os.sysconf("SC_CLK_TCK")
    assert steal <= host_steal_s()  # it only grows


def test_increase_near_counts_what_was_accounted_within_the_window() -> None:
    times = np.array([0.0, 0.01, 0.02, 0.03, 0.04, 0.05])
    steal = np.array([1.0, 1.0, 1.01, 1.01, 1.03, 1.03])  # +10 ms by 0.02 s, +20 ms by 0.04 s
    near = increase_near(times, steal, np.array([0.0, 0.02, 0.045, 0.5]), 0.01, 0.01)
    assert near[0] == 0.0                          # samples 0.0 and 0.01: nothing
    assert near[1] == pytest.approx(0.01)          # seen at 0.02 (from the sample at 0.0)
    assert near[2] == pytest.approx(0.02)          # seen at 0.04 (from the sample at 0.03)
    assert np.isnan(near[3])                       # no sample within 10 ms
    assert np.isnan(increase_near(times, steal, np.array([0.035]), 0.0, 0.0)[0])  # between
    # a window reaching only forward: from the instant to 15 ms after it
    ahead = increase_near(times, steal, np.array([0.005, 0.025]), 0.0, 0.015)
    assert ahead[0] == pytest.approx(0.01) and ahead[1] == pytest.approx(0.02)
    with pytest.raises(ValueError, match="window -1.0 s before"):
        increase_near(times, steal, np.array([0.0]), -1.0, 0.0)


def test_the_sampler_records_ascending_times_and_counts_that_only_grow() -> None:
    start = time.monotonic()
    with CounterSampler({"steal": host_steal_s, "cpu": time.process_time,
                         "gone": lambda: None}, period_s=0.002) as sampler:
        time.sleep(0.1)
    times, steal = np.array(sampler.times_s), np.array(sampler.counts["steal"])
    assert times.size >= 5 and times[0] >= start and np.all(np.diff(times) > 0)
    assert steal.size == times.size and np.all(np.diff(steal) >= 0)
    assert np.all(np.diff(sampler.counts["cpu"]) >= 0)
    assert np.all(np.isnan(sampler.counts["gone"]))  # a reader with nothing to read
    near = sampler.near("steal", np.array([times[2]]), 1.0, 1.0)
    assert near[0] == steal[-1] - steal[0]         # the whole run lies in the window
    with pytest.raises(ValueError, match="period_s=0"):
        CounterSampler({}, period_s=0.0)
