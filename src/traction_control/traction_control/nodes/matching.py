"""Inputs of one instant joined by their stamp (ROS-free).

In lockstep every block must use the inputs of exactly one control step, whatever order
the messages arrive in: :class:`StampMatcher` keeps each input by stamp [ns] and releases a
set as soon as every input of that stamp is there. Sets are released in stamp order; when a
set completes, older incomplete ones can never be used and are dropped (counted).
:class:`CommandGate` holds the predictor's next set until the command of its last
prediction is there.
"""

from __future__ import annotations

from typing import Any, Callable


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


class CommandGate:
    """Lockstep order of the predictor: the prediction of step k waits for the command of
    step k-1, as in the in-process loop, where step k's prediction integrates over the
    torque the controller has just sent.

    After a prediction for stamp s, a newer input set is held until a command stamped s or
    later comes (:meth:`command`). If a second newer set comes first, the held one is
    predicted (its command will not come: the plant went on without it) and the newer one
    is held. A command that came before its prediction went out (the controller passed the
    driver's torque through) leaves nothing to wait for.

    Args:
        enabled: lockstep; false (realtime): every set is predicted at once.
        predict: predicts and publishes for one input set.
    """

    def __init__(self, enabled: bool, predict: Callable[[Any], None]) -> None:
        self.enabled = enabled
        self.predict = predict
        self.awaiting: int | None = None  # stamp [ns] of the last prediction's inputs
        self.held: tuple[int, Any] | None = None  # (stamp [ns], set) waiting for it
        self.last_command_ns = -1          # stamp [ns] of the newest command

    def ready(self, stamp_ns: int, inputs: Any) -> None:
        """A complete input set of ``stamp_ns``: predicted now, or held."""
        if self.awaiting is None:
            self._predict(stamp_ns, inputs)
            return
        held, self.held = self.held, (stamp_ns, inputs)
        if held is not None:  # the plant went on without the awaited command
            self._predict(*held)

    def command(self, stamp_ns: int) -> None:
        """A command stamped ``stamp_ns`` (newer than the last): releases the held set when
        it is the awaited one's."""
        self.last_command_ns = stamp_ns
        if self.awaiting is not None and stamp_ns >= self.awaiting:
            self.awaiting = None
            if self.held is not None:
                held, self.held = self.held, None
                self._predict(*held)

    def _predict(self, stamp_ns: int, inputs: Any) -> None:
        self.predict(inputs)
        if self.enabled and stamp_ns > self.last_command_ns:
            self.awaiting = stamp_ns
        else:
            self.awaiting = None
