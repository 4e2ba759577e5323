"""The car's anti-lock brakes (ABS), simulated with the plant: not part of the stack.

A hydraulic ABS unit has an inlet and an outlet valve per wheel, which give three modes:
apply (pressure from the master cylinder, up to what the pedal asks), hold (both closed)
and dump (outlet open). The logic here is the usual rule on each wheel's slip ratio
lambda = (omega R - V) / V, with hysteresis:

* not yet intervening: the wheel gets the pedal's torque until lambda < ``dump_slip``;
* intervening: lambda < ``dump_slip``: dump, the torque falls at ``dump_rate_per_s`` times
  the wheel's full-pedal torque per second (to 0 at least); ``dump_slip`` <= lambda <
  ``apply_slip``: hold, and after ``hold_s`` of it a slow re-apply at
  ``reapply_rate_per_s`` (the pulsed pressure build of real units, which brings the
  torque back where the road can take more, say from ice onto tarmac); lambda >=
  ``apply_slip``: apply, at ``apply_rate_per_s``; every rise stops at the pedal's demand;
* it stops intervening once the wheel has the pedal's whole demand again, and below
  ``min_speed_mps`` either way (the pedal then acts directly).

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
        s = self.settings
        self._dump = (s.dump_rate_per_s * dt * full).tolist()
        self._apply = (s.apply_rate_per_s * dt * full).tolist()
        self._reapply = (s.reapply_rate_per_s * dt * full).tolist()
        self._hold_substeps = round(s.hold_s / dt)
        self.active = [False] * 4       # intervening on that wheel
        self.torques_nm = np.zeros(4)   # what each wheel gets now [N m]
        self.cycles = 0                 # dumps begun (a wheel entering dump)
        self._dumping = [False] * 4
        self._held = [0] * 4            # substeps of the current hold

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
            speed_mps: the car's speed V [m/s] (negative reversing).
            radius_m: the wheels' rolling radius [m].
        """
        s = self.settings  # enabled: the plant calls this only then (Plant._antilock_decides)
        demand = demand_nm.tolist()
        if abs(speed_mps) < s.min_speed_mps:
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
                self._held[i] = 0
            if self.active[i]:
                torque = min(out[i], demand[i])
                if slip < s.dump_slip:
                    torque = max(0.0, torque - self._dump[i])
                    dumping = True
                    self._held[i] = 0
                elif slip >= s.apply_slip:
                    torque += self._apply[i]
                    self._held[i] = 0
                else:
                    self._held[i] += 1
                    if self._held[i] > self._hold_substeps:
                        torque += self._reapply[i]
                if torque >= demand[i]:
                    torque, self.active[i] = demand[i], dumping
                out[i] = torque
            if dumping and not self._dumping[i]:
                self.cycles += 1
            self._dumping[i] = dumping
        self.torques_nm = np.array(out)
        return self.torques_nm
