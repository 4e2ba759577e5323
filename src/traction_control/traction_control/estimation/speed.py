"""Vehicle speed and position from the undriven rear wheels fused with the accelerometer.

A two-state Kalman filter on x = [V, b] (speed [m/s], accelerometer bias [m/s^2]):

    predict:  V <- V + T_s (a_meas - b),  b <- b
    update:   z = R (omega_RL + omega_RR) / 2  (the free rear wheels roll at about V)

With a GNSS receiver, its speeds judge the wheels and join them as a measurement of V
(:mod:`~traction_control.estimation.gnss_speed`); while they come, wheels that jump away
from V between two of them are left out at once (``_judge_wheels``). Position S
integrates V (trapezoidal), corrected by GNSS fixes when they come
(:mod:`~traction_control.estimation.gnss`; without them S is dead reckoning). Front slip
speeds follow eq. (10) and slip ratios eq. (9); vertical front loads come from the static
load and the load transfer m a h / L at the estimated acceleration, passed through the
first-order lag of the suspension's pitch that the vehicle file gives (the load moves only
as the body pitches).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from traction_control.estimation.gnss import (GnssAidingSettings, GnssFix, GnssReading,
                                              PositionAiding, match_to_road)
from traction_control.estimation.gnss_speed import (GnssSpeed, GnssVelocityReading,
                                                    speed_along_road, speed_problem)
from traction_control.estimation.recent import DueQueue, Recent
from traction_control.estimation.road_frame import RoadFrame
from traction_control.estimation.state import VehicleState
from traction_control.estimation.wheel_scale import WheelScale
from traction_control.params import VehicleParams, bounded, from_mapping, load_yaml, register
from traction_control.paths import config_file


GNSS_COUNTERS: dict[str, type] = {
    "gnss_fixes_applied": int, "gnss_restarts": int, "gnss_position_correction_m": float,
    "position_std_m": float, "gnss_speeds_applied": int, "gnss_speeds_refused": int,
    "wheels_left_out": int, "wheels_trusted": bool, "wheel_scale": float}
"""The keys of :meth:`SpeedEstimator.gnss_counters` always there, and their types."""
GNSS_REFUSED = "gnss_refused "
"""... and the prefix of its refused fixes' counters (integers), one per reason."""


def gnss_counters_to_report(counters: dict[str, float | int | bool]) -> dict[str, str]:
    """:meth:`SpeedEstimator.gnss_counters` as the estimator node's /diagnostics values:
    ``true``/``false``, integers, floats to 6 digits."""
    return {key: (str(value).lower() if isinstance(value, bool)
                  else f"{value:.6g}" if isinstance(value, float) else str(value))
            for key, value in counters.items()}


def gnss_counters_from_report(values: dict[str, str]) -> dict[str, float | int | bool]:
    """:meth:`SpeedEstimator.gnss_counters` back from the estimator node's /diagnostics
    values (:func:`gnss_counters_to_report`); other keys are left."""
    counters: dict[str, float | int | bool] = {}
    for key, text in values.items():
        kind = int if key.startswith(GNSS_REFUSED) else GNSS_COUNTERS.get(key)
        if kind is bool:
            counters[key] = text == "true"
        elif kind is not None:
            counters[key] = kind(text)
    return counters


@register
@dataclasses.dataclass(frozen=True)
class EstimatorSettings:
    """Noise model of the Kalman filter and the GNSS aiding (config/estimator.yaml)."""

    gnss: GnssAidingSettings  # first: the fields below count as defaulted to mypy
    accel_noise_std_mps2: float = bounded(1e-4, 100.0, "process noise [m/s^2]")
    bias_walk_std_mps2_sqrt_s: float = bounded(0.0, 10.0, "bias random walk [m/s^2/sqrt(s)]")
    speed_meas_std_mps: float = bounded(1e-5, 10.0, "measurement noise [m/s]")
    slip_ratio_floor_mps: float = bounded(1e-4, 10.0, "floor of omega R in eq. (9) [m/s]")


def load_estimator_settings(path: Path | None = None) -> EstimatorSettings:
    """Load ``config/estimator.yaml``."""
    path = path or config_file("estimator.yaml")
    return from_mapping(EstimatorSettings, load_yaml(path), path.name)


@dataclasses.dataclass(frozen=True)
class SensorSample:
    """One sample of the vehicle's sensors.

    Attributes:
        time_s: sample time [s].
        omega: wheel speeds fl, fr, rl, rr [rad/s].
        accel_mps2: longitudinal accelerometer [m/s^2].
        motor_torque_nm: measured motor torque [N m].
    """

    time_s: float
    omega: np.ndarray
    accel_mps2: float
    motor_torque_nm: float

    def is_finite(self) -> bool:
        """True when every number is finite."""
        return (all(map(math.isfinite, np.ravel(self.omega).tolist()))
                and math.isfinite(self.accel_mps2) and math.isfinite(self.motor_torque_nm)
                and math.isfinite(self.time_s))


class SpeedEstimator:
    """Kalman filter of V and the accelerometer bias, plus position and slip.

    Args:
        vehicle: radius and load-transfer geometry.
        settings: noise model.
        initial_speed_mps: V at the first sample.
    """

    def __init__(self, vehicle: VehicleParams, settings: EstimatorSettings,
                 initial_speed_mps: float = 0.0) -> None:
        self.vehicle = vehicle
        self.settings = settings
        self.radius = vehicle.wheels.radius_m
        # x = [V, b] and the symmetric covariance [[p_vv, p_vb], [p_vb, p_bb]] as scalars:
        # at this size NumPy's per-call cost is most of the filter's time
        self.speed_mps, self.bias_mps2 = float(initial_speed_mps), 0.0
        self._p_vv, self._p_vb, self._p_bb = 0.01, 0.0, 0.05**2
        self.dead_reckoned_m = 0.0  # S integrated from V alone
        self.aiding = PositionAiding(settings.gnss)
        self.load_accel_mps2 = 0.0  # acceleration as the load transfer sees it (pitch lag)
        self._last_time: float | None = None
        self.rejected = 0
        # GNSS speed: queued until due, judged against the wheels as they were at its stamp
        self._speeds: DueQueue[GnssSpeed] = DueQueue(settings.gnss.apply_delay_s)
        # (V and the bias before the wheels' update, the wheels' speed, the accelerometer's
        # integral) by time
        self._recent = Recent(settings.gnss.history_s)
        self._accel_integral = 0.0  # of the accelerometer as measured [m/s]
        self.wheels_trusted = True
        self._agreed_in_row = 0     # GNSS speeds in a row that agreed with the wheels
        # at the last of those: its stamp, V, the accelerometer's integral and the bias
        self._last_good: tuple[float, float, float, float] | None = None
        self._last_speed_s: float | None = None  # stamp of the last GNSS speed applied
        self._last_wheels_mps = math.nan  # the wheels' speed at the last sample [m/s]
        self.wheel_scale = WheelScale(settings.gnss)
        self.speeds_applied = 0
        self.wheels_left_out = 0    # times the wheels were found wrong
        self.speeds_refused = 0

    @property
    def position_m(self) -> float:
        """S [m]: the dead reckoning plus its error as the GNSS fixes estimate it."""
        return self.dead_reckoned_m + self.aiding.offset_m

    def gnss_counters(self) -> dict[str, float | int | bool]:
        """What the GNSS aiding did so far (the estimator node's /diagnostics, a run's
        metrics): fixes and speeds applied and refused (by reason), restarts, the position
        correction [m] and the std of S as the position filter has it [m], the wheels'
        judge and their speed scale (keys: :data:`GNSS_COUNTERS` and :data:`GNSS_REFUSED`
        plus the reason)."""
        aiding = self.aiding
        counters: dict[str, float | int | bool] = dict(zip(GNSS_COUNTERS, (
            aiding.applied, aiding.resets, aiding.offset_m, aiding.std_m, self.speeds_applied,
            self.speeds_refused, self.wheels_left_out, self.wheels_trusted,
            self.wheel_scale.value), strict=True))
        counters.update({f"{GNSS_REFUSED}{kind}": n for kind, n in aiding.refused.items()})
        return counters

    def add_reading(self, reading: GnssReading, road: RoadFrame) -> str | None:
        """Match a receiver's fix to the stretch of ``road`` near the estimate of S (the
        settings' ``match_window_m`` plus ``gate_sigma`` of its std either side) and queue
        it as :meth:`add_fix` does."""
        g = self.settings.gnss
        within = g.match_window_m + g.gate_sigma * self.aiding.std_m
        return self.add_fix(match_to_road(reading, road, self.position_m, within))

    def add_velocity(self, reading: GnssVelocityReading, road: RoadFrame) -> str | None:
        """A receiver's velocity as the speed along ``road`` where S is estimated
        (:func:`~traction_control.estimation.gnss_speed.speed_along_road`), queued as
        :meth:`add_speed` does."""
        return self.add_speed(speed_along_road(reading, road, self.position_m))

    def add_fix(self, fix: GnssFix) -> str | None:
        """Queue a GNSS fix; it acts with the first sample at or after its stamp plus the
        settings' ``apply_delay_s``. Returns why it is refused, or None."""
        return self.aiding.offer(fix)

    def add_speed(self, speed: GnssSpeed) -> str | None:
        """Queue a GNSS speed (acts as a fix does); returns why it is refused, or None."""
        problem = speed_problem(speed)
        if problem is not None:
            self.speeds_refused += 1
            return problem
        self._speeds.put(speed)
        return None

    def _fuse_speed(self, innovation: float, variance: float) -> None:
        """Update with a measurement z of V (innovation z - V [m/s], variance r [m^2/s^2]):
        gain K = P[:, 0] / (P_vv + r), P <- P - K P[0, :]."""
        denominator = self._p_vv + variance
        gain_v, gain_b = self._p_vv / denominator, self._p_vb / denominator
        self.speed_mps += gain_v * innovation
        self.bias_mps2 += gain_b * innovation
        p_vv, p_vb = self._p_vv, self._p_vb
        self._p_vv = p_vv - gain_v * p_vv
        self._p_vb = p_vb - gain_v * p_vb
        self._p_bb -= gain_b * p_vb

    def _gnss_speeds(self, time_s: float, accel_mps2: float) -> None:
        """Judge the wheels with every GNSS speed due now, fuse it (module
        :mod:`~traction_control.estimation.gnss_speed`), and calibrate the wheels' scale
        with those that agree (``accel_mps2``: the car's acceleration now)."""
        g, wheel_var = self.settings.gnss, self.settings.speed_meas_std_mps**2
        for m in self._speeds.due(time_s):
            then = self._recent.at(m.time_s)
            if then is None:
                self.speeds_refused += 1
                continue
            speed_then, wheels_then, integral_then, bias_then = then  # V, b: as predicted
            r = g.default_speed_std_mps**2 if math.isnan(m.speed_var_m2s2) else m.speed_var_m2s2
            agree = abs(wheels_then - m.speed_mps) <= max(g.wheel_gate_mps,
                                                          g.gate_sigma * math.sqrt(r + wheel_var))
            if not agree and self.wheels_trusted:
                # restart on the GNSS speed plus the accelerometer since its stamp, with the
                # bias as it was at the last GNSS speed that agreed with the wheels: since
                # then they may have pulled both V and the bias
                bias = bias_then if self._last_good is None else self._last_good[3]
                self._restart(time_s, (m.time_s, m.speed_mps, integral_then, bias))
                self._p_vv, self._p_vb = r, 0.0
                self.wheels_left_out += 1
            else:  # one more measurement of V, its innovation against V at its stamp
                self._fuse_speed(m.speed_mps - speed_then, r)
            if agree:
                self._last_good = (m.time_s, speed_then, integral_then, bias_then)
                if self.wheels_trusted:
                    self.wheel_scale.update(m.time_s, wheels_then, m.speed_mps, r + wheel_var,
                                            accel_mps2)
            self._agreed_in_row = self._agreed_in_row + 1 if agree else 0
            self.wheels_trusted = self._agreed_in_row >= (1 if self.wheels_trusted
                                                          else g.wheel_agreements_to_trust)
            self.speeds_applied += 1
            self._last_speed_s = m.time_s

    def _restart(self, time_s: float, start: tuple[float, float, float, float]) -> None:
        """V and the bias from a speed known at an earlier time on: ``start`` is (its time
        [s], the speed [m/s], the accelerometer's integral then [m/s], the bias [m/s^2]);
        V = speed + the accelerometer since, less the bias."""
        stamp, speed, integral, bias = start
        self.bias_mps2 = bias
        self.speed_mps = speed + (self._accel_integral - integral) - bias * (time_s - stamp)

    def _judge_wheels(self, time_s: float, wheels_mps: float, speed_before: float) -> None:
        """Between GNSS speeds, leave out wheels that jump away from V; with no GNSS speed
        for ``speed_timeout_s``, trust them again (the plain filter's behaviour).

        While GNSS speeds come, V does not need the wheels: wheels farther from the
        predicted V than the wheel gate (they lock or spin) are left out at once, not at
        the next GNSS speed (up to 0.1 s later at 10 Hz, by when locked wheels have pulled
        V down by metres per second). V restarts from the last GNSS speed that agreed with
        them, undoing the pull of the samples before the gate. They come back as they do
        after a GNSS speed finds them wrong."""
        g = self.settings.gnss
        if self._last_speed_s is None:
            return
        if time_s - self._last_speed_s > g.speed_timeout_s:
            self.wheels_trusted, self._agreed_in_row = True, 0
            return
        jump = abs(wheels_mps - self.speed_mps)
        if not self.wheels_trusted or jump <= g.wheel_gate_mps:  # the common case: no sqrt
            return
        gate = max(g.wheel_gate_mps, g.gate_sigma * math.sqrt(
            self._p_vv + self.settings.speed_meas_std_mps**2))
        # which of the two moved: a knock on the accelerometer moves the prediction, a lock
        # or a spin the wheels
        wheels_moved = abs(wheels_mps - self._last_wheels_mps) > abs(self.speed_mps - speed_before)
        if jump > gate and wheels_moved:
            self.wheels_trusted, self._agreed_in_row = False, 0
            if self._last_good is not None:
                self._restart(time_s, self._last_good)
            self.wheels_left_out += 1

    def update(self, sample: SensorSample) -> VehicleState | None:
        """Fuse one sample; returns the new estimate, or None if the sample is refused.

        A sample with non-finite numbers or a time that does not advance is refused
        (counted in ``rejected``) and leaves the filter unchanged.
        """
        if not sample.is_finite() or (self._last_time is not None
                                      and sample.time_s <= self._last_time):
            self.rejected += 1
            return None
        s = self.settings
        dt = 0.0 if self._last_time is None else sample.time_s - self._last_time
        omega_fl, omega_fr, omega_rl, omega_rr = np.asarray(sample.omega, dtype=float).tolist()
        accel_meas = float(sample.accel_mps2)
        speed_before = self.speed_mps
        if dt > 0.0:  # predict: x <- F x + [dt a, 0], P <- F P F' + Q with F = [[1, -dt], [0, 1]]
            self.speed_mps += dt * (accel_meas - self.bias_mps2)
            p_vb = self._p_vb - dt * self._p_bb
            self._p_vv = (self._p_vv - dt * self._p_vb) - dt * p_vb \
                + (s.accel_noise_std_mps2 * dt) ** 2
            self._p_vb = p_vb
            self._p_bb += s.bias_walk_std_mps2_sqrt_s**2 * dt
            self._accel_integral += dt * accel_meas
        self._gnss_speeds(sample.time_s, accel_meas - self.bias_mps2)
        z = self.wheel_scale.correct(self.radius * 0.5 * (omega_rl + omega_rr))
        # V and the bias as predicted, before this sample's wheels act on them
        self._recent.add(sample.time_s, self.speed_mps, z, self._accel_integral, self.bias_mps2)
        self._judge_wheels(sample.time_s, z, speed_before)
        self._last_wheels_mps = z
        if self.wheels_trusted:
            self._fuse_speed(z - self.speed_mps, s.speed_meas_std_mps**2)
        driven = 0.5 * dt * (speed_before + self.speed_mps)
        self.dead_reckoned_m += driven
        self.aiding.step(sample.time_s, self.dead_reckoned_m, driven, self.wheel_scale.variance)
        accel = accel_meas - self.bias_mps2
        lag = 1.0 - math.exp(-dt / self.vehicle.body.pitch_time_constant_s)
        self.load_accel_mps2 += lag * (accel - self.load_accel_mps2)
        self._last_time = sample.time_s
        speed, floor2 = self.speed_mps, self.settings.slip_ratio_floor_mps**2
        wr_fl, wr_fr = omega_fl * self.radius, omega_fr * self.radius
        fz = self.vehicle.front_wheel_load_n(self.load_accel_mps2)
        return VehicleState(
            time_s=sample.time_s, speed_mps=speed, position_m=self.position_m,
            accel_mps2=accel, omega_fl=omega_fl, omega_fr=omega_fr,
            slip_speed_fl=wr_fl - speed, slip_speed_fr=wr_fr - speed,
            slip_ratio_fl=(wr_fl - speed) / math.sqrt(wr_fl * wr_fl + floor2),
            slip_ratio_fr=(wr_fr - speed) / math.sqrt(wr_fr * wr_fr + floor2),
            fz_fl=fz, fz_fr=fz, motor_torque_nm=sample.motor_torque_nm)
