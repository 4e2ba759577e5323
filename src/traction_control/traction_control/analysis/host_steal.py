"""Host steal time: CPU time the hypervisor takes from this virtual machine's CPUs.

A virtual CPU that the host runs something else on stands still; whole milliseconds of that
inside a 5 ms control period stall the graph whatever it does. Linux counts it per CPU as
``steal`` in /proc/stat, in clock ticks (USER_HZ, 10 ms here) of a nanosecond count, so a
sample shows a tick once the stolen time has added up to it.

:class:`CounterSampler` samples that count during a run (with other counts that only grow:
the kernel threads' CPU time, :mod:`.kernel_threads`); :func:`increase_near` then gives
what was accounted close to given instants (deadline misses, say), to compare with the same
figure at the instants that went well.
"""

from __future__ import annotations

import os
import threading
import time
from typing import Callable, Mapping

import numpy as np

_STAT = "/proc/stat"


def host_steal_s() -> float | None:
    """CPU time the hypervisor has taken from this machine's CPUs since boot, summed over the
    CPUs [s] (``steal`` of /proc/stat's ``cpu`` line); None where it cannot be read."""
    try:
        with open(_STAT, encoding="ascii") as stream:
            fields = stream.readline().split()
        return int(fields[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


class CounterSampler:
    """Samples counts that only grow (CPU time in seconds, say) every ``period_s`` of wall
    time in one thread, between entering and leaving the ``with`` block.

    Args:
        counters: name -> reader of the count; a reader that returns None gives NaN.
        period_s: time between samples [s].

    Attributes:
        times_s: ``time.monotonic()`` of each sample [s] (the clock every process shares).
        counts: name -> the count at each sample.
    """

    def __init__(self, counters: Mapping[str, Callable[[], float | None]],
                 period_s: float = 0.002) -> None:
        if not period_s > 0.0:
            raise ValueError(f"period_s={period_s}: expected > 0 s")
        self.period_s = period_s
        self._readers = dict(counters)
        self.times_s: list[float] = []
        self.counts: dict[str, list[float]] = {name: [] for name in self._readers}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="counter-sampler", daemon=True)

    def __enter__(self) -> "CounterSampler":
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        while not self._stop.is_set():
            for name, read in self._readers.items():
                value = read()
                self.counts[name].append(np.nan if value is None else value)
            self.times_s.append(time.monotonic())
            self._stop.wait(self.period_s)

    def near(self, name: str, instants_s: np.ndarray, before_s: float,
             after_s: float) -> np.ndarray:
        """:func:`increase_near` of the count ``name`` over this sampler's samples."""
        return increase_near(np.asarray(self.times_s), np.asarray(self.counts[name]),
                             instants_s, before_s, after_s)


def increase_near(times_s: np.ndarray, counts: np.ndarray, instants_s: np.ndarray,
                  before_s: float, after_s: float) -> np.ndarray:
    """How much a count grew within ``before_s`` before to ``after_s`` after each instant:
    the count at the last sample up to ``t + after_s`` minus the count at the last sample
    before ``t - before_s`` (the first sample when there is none); NaN where no sample lies
    in the window.

    Args:
        times_s: sample times, ascending [s].
        counts: the count at those times.
        instants_s: the instants to look at [s] (same clock).
        before_s, after_s: the window's extent either side [s], >= 0.
    """
    instants = np.asarray(instants_s, dtype=float)
    if not (before_s >= 0.0 and after_s >= 0.0):
        raise ValueError(f"window {before_s} s before, {after_s} s after: expected >= 0 s")
    inside = np.searchsorted(times_s, instants - before_s, side="left")
    last = np.searchsorted(times_s, instants + after_s, side="right") - 1
    first = np.maximum(inside - 1, 0)
    out = np.full(instants.shape, np.nan)
    some = last >= inside
    out[some] = np.asarray(counts)[last[some]] - np.asarray(counts)[first[some]]
    return out
