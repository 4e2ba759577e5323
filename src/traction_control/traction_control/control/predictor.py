"""Delay compensation, eq. (21) and Sec. 3.2: the state dt_delay ahead.

The powertrain answers a torque request only after a pure delay dt_delay. The
commands sent during the last dt_delay are already on their way; the predictor
integrates the internal model over dt_delay from the current state with exactly
those commands, so the NMPC starts from x_in = x(t + dt_delay). Friction and the
reference slip are held at their current values over this short window.
"""

from __future__ import annotations

import bisect
import dataclasses
import math

import numpy as np

from traction_control.estimation.state import VehicleState
from traction_control.model.integrators import substep_function
from traction_control.model.internal import P, U, X, InternalModelParams


@dataclasses.dataclass(frozen=True)
class PredictedState:
    """x_in of the NMPC without the integral states, which the controller owns.

    Attributes:
        source_time_s: time of the state it was predicted from [s].
        x_phys: [T_m, omega_FL, omega_FR, s_FL, s_FR] at t + dt_delay (units of eq. 2).
        e_int_increment: change of e_int,FL / e_int,FR over the delay [s].
        dt_delay: prediction length [s].
        dx_delay: V dt_delay, eq. (21) [m].
        speed_mps, position_m: V and S at the source time.
    """

    source_time_s: float
    x_phys: np.ndarray
    e_int_increment: np.ndarray
    dt_delay: float
    dx_delay: float
    speed_mps: float
    position_m: float

    def is_finite(self) -> bool:
        """True when every number is finite."""
        # a few numbers: math.isfinite on Python floats costs less than NumPy's reductions
        return (all(map(math.isfinite, np.ravel(self.x_phys).tolist()))
                and all(map(math.isfinite, np.ravel(self.e_int_increment).tolist()))
                and math.isfinite(self.dt_delay) and math.isfinite(self.dx_delay))


def delay_steps(dt_delay: float, integration_step_s: float) -> int:
    """Integration steps over the delay ``dt_delay`` [s] (rounded to whole steps of
    ``integration_step_s`` [s]; 0 for no delay)."""
    return int(round(max(dt_delay, 0.0) / integration_step_s))


def current_state_vector(state: VehicleState) -> np.ndarray:
    """[T_m, omega_FL, omega_FR, s_FL, s_FR] of a measured state."""
    return np.array([state.motor_torque_nm, state.omega_fl, state.omega_fr,
                     state.slip_speed_fl, state.slip_speed_fr], dtype=float)


class DelayPredictor:
    """Predicts x(t + dt_delay) with the commands already sent.

    Args:
        model: internal-model constants (the same the NMPC uses).
        dt_delay: the delay to compensate [s]; 0 turns prediction off.
        integration_step_s: integration step [s] (the delay is rounded to whole steps).
        method: integrator (``ros2`` or ``rk4``).
    """

    def __init__(self, model: InternalModelParams, dt_delay: float, integration_step_s: float,
                 method: str = "ros2") -> None:
        self.model = model
        self.h = integration_step_s
        self.steps = delay_steps(dt_delay, integration_step_s)
        self.dt_delay = self.steps * integration_step_s
        self._substep = substep_function(model, integration_step_s, method) if self.steps else None
        self._times: list[float] = []
        self._torques: list[float] = []

    def record_command(self, time_s: float, torque_mod: float) -> None:
        """Remember that ``torque_mod`` [N m] was sent at ``time_s`` [s] (held until the next)."""
        if self._times and time_s < self._times[-1]:
            self._times.clear()
            self._torques.clear()
        self._times.append(float(time_s))
        self._torques.append(float(torque_mod))
        horizon = time_s - self.dt_delay - 1.0
        while len(self._times) > 2 and self._times[1] < horizon:
            self._times.pop(0)
            self._torques.pop(0)

    def command_at(self, time_s: float, default: float) -> float:
        """The command in force at ``time_s`` [s] (``default`` before the first one)."""
        i = bisect.bisect_right(self._times, time_s + 1e-9) - 1
        return self._torques[i] if i >= 0 else default

    @property
    def needs_friction(self) -> bool:
        """Whether :meth:`predict` uses friction: only with a delay to integrate over. Without
        one x_in is the estimate itself, and no friction is needed to predict it."""
        return self.steps > 0

    def predict(self, state: VehicleState, mu_now: np.ndarray | None = None,
                sigma_ref_now: np.ndarray | None = None) -> PredictedState:
        """x(t + dt_delay) from the estimate ``state`` at t.

        Args:
            mu_now: friction under the front wheels now, [left, right] [-].
            sigma_ref_now: reference slip ratio now, [left, right] [-].
            Both are needed only when :attr:`needs_friction` (ValueError when missing).
        """
        if self.needs_friction and (mu_now is None or sigma_ref_now is None):
            raise ValueError("predict: mu_now and sigma_ref_now are needed with a delay of "
                             f"{self.dt_delay} s")
        x = np.zeros(X.size)
        x[:5] = current_state_vector(state)
        p = np.zeros(P.size)
        if self.needs_friction:
            p[[P.mu_fl, P.mu_fr]] = mu_now
            p[[P.sigma_ref_fl, P.sigma_ref_fr]] = sigma_ref_now
        p[[P.fz_fl, P.fz_fr]] = (state.fz_fl, state.fz_fr)
        u = np.zeros(U.size)
        for i in range(self.steps):
            t = state.time_s + i * self.h
            u[U.torque_mod] = self.command_at(t - self.dt_delay, default=state.motor_torque_nm)
            assert self._substep is not None  # steps > 0: built in __init__
            x = np.asarray(self._substep(x, u, p)).ravel()
        return PredictedState(
            source_time_s=state.time_s, x_phys=x[:5].copy(),
            e_int_increment=x[[X.e_int_fl, X.e_int_fr]].copy(), dt_delay=self.dt_delay,
            dx_delay=max(state.speed_mps, 0.0) * self.dt_delay, speed_mps=state.speed_mps,
            position_m=state.position_m)
