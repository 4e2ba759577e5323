"""What a solver returns, and the warm start shared by every solver."""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass
class SolveResult:
    """One solve of the OCP.

    Attributes:
        w: primal decision vector (may be non-finite if the solver failed).
        success: the solver reported convergence and every number is finite.
        status: the solver's own status text.
        solve_time_s: wall time of the call [s].
        iterations: solver iterations.
        cost: objective value.
        prepare_s, feedback_s: the two phases of a real-time iteration [s] (0 if none).
    """

    w: np.ndarray
    success: bool
    status: str
    solve_time_s: float
    iterations: int
    cost: float
    prepare_s: float = 0.0
    feedback_s: float = 0.0


def shift_trajectory(xs: np.ndarray, us: np.ndarray,
                     x_in: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Warm start: drop the first stage, repeat the last, and start at x_in.

    Args:
        xs: previous states (N+1, nx); us: previous controls (N, nu).
    """
    xs_new = np.concatenate((xs[1:], xs[-1:]))
    us_new = np.concatenate((us[1:], us[-1:]))
    xs_new[0] = x_in
    return xs_new, us_new
