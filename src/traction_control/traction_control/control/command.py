"""The controller's output and the safety gate that bounds it (eq. 24, first line)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

MODES = ("passive", "nmpc", "preview", "preview-nocomp", "passthrough", "fallback",
         "map-fallback")
"""Controller modes. ``map-fallback``: a preview configuration running the current mu along
the horizon because the preview was refused (map stale, invalid or contradicted by the
wheels, V2X link down; see :mod:`traction_control.friction.arbiter`)."""
SOLVER_STATUSES = ("ok", "failed", "not_run")


@dataclasses.dataclass(frozen=True)
class TorqueCommand:
    """One control step's decision.

    Attributes:
        time_s: time of the state it acts on [s].
        torque_mod: T_m,F,mod sent to the powertrain [N m]; 0 <= torque_mod <= torque_driver.
        torque_driver: the driver's request as the gate understood it [N m].
        mode: one of :data:`MODES`.
        solver_status: one of :data:`SOLVER_STATUSES`.
        solve_time_s: wall time of the solver call [s] (0 when none).
        solver_failures: failed solves so far.
        plan_states: predicted states (N+1, 7) or None.
        plan_controls: planned controls (N, 3) or None.
    """

    time_s: float
    torque_mod: float
    torque_driver: float
    mode: str
    solver_status: str
    solve_time_s: float = 0.0
    solver_failures: int = 0
    plan_states: np.ndarray | None = None
    plan_controls: np.ndarray | None = None


def admissible_driver_torque(torque_driver: float) -> float:
    """The request the controller may pass on [N m]: finite and not negative.

    A non-finite request is treated as 0 (no torque); a negative one (a braking
    request) is outside traction control, which then outputs 0.
    """
    if not isinstance(torque_driver, (int, float)) or not math.isfinite(torque_driver):
        return 0.0
    return max(float(torque_driver), 0.0)


def safety_gate(torque: float, torque_driver: float) -> float:
    """Clamp any candidate to [0, T_driver]; a non-finite candidate becomes 0.

    This is the last line of every controller output: whatever the solver or the
    inputs did, 0 <= T_mod <= T_driver and T_mod is finite.
    """
    limit = admissible_driver_torque(torque_driver)
    if not isinstance(torque, (int, float)) or not math.isfinite(torque):
        return 0.0
    return min(max(float(torque), 0.0), limit)
