"""On-board friction estimation: the mu each front wheel is using, and what it says of the road.

Connected vehicles act as moving friction sensors (the paper, Sec. 1). Per front wheel:

1. Torque balance (5) gives the longitudinal force the tyre transmits,
   F_x = (T_wh - J domega/dt) / R, with T_wh = T_m G / 2 (6) from the measured motor
   torque and domega/dt from the filtered wheel speed; mu_used = F_x / F_z.
2. The road's mu follows from the tyre's curve: the mu for which the tyre data's full
   Magic Formula at the measured slip ratio and load gives mu_used (the tyre data the
   reference slip (18) is calibrated with; the controller's simplified fit (8) is
   accurate only up to about twice the peak slip, and underestimated mu by ~20 % in
   deep spin).
3. Confidence: at small slip the force hardly depends on mu (the curve's initial slope
   is the same on every road), so nothing can be told; near and past the peak it can.
   Confidence is the sensitivity of the force coefficient to mu, relative to the peak
   coefficient, times a factor that falls off when the wheel is barely turning, and it
   is zero when the torque balance is not trustworthy (wheel acceleration changing fast,
   standstill, non-finite samples).

The estimator is deliberately conservative: only confident samples are worth uploading.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from traction_control.estimation.state import VehicleState
from traction_control.model.internal import InternalModelParams
from traction_control.model.tire import full_mf_force, sigma_to_kappa
from traction_control.params import Tire

MU_RANGE = (0.05, 1.5)


@dataclasses.dataclass(frozen=True)
class FrictionEstimate:
    """One wheel's friction estimate.

    Attributes:
        time_s: sample time [s].
        position_m: travelled distance of the front axle [m].
        mu_used: force coefficient the tyre transmits, F_x / F_z [-].
        mu: estimated road friction coefficient [-] (NaN when nothing can be told).
        confidence: 0 .. 1 [-].
        slip_ratio: the slip ratio it was estimated at [-].
    """

    time_s: float
    position_m: float
    mu_used: float
    mu: float
    confidence: float
    slip_ratio: float


class FrictionEstimator:
    """Per-wheel mu estimation from torque balance and slip.

    Args:
        model: internal-model constants (inertia, radius, gear ratio).
        tire: the tyre's Magic Formula data.
        accel_filter_s: time constant of the wheel-acceleration filter [s].
        min_speed_mps: below this wheel speed (omega R) nothing is estimated [m/s].
    """

    def __init__(self, model: InternalModelParams, tire: Tire, accel_filter_s: float = 0.02,
                 min_speed_mps: float = 1.0) -> None:
        self.model = model
        self.tire = tire
        self.accel_filter_s = accel_filter_s
        self.min_speed_mps = min_speed_mps
        self._last: tuple[float, np.ndarray] | None = None
        self._domega = np.zeros(2)
        self._mu_grid = np.linspace(MU_RANGE[0], MU_RANGE[1], 291)

    def update(self, state: VehicleState) -> tuple[FrictionEstimate, FrictionEstimate] | None:
        """Estimates for the left and right front wheels, or None before two samples."""
        omega = np.array([state.omega_fl, state.omega_fr])
        if not state.is_finite():
            self._last = None
            return None
        if self._last is None or state.time_s <= self._last[0]:
            self._last = (state.time_s, omega)
            return None
        dt = state.time_s - self._last[0]
        raw = (omega - self._last[1]) / dt
        alpha = 1.0 - math.exp(-dt / self.accel_filter_s)
        previous = self._domega.copy()
        self._domega += alpha * (raw - self._domega)
        self._last = (state.time_s, omega)
        m = self.model
        t_wheel = state.motor_torque_nm * m.gear_ratio / 2.0  # (6)
        out = []
        for side, (fz, sigma) in enumerate(((state.fz_fl, state.slip_ratio_fl),
                                            (state.fz_fr, state.slip_ratio_fr))):
            force = (t_wheel - m.inertia * self._domega[side]) / m.radius  # (5)
            mu_used = force / fz if fz > 0 else math.nan
            jerk = (abs(self._domega[side] - previous[side]) / dt * m.inertia / m.radius
                    / max(fz, 1.0))
            mu, confidence = self._invert(mu_used, sigma, fz, omega[side] * m.radius, jerk)
            out.append(FrictionEstimate(state.time_s, state.position_m, mu_used, mu, confidence,
                                        sigma))
        return out[0], out[1]

    def _coefficient(self, sigma: float, fz: float, mu: np.ndarray | float) -> np.ndarray:
        """Force coefficient F_x / F_z of the tyre at slip ratio sigma and load fz on road mu."""
        kappa = sigma_to_kappa(min(sigma, 0.99))
        return full_mf_force(kappa, fz, mu, self.tire) / fz

    def _invert(self, mu_used: float, sigma: float, fz: float, wheel_speed: float,
                jerk: float) -> tuple[float, float]:
        """mu of the tyre curve through (sigma, mu_used), and the confidence in it."""
        if not (math.isfinite(mu_used) and math.isfinite(sigma) and math.isfinite(fz)) \
                or mu_used <= 0.0 or sigma <= 0.0 or fz <= 0.0 \
                or wheel_speed < self.min_speed_mps:
            return math.nan, 0.0
        mus = self._mu_grid
        curve = self._coefficient(sigma, fz, mus)  # force coefficient on each road
        residual = curve - mu_used
        crossing = np.nonzero(np.diff(np.sign(residual)))[0]
        if crossing.size:
            i = int(crossing[0])
            w = residual[i] / (residual[i] - residual[i + 1])
            mu = float(mus[i] + w * (mus[i + 1] - mus[i]))
        else:  # above the grippiest road's force, or below the slipperiest: implausible
            return math.nan, 0.0
        # sensitivity of the force coefficient to mu at this slip, relative to the peak
        dmu = 1e-3
        nominal = self.tire.nominal_load_n
        peak = self.tire.pDx1 + self.tire.pDx2 * (fz - nominal) / nominal
        sensitivity = float((self._coefficient(sigma, fz, mu + dmu)
                             - self._coefficient(sigma, fz, mu - dmu)) / (2 * dmu) / peak)
        speed_factor = min(1.0, (wheel_speed - self.min_speed_mps) / self.min_speed_mps + 0.5)
        steadiness = math.exp(-jerk / 5.0)  # 5 /s of change in mu_used terms
        confidence = float(np.clip(sensitivity, 0.0, 1.0) * speed_factor * steadiness)
        return mu, confidence
