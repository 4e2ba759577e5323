"""Inputs of one instant joined by their stamp (ROS-free).

In lockstep every block must use the inputs of exactly one control step, whatever order
the messages arrive in: :class:`StampMatcher` keeps each input by stamp [ns] and releases a
set as soon as every input of that stamp is there. Sets are released in stamp order; when a
set completes, older incomplete ones can never be used and are dropped (counted).
"""

from __future__ import annotations

from typing import Any


class StampMatcher:
    """Collects named inputs by stamp and releases complete sets.

    Args:
        names: the inputs a set needs.
        capacity: stamps kept at most (the oldest are dropped beyond it).
    """

    def __init__(self, names: tuple[str, ...], capacity: int = 64) -> None:
        self.names = names
        self.capacity = capacity
        self._pending: dict[int, dict[str, Any]] = {}
        self.last_released: int | None = None
        self.dropped = 0

    def put(self, name: str, stamp_ns: int, value: Any) -> dict[str, Any] | None:
        """Add one input; returns the complete set of ``stamp_ns`` when this completes it.

        An input for a stamp at or before the last released one is ignored (returns None).
        """
        if self.last_released is not None and stamp_ns <= self.last_released:
            self.dropped += 1
            return None
        entry = self._pending.setdefault(stamp_ns, {})
        entry[name] = value
        if len(entry) < len(self.names):
            while len(self._pending) > self.capacity:
                del self._pending[min(self._pending)]
                self.dropped += 1
            return None
        for older in [s for s in self._pending if s < stamp_ns]:
            del self._pending[older]
            self.dropped += 1
        del self._pending[stamp_ns]
        self.last_released = stamp_ns
        return entry

    def pending(self) -> int:
        """Stamps with an incomplete set."""
        return len(self._pending)
