"""Two small pieces the GNSS aiding needs: the recent past by time, and measurements that
act at their stamp plus a delay.

Times within :data:`SAME_INSTANT_S` are one instant: below a stamp's 1 ns, so seconds
computed from stamps (the graph) and from a sum of steps (the in-process loop) agree on
which sample a measurement acts on and which samples it is compared with.
"""

from __future__ import annotations

import collections
from typing import Generic, Protocol, TypeVar

SAME_INSTANT_S = 1e-9
"""Times this close [s] are one instant."""


class Stamped(Protocol):
    """Anything valid at a time."""

    @property
    def time_s(self) -> float: ...


T = TypeVar("T", bound=Stamped)


class Recent:
    """Rows of numbers by time over the last ``span_s`` seconds, read back at any time in
    between, linearly interpolated."""

    def __init__(self, span_s: float) -> None:
        self.span_s = span_s
        self._rows: collections.deque[tuple[float, tuple[float, ...]]] = collections.deque()

    def add(self, time_s: float, *values: float) -> None:
        """Append the row of ``time_s`` (times must increase) and forget the too old."""
        rows = self._rows
        rows.append((time_s, values))
        while rows[0][0] < time_s - self.span_s:
            rows.popleft()

    def at(self, time_s: float) -> tuple[float, ...] | None:
        """The row at ``time_s``, between the rows around it; None when not kept."""
        rows = self._rows
        if (not rows or time_s < rows[0][0] - SAME_INSTANT_S
                or time_s > rows[-1][0] + SAME_INSTANT_S):
            return None
        hi = len(rows) - 1
        while hi > 0 and rows[hi - 1][0] >= time_s - SAME_INSTANT_S:
            hi -= 1
        t1, v1 = rows[hi]
        if hi == 0 or abs(t1 - time_s) <= SAME_INSTANT_S:
            return v1
        t0, v0 = rows[hi - 1]
        w = (time_s - t0) / (t1 - t0)
        return tuple(a + (b - a) * w for a, b in zip(v0, v1, strict=True))


class DueQueue(Generic[T]):
    """Measurements that act with the first sample at or after their stamp plus
    ``delay_s`` (a late one with the next sample after it came)."""

    def __init__(self, delay_s: float) -> None:
        self.delay_s = delay_s
        self._items: list[T] = []

    def put(self, item: T) -> None:
        """Queue ``item``."""
        self._items.append(item)

    def due(self, time_s: float) -> list[T]:
        """Remove and return, oldest first, every item due at the sample of ``time_s``."""
        if not self._items:
            return []
        before = time_s + SAME_INSTANT_S - self.delay_s
        due = [m for m in self._items if m.time_s <= before]
        if due:
            self._items = [m for m in self._items if m.time_s > before]
        return sorted(due, key=lambda m: m.time_s)
