"""Sensor models: what the vehicle's wheel-speed sensors, IMU and inverter report."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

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
class SensorSettings:
    """All sensor models (config/sensors.yaml)."""

    wheel_speed: WheelSpeedSensor
    accelerometer: Accelerometer
    motor_torque: TorqueSensor


def load_sensor_settings(path: Path | None = None) -> SensorSettings:
    """Load ``config/sensors.yaml``."""
    path = path or config_file("sensors.yaml")
    return from_mapping(SensorSettings, load_yaml(path), path.name)


class Sensors:
    """Samples the plant with noise from a seeded generator.

    Args:
        settings: noise models.
        seed: seed of the noise (same seed, same noise).
    """

    def __init__(self, settings: SensorSettings, seed: int) -> None:
        self.settings = settings
        self.rng = np.random.default_rng(seed)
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
