"""Realtime timing of the closed loop as the plant sees it (ROS-free).

* sensor-to-command latency: wall time from publishing a sample to receiving the command
  computed for it [ms];
* jitter: deviation of the plant's tick intervals from T_s [ms];
* deadline misses: ticks at which the command for the previous sample had not arrived, so
  the plant held an older command (or the driver's torque); of them, those whose command
  still came within T_s of its sample going out (the time was lost to a late tick: the
  plant's own, or the next one came early after it) and those whose command never came.

In lockstep there are no ticks: the latency is each step's chain (its sample out, its
command in), and a sample closed without its command is one whose wait ran out.
"""

from __future__ import annotations

import csv
import itertools
import math
import time
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from traction_control.analysis.timing_csv import TIMING_COLUMNS


RECENT_SAMPLES = 1000
"""How many of the latest latencies and tick intervals :meth:`TimingStats.summary` reads
with ``recent=True`` (5 s at 200 Hz): what the plant reports on /diagnostics."""


class TimingStats:
    """Collects latency, tick intervals and deadline misses.

    Args:
        step_s: the control period T_s [s].
    """

    def __init__(self, step_s: float) -> None:
        self.step_s = step_s
        self._published: dict[int, float] = {}  # every sample's publication (monotonic [s])
        self.latency_by_stamp: dict[int, float] = {}  # [s], in the order the commands came
        self.intervals_s: list[float] = []
        self._last_tick: float | None = None
        self.on_time = 0
        self.misses = 0
        self.closed: list[tuple[int | None, bool]] = []  # (sample ns, on time), in order

    def published(self, stamp_ns: int, now: float | None = None) -> None:
        """A sample went out (at its tick) at ``now`` (monotonic [s]; default: now)."""
        self._published[stamp_ns] = time.monotonic() if now is None else now

    def command(self, stamp_ns: int, now: float) -> None:
        """The command for ``stamp_ns`` arrived at ``now`` (monotonic [s])."""
        sent = self._published.get(stamp_ns)
        if sent is not None and stamp_ns not in self.latency_by_stamp:  # the first one only
            self.latency_by_stamp[stamp_ns] = now - sent

    def tick(self, now: float) -> None:
        """The plant's timer fired at ``now`` (monotonic [s])."""
        if self._last_tick is not None:
            self.intervals_s.append(now - self._last_tick)
        self._last_tick = now

    def applied(self, sample_ns: int | None, on_time: bool) -> None:
        """Sample ``sample_ns`` is closed: with its own command (``on_time``), or at the next
        tick without it (a deadline miss)."""
        self.closed.append((sample_ns, on_time))
        if on_time:
            self.on_time += 1
        else:
            self.misses += 1

    def first_published_s(self) -> float:
        """When the first sample went out (monotonic [s]; NaN before any): the origin of
        ``tick_s`` in :meth:`write_csv` (the samples are kept in the order they went out)."""
        return next(iter(self._published.values()), math.nan)

    def summary(self, recent: bool = False) -> dict[str, float | int]:
        """Percentiles [ms] and counts: of the whole run, or with ``recent`` of the last
        :data:`RECENT_SAMPLES` latencies and tick intervals (the counts stay the run's).
        ``recent`` costs the same at any point of a run; the whole run's grows with it
        (1.2 ms after 12 000 samples in a loop here), too slow for a node's periodic status
        on the thread that publishes the samples. The whole run's also splits the misses:
        ``misses_answered_within_period`` (the command came, but within T_s of its sample:
        the period was cut short by a late tick) and ``misses_unanswered`` (no command came
        at all: dropped, or overtaken by a newer sample)."""
        latencies: Iterable[float] = self.latency_by_stamp.values()
        intervals_s = self.intervals_s
        if recent:  # the newest, in any order: the percentiles sort them
            latencies = itertools.islice(reversed(self.latency_by_stamp.values()),
                                         RECENT_SAMPLES)
            intervals_s = intervals_s[-RECENT_SAMPLES:]
        lat = np.sort(np.fromiter(latencies, float)) * 1e3
        intervals = np.fromiter(intervals_s, float) * 1e3
        dev = np.sort(np.abs(intervals - self.step_s * 1e3))
        return {"latency_ms_p50": sorted_percentile(lat, 50),
                "latency_ms_p99": sorted_percentile(lat, 99),
                "latency_ms_max": sorted_percentile(lat, 100),
                "jitter_ms_std": float(np.std(intervals)) if intervals.size else math.nan,
                "jitter_ms_p99": sorted_percentile(dev, 99), "deadline_misses": self.misses,
                "deadline_ticks": self.on_time + self.misses,
                "commands_timed": len(self.latency_by_stamp),
                **({} if recent else self.missed_split())}

    def missed_split(self) -> dict[str, int]:
        """The misses whose command came within T_s of its sample, and those whose never
        came (see :meth:`summary`)."""
        latencies = [self.latency_by_stamp.get(ns) for ns, on_time in self.closed
                     if not on_time and ns is not None]
        return {"misses_answered_within_period": sum(
                    1 for lat in latencies if lat is not None and lat <= self.step_s),
                "misses_unanswered": sum(1 for lat in latencies if lat is None)}

    def write_csv(self, path: Path) -> None:
        """One row per sample, in order: when it went out (its tick, from the first sample's
        [s]), the time since the previous sample went out [ms], its stamp [s], whether its
        command came before the next tick, and its latency [ms] (NaN: no command)."""
        with open(path, "w", newline="", encoding="utf-8") as stream:
            writer = csv.writer(stream)
            writer.writerow(TIMING_COLUMNS)
            sent = [self._published.get(ns, math.nan) if ns is not None else math.nan
                    for ns, _ in self.closed]
            start = self.first_published_s() if self._published else 0.0
            previous = math.nan
            for (sample_ns, on_time), tick in zip(self.closed, sent, strict=True):
                latency = (math.nan if sample_ns is None   # stamp 0 is the first sample's
                           else self.latency_by_stamp.get(sample_ns, math.nan))
                writer.writerow((f"{tick - start:.6f}", f"{(tick - previous) * 1e3:.3f}",
                                 f"{(sample_ns or 0) * 1e-9:.6f}", int(on_time),
                                 f"{latency * 1e3:.3f}"))
                previous = tick


def sorted_percentile(ascending: Sequence[float] | np.ndarray, q: float) -> float:
    """The ``q``-th percentile (0-100) of values sorted in ascending order, interpolated
    linearly between the two nearest ranks as ``numpy.percentile`` does by default (NaN
    when empty): a few microseconds, where ``numpy.percentile`` takes about 30 on a
    thousand values here, which a node's periodic status pays on its callback thread."""
    n = len(ascending)
    if n == 0:
        return math.nan
    position = (n - 1) * q / 100.0
    low = int(position)
    high = min(low + 1, n - 1)
    return float(ascending[low] + (ascending[high] - ascending[low]) * (position - low))

