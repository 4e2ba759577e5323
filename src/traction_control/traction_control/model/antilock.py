"""The car's anti-lock brakes (ABS), simulated with the plant: not part of the stack.

A hydraulic ABS unit has an inlet and an outlet valve per wheel, which give three modes:
apply (pressure from the master cylinder, up to what the pedal asks), hold (both closed)
and dump (outlet open). The logic here is the textbook rule on each wheel's slip ratio
lambda = (omega R - V) / V, with hysteresis:

* not yet intervening: the wheel gets the pedal's torque until lambda < ``dump_slip``;
* intervening: lambda < ``dump_slip``: dump, the torque falls at ``dump_rate_per_s`` times
  the wheel's full-pedal torque per second (to 0 at least); ``dump_slip`` <= lambda <
  ``apply_slip``: hold; lambda >= ``apply_slip``: apply, the torque rises at
  ``apply_rate_per_s`` times the same, up to the pedal's demand;
* it stops intervening when the pedal asks no more than the wheel has and lambda >=
  ``apply_slip``, and below ``min_speed_mps`` (the pedal then acts directly).

The unit is judged on the car's true speed V: a real ABS controller estimates its
reference speed from the wheels, which is beyond this plant (the stack's own estimator,
:mod:`traction_control.estimation.speed`, does not see any of this). Its decisions run on
every plant substep (0.5 ms), the torques held over the substep.
"""

from __future__ import annotations

import numpy as np

from traction_control.params import AntiLock, Brakes


class AntiLockBrakes:
    """Per-wheel ABS modulation of the brake torques fl, fr, rl, rr.

    Args:
        brakes: the brakes (full-pedal torques) and their ``antilock`` settings.
        dt: the plant substep the decisions hold over [s].
    """

    def __init__(self, brakes: Brakes, dt: float) -> None:
        self.settings: AntiLock = brakes.antilock
        full = brakes.torques_nm(1.0)
        self._dump = (self.settings.dump_rate_per_s * dt * full).tolist()
        self._apply = (self.settings.apply_rate_per_s * dt * full).tolist()
        self.active = [False] * 4       # intervening on that wheel
        self.torques_nm = np.zeros(4)   # what each wheel gets now [N m]
        self.cycles = 0                 # dumps begun (a wheel entering dump from apply/hold)
        self._dumping = [False] * 4

    @property
    def intervening(self) -> bool:
        """True while the ABS modulates any wheel."""
        return any(self.active)

    def update(self, demand_nm: np.ndarray, omega: np.ndarray, speed_mps: float,
               radius_m: float) -> np.ndarray:
        """The brake torques for the next substep [N m].

        Args:
            demand_nm: what the pedal asks per wheel [N m].
            omega: wheel speeds fl, fr, rl, rr [rad/s].
            speed_mps: the car's speed V [m/s].
            radius_m: the wheels' rolling radius [m].
        """
        s = self.settings
        demand = demand_nm.tolist()
        if not s.enabled or speed_mps < s.min_speed_mps:
            self.active = [False] * 4
            self._dumping = [False] * 4
            self.torques_nm = np.array(demand, dtype=float)
            return self.torques_nm
        out = self.torques_nm.tolist()
        for i, w in enumerate(omega.tolist()):
            slip = (w * radius_m - speed_mps) / speed_mps
            dumping = False
            if not self.active[i]:
                out[i] = demand[i]
                self.active[i] = slip < s.dump_slip and demand[i] > 0.0
            if self.active[i]:
                if slip < s.dump_slip:
                    out[i] = max(0.0, min(out[i], demand[i]) - self._dump[i])
                    dumping = True
                elif slip >= s.apply_slip:
                    out[i] = min(demand[i], out[i] + self._apply[i])
                    if out[i] >= demand[i]:
                        self.active[i] = False
                else:
                    out[i] = min(out[i], demand[i])
            if dumping and not self._dumping[i]:
                self.cycles += 1
            self._dumping[i] = dumping
        self.torques_nm = np.array(out)
        return self.torques_nm
