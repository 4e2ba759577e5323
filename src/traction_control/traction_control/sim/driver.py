"""The driver: a pedal profile turned into a motor torque request T_m,F,driver."""

from __future__ import annotations

import dataclasses
import math

from traction_control.errors import ConfigError
from traction_control.params import Powertrain, bounded, register


@register
@dataclasses.dataclass(frozen=True)
class DriverProfile:
    """Accelerator position rising from 0 to ``pedal`` over ``ramp_s`` from ``start_s``;
    optionally, from ``brake_start_s`` on, the accelerator released and the brake pedal
    rising to ``brake_pedal`` over ``brake_ramp_s``, released at ``brake_release_s`` (the
    car then coasts).

    Attributes:
        pedal: final accelerator position, fraction of the available torque [-].
        start_s: time the driver starts pressing [s].
        ramp_s: time to reach the final position [s] (0 = a step).
        brake_pedal: final brake pedal position, fraction of the brakes' full torque [-]
            (0: the driver never brakes).
        brake_start_s: time the driver lifts off and starts braking [s] (needed with a
            brake pedal; after it, ``brake_release_s``).
        brake_ramp_s: time to reach the final brake pedal position [s] (0 = a step).
        brake_release_s: time the driver lets the brake pedal go [s].
    """

    pedal: float = bounded(0.0, 1.0)
    start_s: float = bounded(0.0, 3600.0)
    ramp_s: float = bounded(0.0, 60.0)
    brake_pedal: float = bounded(0.0, 1.0, default=0.0)
    brake_start_s: float = bounded(0.0, 3600.0, default=math.nan)
    brake_ramp_s: float = bounded(0.0, 60.0, default=0.0)
    brake_release_s: float = bounded(0.0, 3600.0, default=3600.0)

    def __post_init__(self) -> None:
        if self.brake_pedal > 0.0 and math.isnan(self.brake_start_s):
            raise ConfigError(f"driver: brake_pedal={self.brake_pedal!r} needs brake_start_s")
        if self.brake_pedal > 0.0 and self.brake_release_s <= self.brake_start_s:
            raise ConfigError(f"driver: brake_release_s={self.brake_release_s!r} must come "
                              f"after brake_start_s={self.brake_start_s!r}")

    def braking(self, time_s: float) -> bool:
        """True from ``brake_start_s`` on, when the profile brakes at all."""
        return self.brake_pedal > 0.0 and time_s >= self.brake_start_s

    def pedal_at(self, time_s: float) -> float:
        """Accelerator position at ``time_s`` [-] (0 from the start of braking on)."""
        if self.braking(time_s):
            return 0.0
        return _ramp(time_s, self.start_s, self.ramp_s, self.pedal)

    def brake_at(self, time_s: float) -> float:
        """Brake pedal position at ``time_s`` [-]."""
        if not self.braking(time_s) or time_s >= self.brake_release_s:
            return 0.0
        return _ramp(time_s, self.brake_start_s, self.brake_ramp_s, self.brake_pedal)

    def torque_request(self, time_s: float, motor_speed_radps: float,
                       powertrain: Powertrain) -> float:
        """T_m,F,driver [N m]: pedal times the motor torque available at this speed.

        The pedal map of the vehicle scales the motor's torque-speed envelope, so the
        request itself falls once the motor passes its base speed (the paper's Fig. 3).
        """
        return self.pedal_at(time_s) * powertrain.envelope_nm(motor_speed_radps)


def _ramp(time_s: float, start_s: float, ramp_s: float, final: float) -> float:
    """0 before ``start_s``, rising linearly to ``final`` over ``ramp_s`` (a step if 0)."""
    if time_s < start_s:
        return 0.0
    if ramp_s <= 0.0:
        return final
    return final * min(1.0, (time_s - start_s) / ramp_s)
