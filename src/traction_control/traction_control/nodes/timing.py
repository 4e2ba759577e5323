"""Realtime timing of the closed loop as the plant sees it (ROS-free).

* sensor-to-command latency: wall time from publishing a sample to receiving the command
  computed for it [ms];
* jitter: deviation of the plant's tick intervals from T_s [ms];
* deadline misses: ticks at which the command for the previous sample had not arrived, so
  the plant held an older command (or the driver's torque).
"""

from __future__ import annotations

import math
import time

import numpy as np


class TimingStats:
    """Collects latency, tick intervals and deadline misses.

    Args:
        step_s: the control period T_s [s].
    """

    def __init__(self, step_s: float) -> None:
        self.step_s = step_s
        self._published: dict[int, float] = {}
        self.latencies_s: list[float] = []
        self.intervals_s: list[float] = []
        self._last_tick: float | None = None
        self.on_time = 0
        self.misses = 0

    def published(self, stamp_ns: int) -> None:
        """A sample went out now."""
        self._published[stamp_ns] = time.monotonic()

    def command(self, stamp_ns: int, now: float) -> None:
        """The command for ``stamp_ns`` arrived at ``now`` (monotonic [s])."""
        sent = self._published.pop(stamp_ns, None)
        if sent is not None:
            self.latencies_s.append(now - sent)

    def tick(self, now: float) -> None:
        """The plant's timer fired at ``now`` (monotonic [s])."""
        if self._last_tick is not None:
            self.intervals_s.append(now - self._last_tick)
        self._last_tick = now

    def applied(self, on_time: bool) -> None:
        """At a tick: was the command for the previous sample there?"""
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
