"""The torque in force over one realtime control interval (ROS-free).

In realtime the plant publishes sample k at its tick, then integrates [t_k, t_k+1] as soon
as the command for sample k has arrived (or, missing it, at the next tick). A command acts
from the first plant sub-step after its arrival: the interval is integrated piecewise, the
command held before its arrival, the new one after - the actuation latency is modelled to
one sub-step (0.5 ms).
"""

from __future__ import annotations

import math
from typing import Callable


class ActuationInterval:
    """Commands received during one control interval and the torque held between them.

    Args:
        substeps: plant sub-steps per control interval.
        substep_s: plant sub-step [s].
    """

    def __init__(self, substeps: int, substep_s: float) -> None:
        self.substeps = substeps
        self.substep_s = substep_s
        self.held = 0.0                 # torque in force at the interval's start [N m]
        self.start_s = 0.0              # wall time the interval began (monotonic) [s]
        self.done = True                # integrated already (or none open)
        self._changes: list[tuple[int, float]] = []

    def open(self, wall_s: float) -> None:
        """A sample went out at ``wall_s``: the next interval begins."""
        self.start_s = wall_s
        self.done = False
        self._changes = []

    def change(self, wall_s: float, torque_nm: float) -> None:
        """A command arrived at ``wall_s``; it acts from the next sub-step boundary."""
        if self.done:
            self.held = torque_nm  # after the interval: in force from the next one's start
            return
        offset = math.ceil((wall_s - self.start_s) / self.substep_s - 1e-9)
        self._changes.append((min(max(offset, 0), self.substeps), torque_nm))

    def override(self, torque_nm: float) -> None:
        """Apply ``torque_nm`` over the whole open interval (the driver's, on a timeout)."""
        self.held = torque_nm
        self._changes = []

    def close(self, integrate: Callable[[int, float], None]) -> None:
        """Integrate the interval: ``integrate(sub-steps, torque)`` per piece."""
        torque, done = self.held, 0
        for offset, new in self._changes:
            if offset > done:
                integrate(offset - done, torque)
                done = offset
            torque = new
        if self.substeps > done:
            integrate(self.substeps - done, torque)
        self.held = torque
        self.done = True
        self._changes = []
