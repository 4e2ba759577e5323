"""Realtime timing of the closed loop as the plant sees it (ROS-free).

* sensor-to-command latency: wall time from publishing a sample to receiving the command
  computed for it [ms];
* jitter: deviation of the plant's tick intervals from T_s [ms];
* deadline misses: ticks at which the command for the previous sample had not arrived, so
  the plant held an older command (or the driver's torque).
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path

import numpy as np


class TimingStats:
    """Collects latency, tick intervals and deadline misses.

    Args:
        step_s: the control period T_s [s].
    """

    def __init__(self, step_s: float) -> None:
        self.step_s = step_s
        self._published: dict[int, float] = {}
        self.latency_by_stamp: dict[int, float] = {}
        self.latencies_s: list[float] = []
        self.intervals_s: list[float] = []
        self._last_tick: float | None = None
        self.on_time = 0
        self.misses = 0
        self.ticks: list[tuple[float, int | None, bool]] = []  # (monotonic, sample ns, on time)

    def published(self, stamp_ns: int) -> None:
        """A sample went out now."""
        self._published[stamp_ns] = time.monotonic()

    def command(self, stamp_ns: int, now: float) -> None:
        """The command for ``stamp_ns`` arrived at ``now`` (monotonic [s])."""
        sent = self._published.pop(stamp_ns, None)
        if sent is not None:
            self.latencies_s.append(now - sent)
            self.latency_by_stamp[stamp_ns] = now - sent

    def tick(self, now: float) -> None:
        """The plant's timer fired at ``now`` (monotonic [s])."""
        if self._last_tick is not None:
            self.intervals_s.append(now - self._last_tick)
        self._last_tick = now

    def applied(self, sample_ns: int | None, on_time: bool) -> None:
        """At a tick: was the command for the previous sample ``sample_ns`` there?"""
        self.ticks.append((math.nan if self._last_tick is None else self._last_tick,
                           sample_ns, on_time))
        if on_time:
            self.on_time += 1
        else:
            self.misses += 1

    def summary(self) -> dict[str, float | int]:
        """Percentiles [ms] and counts."""
        lat = np.array(self.latencies_s) * 1e3
        dev = np.abs(np.array(self.intervals_s) - self.step_s) * 1e3

        def pct(a: np.ndarray, q: float) -> float:
            return float(np.percentile(a, q)) if a.size else math.nan

        return {"latency_ms_p50": pct(lat, 50), "latency_ms_p99": pct(lat, 99),
                "latency_ms_max": float(lat.max()) if lat.size else math.nan,
                "jitter_ms_std": float(np.std(np.array(self.intervals_s) * 1e3)) if dev.size
                else math.nan,
                "jitter_ms_p99": pct(dev, 99), "deadline_misses": self.misses,
                "deadline_ticks": self.on_time + self.misses,
                "commands_timed": int(lat.size)}

    def write_csv(self, path: Path) -> None:
        """One row per tick: time, interval, the sample it closed, on time, its latency."""
        with open(path, "w", newline="", encoding="utf-8") as stream:
            writer = csv.writer(stream)
            writer.writerow(("tick_s", "interval_ms", "sample_time_s", "on_time", "latency_ms"))
            # the first sample's command can come before the first tick (no tick time)
            start = next((t for t, _, _ in self.ticks if math.isfinite(t)), 0.0)
            previous = math.nan
            for tick, sample_ns, on_time in self.ticks:
                latency = self.latency_by_stamp.get(sample_ns, math.nan) if sample_ns else math.nan
                writer.writerow((f"{tick - start:.6f}", f"{(tick - previous) * 1e3:.3f}",
                                 f"{(sample_ns or 0) * 1e-9:.6f}", int(on_time),
                                 f"{latency * 1e3:.3f}"))
                previous = tick
