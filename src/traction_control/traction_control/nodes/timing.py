"""Realtime timing of the closed loop as the plant sees it (ROS-free).

* sensor-to-command latency: wall time from publishing a sample to receiving the command
  computed for it [ms];
* jitter: deviation of the plant's tick intervals from T_s [ms];
* deadline misses: ticks at which the command for the previous sample had not arrived, so
  the plant held an older command (or the driver's torque).

In lockstep there are no ticks: the latency is each step's chain (its sample out, its
command in), and a sample closed without its command is one whose wait ran out.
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

    def summary(self) -> dict[str, float | int]:
        """Percentiles [ms] and counts."""
        lat = np.fromiter(self.latency_by_stamp.values(), float) * 1e3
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
        """One row per sample, in order: when it went out (its tick, from the first sample's
        [s]), the time since the previous sample went out [ms], its stamp [s], whether its
        command came before the next tick, and its latency [ms] (NaN: no command)."""
        with open(path, "w", newline="", encoding="utf-8") as stream:
            writer = csv.writer(stream)
            writer.writerow(("tick_s", "interval_ms", "sample_time_s", "on_time", "latency_ms"))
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


def read_ticks(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """A ``timing.csv`` of :meth:`TimingStats.write_csv` read back: each sample's tick from
    the first sample's [s] and whether its command came in time (bool)."""
    with open(path, encoding="utf-8", newline="") as stream:
        rows = list(csv.DictReader(stream))
    return (np.array([float(r["tick_s"]) for r in rows]),
            np.array([r["on_time"] == "1" for r in rows], dtype=bool))
