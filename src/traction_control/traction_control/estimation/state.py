"""The estimated vehicle state every downstream block uses."""

from __future__ import annotations

import dataclasses
import math


@dataclasses.dataclass(frozen=True)
class VehicleState:
    """Estimate at one instant (all SI).

    Attributes:
        time_s: time of the sensor sample [s].
        speed_mps: longitudinal vehicle speed V [m/s].
        position_m: travelled distance S of the front axle [m].
        accel_mps2: longitudinal acceleration [m/s^2].
        omega_fl, omega_fr: front wheel angular speeds [rad/s].
        slip_speed_fl, slip_speed_fr: s = omega R - V, eq. (10) [m/s].
        slip_ratio_fl, slip_ratio_fr: sigma of eq. (9), regularised near standstill [-].
        fz_fl, fz_fr: vertical loads of the front wheels [N].
        motor_torque_nm: measured motor torque T_m,F [N m].
    """

    time_s: float
    speed_mps: float
    position_m: float
    accel_mps2: float
    omega_fl: float
    omega_fr: float
    slip_speed_fl: float
    slip_speed_fr: float
    slip_ratio_fl: float
    slip_ratio_fr: float
    fz_fl: float
    fz_fr: float
    motor_torque_nm: float

    def is_finite(self) -> bool:
        """True when every field is a finite number."""
        return all(map(math.isfinite, vars(self).values()))  # astuple deep-copies: slow
