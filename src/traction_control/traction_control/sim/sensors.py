"""Sensor models: what the vehicle's wheel-speed sensors, IMU, inverter and GNSS receiver
report."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from traction_control.estimation.gnss import GnssReading, gauss_markov_decay
from traction_control.estimation.gnss_speed import GnssVelocityReading
from traction_control.estimation.road_frame import RoadFrame
from traction_control.estimation.speed import SensorSample
from traction_control.model.plant import Plant
from traction_control.params import bounded, from_mapping, load_yaml, register
from traction_control.paths import config_file


@register
@dataclasses.dataclass(frozen=True)
class WheelSpeedSensor:
    """Wheel-speed sensor noise [rad/s] and quantisation [rad/s]."""

    noise_std_radps: float = bounded(0.0, 10.0)
    resolution_radps: float = bounded(0.0, 1.0)


@register
@dataclasses.dataclass(frozen=True)
class Accelerometer:
    """Longitudinal accelerometer noise and bias [m/s^2]."""

    noise_std_mps2: float = bounded(0.0, 10.0)
    bias_mps2: float = bounded(-5.0, 5.0)


@register
@dataclasses.dataclass(frozen=True)
class TorqueSensor:
    """Inverter torque estimate noise [N m]."""

    noise_std_nm: float = bounded(0.0, 100.0)


@register
@dataclasses.dataclass(frozen=True)
class GnssReceiver:
    """GNSS receiver: fix rate, horizontal error and its correlation time, latency.

    The east and north errors are each a first-order Gauss-Markov process of standard
    deviation ``horizontal_std_m`` (white when ``error_correlation_s`` is 0); a fix valid
    at t is reported at t + ``latency_s`` with that variance as its covariance, with the
    velocity over ground (Doppler: white errors of ``speed_std_mps``) of the same epoch.
    In a tunnel (``tunnel_length_m`` from ``tunnel_start_m`` along the road) it reports
    each epoch as no fix, with no velocity (NaN), as a receiver without satellites does.
    """

    rate_hz: float = bounded(0.1, 100.0, "fixes per second [Hz]")
    horizontal_std_m: float = bounded(0.0, 100.0, "std of the east and the north error [m]")
    error_correlation_s: float = bounded(0.0, 3600.0, "correlation time of the error [s]")
    latency_s: float = bounded(0.0, 1.0, "from a fix's validity to its report [s]")
    speed_std_mps: float = bounded(0.0, 10.0, "std of the east and the north velocity, "
                                   "white [m/s]")
    tunnel_start_m: float = bounded(-1e6, 1e6, "where a tunnel begins along the road [m]",
                                    default=0.0)
    tunnel_length_m: float = bounded(0.0, 1e6, "its length [m] (0: no tunnel)", default=0.0)


@dataclasses.dataclass(frozen=True)
class GnssReport:
    """One epoch of the receiver: its position and its velocity."""

    position: GnssReading
    velocity: GnssVelocityReading

    @property
    def time_s(self) -> float:
        """Time both are valid at [s]."""
        return self.position.time_s


@register
@dataclasses.dataclass(frozen=True)
class SensorSettings:
    """All sensor models (config/sensors.yaml)."""

    wheel_speed: WheelSpeedSensor
    accelerometer: Accelerometer
    motor_torque: TorqueSensor
    gnss: GnssReceiver

    def with_gnss(self, **changes: float) -> "SensorSettings":
        """A copy with some of the receiver's values changed (a scenario's ``gnss``)."""
        return dataclasses.replace(self, gnss=dataclasses.replace(self.gnss, **changes))


def load_sensor_settings(path: Path | None = None) -> SensorSettings:
    """Load ``config/sensors.yaml``."""
    path = path or config_file("sensors.yaml")
    return from_mapping(SensorSettings, load_yaml(path), path.name)


class Sensors:
    """Samples the plant with noise from a seeded generator.

    Args:
        settings: noise models.
        seed: seed of the noise (same seed, same noise).
        road: where the road is, for the GNSS receiver; None: the car has no receiver.
    """

    def __init__(self, settings: SensorSettings, seed: int, road: RoadFrame | None = None) -> None:
        self.settings = settings
        self.rng = np.random.default_rng(seed)
        self.road = road
        # the receiver draws from a stream of its own: the other sensors' noise is the same
        # with a receiver as without
        self._gnss_rng = np.random.default_rng([seed, 1])
        self._gnss_error = self._gnss_rng.standard_normal(2) * settings.gnss.horizontal_std_m
        self._epochs = 0  # fixes taken so far: the next is due at epochs / rate_hz
        self._last_fix_s: float | None = None
        self._in_flight: list[GnssReport] = []
        self._noise_std = np.array([settings.wheel_speed.noise_std_radps] * 4
                                   + [settings.accelerometer.noise_std_mps2,
                                      settings.motor_torque.noise_std_nm])

    def sample(self, plant: Plant) -> SensorSample:
        """Read the sensors at the plant's current time."""
        s = self.settings
        out = plant.outputs()
        # one draw of six standard normals, scaled: the same numbers as drawing the four
        # wheels, the accelerometer and the torque one call after the other
        noise = self.rng.standard_normal(6) * self._noise_std
        omega = plant.omega + noise[:4]
        if s.wheel_speed.resolution_radps > 0.0:
            step = s.wheel_speed.resolution_radps
            omega = np.round(omega / step) * step
        accel = out.accel_mps2 + s.accelerometer.bias_mps2 + noise[4]
        torque = out.motor_torque_nm + noise[5]
        return SensorSample(time_s=plant.time_s, omega=omega, accel_mps2=float(accel),
                            motor_torque_nm=float(torque))

    def gnss_reports(self, plant: Plant) -> list[GnssReport]:
        """The fixes the receiver reports at the plant's current time (none without one).

        A fix is taken at the first sample at or after each epoch (k / rate_hz) and
        reported with the first sample at or after its time plus the latency.
        """
        if self.road is None:
            return []
        g = self.settings.gnss
        now = plant.time_s
        if now >= self._epochs / g.rate_hz - 1e-9:
            self._in_flight.append(self._measure(plant))
            while self._epochs / g.rate_hz <= now + 1e-9:
                self._epochs += 1
        due = [r for r in self._in_flight if r.time_s + g.latency_s <= now + 1e-9]
        self._in_flight = [r for r in self._in_flight if r.time_s + g.latency_s > now + 1e-9]
        return due

    def _measure(self, plant: Plant) -> GnssReport:
        assert self.road is not None
        g = self.settings.gnss
        now = plant.time_s
        if self._last_fix_s is not None:  # Gauss-Markov: e <- a e + sqrt(1 - a^2) std w
            a = gauss_markov_decay(now - self._last_fix_s, g.error_correlation_s)
            self._gnss_error = (a * self._gnss_error + math.sqrt(1.0 - a * a)
                                * g.horizontal_std_m * self._gnss_rng.standard_normal(2))
        self._last_fix_s = now
        if 0.0 <= plant.position_m - g.tunnel_start_m < g.tunnel_length_m:
            nan = math.nan
            return GnssReport(GnssReading(now, nan, nan, nan, nan, has_fix=False),
                              GnssVelocityReading(now, nan, nan, nan, nan))
        # the car's point on the road's line, plus the error in the local plane
        error_east, error_north = self._gnss_error.tolist()
        car_east, car_north = self.road.point(plant.position_m)
        lat, lon = self.road.geodetic(car_east + error_east, car_north + error_north)
        var = g.horizontal_std_m ** 2
        noise_east, noise_north = (self._gnss_rng.standard_normal(2) * g.speed_std_mps).tolist()
        east, north = self.road.plane_axes(plant.speed_mps, 0.0, plant.position_m)
        speed_var = g.speed_std_mps ** 2
        velocity = GnssVelocityReading(now, east + noise_east, north + noise_north,
                                       speed_var, speed_var)
        return GnssReport(GnssReading(now, lat, lon, var, var), velocity)
