"""The driver: a pedal profile turned into a motor torque request T_m,F,driver."""

from __future__ import annotations

import dataclasses

from traction_control.params import Powertrain, bounded, register


@register
@dataclasses.dataclass(frozen=True)
class DriverProfile:
    """Pedal position rising from 0 to ``pedal`` over ``ramp_s`` from ``start_s``.

    Attributes:
        pedal: final pedal position, fraction of the available torque [-].
        start_s: time the driver starts pressing [s].
        ramp_s: time to reach the final position [s] (0 = a step).
    """

    pedal: float = bounded(0.0, 1.0)
    start_s: float = bounded(0.0, 3600.0)
    ramp_s: float = bounded(0.0, 60.0)

    def pedal_at(self, time_s: float) -> float:
        """Pedal position at ``time_s`` [-]."""
        if time_s < self.start_s:
            return 0.0
        if self.ramp_s <= 0.0:
            return self.pedal
        return self.pedal * min(1.0, (time_s - self.start_s) / self.ramp_s)

    def torque_request(self, time_s: float, motor_speed_radps: float,
                       powertrain: Powertrain) -> float:
        """T_m,F,driver [N m]: pedal times the motor torque available at this speed.

        The pedal map of the vehicle scales the motor's torque-speed envelope, so the
        request itself falls once the motor passes its base speed (the paper's Fig. 3).
        """
        return self.pedal_at(time_s) * powertrain.envelope_nm(motor_speed_radps)
