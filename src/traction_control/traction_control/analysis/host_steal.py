"""Host steal time: CPU time the hypervisor takes from this virtual machine's CPUs.

A virtual CPU that the host runs something else on stands still; whole milliseconds of that
inside a 5 ms control period stall the graph whatever it does. Linux counts it per CPU as
``steal`` in /proc/stat, in clock ticks (USER_HZ, 10 ms here) of a nanosecond count, so a
sample shows a tick once the stolen time has added up to it.

:class:`StealSampler` samples that count during a run; :func:`steal_near` then gives the
steal accounted close to given instants (deadline misses, say), to compare with the same
figure at the instants that went well.
"""

from __future__ import annotations

import os
import threading
import time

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


class StealSampler:
    """Samples :func:`host_steal_s` every ``period_s`` of wall time in a thread, between
    entering and leaving the ``with`` block.

    Attributes:
        times_s: ``time.monotonic()`` of each sample [s] (the clock every process shares).
        steal_s: the steal count at each sample [s]; empty where /proc/stat has none.
    """

    def __init__(self, period_s: float = 0.002) -> None:
        if not period_s > 0.0:
            raise ValueError(f"period_s={period_s}: expected > 0 s")
        self.period_s = period_s
        self.times_s: list[float] = []
        self.steal_s: list[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="steal-sampler", daemon=True)

    def __enter__(self) -> "StealSampler":
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        while not self._stop.is_set():
            steal = host_steal_s()
            if steal is None:
                return
            self.times_s.append(time.monotonic())
            self.steal_s.append(steal)
            self._stop.wait(self.period_s)

    def near(self, instants_s: np.ndarray, window_s: float) -> np.ndarray:
        """:func:`steal_near` over this sampler's samples."""
        return steal_near(np.asarray(self.times_s), np.asarray(self.steal_s), instants_s,
                          window_s)


def steal_near(times_s: np.ndarray, steal_s: np.ndarray, instants_s: np.ndarray,
               window_s: float) -> np.ndarray:
    """The steal [s] that became visible within ``window_s`` before or after each instant:
    the count at the last sample up to ``t + window_s`` minus the count at the last sample
    before ``t - window_s`` (the first sample when there is none); NaN where no sample lies
    in the window.

    Args:
        times_s: sample times, ascending [s].
        steal_s: the steal count at those times [s].
        instants_s: the instants to look at [s] (same clock).
        window_s: half-width of the window [s], >= 0.
    """
    instants = np.asarray(instants_s, dtype=float)
    if not window_s >= 0.0:
        raise ValueError(f"window_s={window_s}: expected >= 0 s")
    inside = np.searchsorted(times_s, instants - window_s, side="left")
    last = np.searchsorted(times_s, instants + window_s, side="right") - 1
    before = np.maximum(inside - 1, 0)
    out = np.full(instants.shape, np.nan)
    some = last >= inside
    out[some] = np.asarray(steal_s)[last[some]] - np.asarray(steal_s)[before[some]]
    return out
