"""The rear wheels' speed scale, calibrated with GNSS speeds.

The free rear wheels read V (1 + kappa): kappa is their rolling slip (rolling resistance
holds them back: -0.05 % in the plant, the 0.056 % of dead reckoning's drift) plus any
error of the radius (wear, pressure, load). Two sensors cannot see it; a GNSS speed can.
:class:`WheelScale` estimates kappa with a one-state Kalman filter, a random walk, each
GNSS speed g that agrees with the wheels w in steady driving being one measurement,

    y = w / (1 + kappa) / g - 1 ~ kappa_true - kappa,   var(y) = (r_g + r_w) / g^2,

and the estimator then divides the wheels' speed by 1 + kappa. Before the first GNSS
speed, and without a receiver, kappa is 0 and the wheels are used as they read.
"""

from __future__ import annotations

from traction_control.estimation.gnss import GnssAidingSettings


class WheelScale:
    """kappa of the rear wheels (they read V (1 + kappa)) and its variance.

    Args:
        settings: ``wheel_scale_*`` of the GNSS aiding's settings.
    """

    def __init__(self, settings: GnssAidingSettings) -> None:
        self.settings = settings
        self.value = 0.0
        self.variance = settings.wheel_scale_initial_std ** 2
        self._last_s: float | None = None
        self.updates = 0

    def correct(self, wheels_mps: float) -> float:
        """The wheels' speed [m/s] as a measurement of V."""
        return wheels_mps / (1.0 + self.value)

    def update(self, time_s: float, wheels_mps: float, gnss_mps: float, variance_m2s2: float,
               accel_mps2: float) -> None:
        """One GNSS speed ``gnss_mps`` valid at ``time_s`` against the wheels' corrected
        speed then; skipped below ``wheel_scale_min_speed_mps``, beyond
        ``wheel_scale_max_accel_mps2`` (the wheels slip under braking) and beyond
        ``gate_sigma`` standard deviations."""
        s = self.settings
        if gnss_mps < s.wheel_scale_min_speed_mps or abs(accel_mps2) > s.wheel_scale_max_accel_mps2:
            return
        if self._last_s is not None:
            self.variance += s.wheel_scale_walk_per_sqrt_s ** 2 * max(time_s - self._last_s, 0.0)
        self._last_s = time_s
        innovation = wheels_mps / gnss_mps - 1.0
        r = variance_m2s2 / gnss_mps**2
        if innovation**2 > s.gate_sigma**2 * (self.variance + r):
            return
        gain = self.variance / (self.variance + r)
        self.value += gain * innovation
        self.variance -= gain * self.variance
        self.updates += 1
