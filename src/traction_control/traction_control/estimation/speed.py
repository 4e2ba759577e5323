"""Vehicle speed and position from the undriven rear wheels fused with the accelerometer.

A two-state Kalman filter on x = [V, b] (speed [m/s], accelerometer bias [m/s^2]):

    predict:  V <- V + T_s (a_meas - b),  b <- b
    update:   z = R (omega_RL + omega_RR) / 2  (the free rear wheels roll at about V)

The update takes each wheel sample ``wheel_window_s`` late, once the wheels' behaviour
after it is known, and only while
:class:`~traction_control.estimation.wheel_reference.WheelReference` trusts them (counted in
``gated`` otherwise: braking slip, a lock). The estimate of now is that lagged filter's,
carried forward over the window on the bias-corrected accelerometer.

Position S integrates V (trapezoidal). Front slip speeds follow eq. (10) and slip
ratios eq. (9); vertical front loads come from the static load and the load transfer
m a h / L at the estimated acceleration, passed through the first-order lag of the
suspension's pitch that the vehicle file gives (the load moves only as the body pitches).
"""

from __future__ import annotations

import collections
import dataclasses
import math
from pathlib import Path

import numpy as np

from traction_control.estimation.state import VehicleState
from traction_control.estimation.wheel_reference import WheelReference
from traction_control.params import VehicleParams, bounded, from_mapping, load_yaml, register
from traction_control.paths import config_file


INITIAL_BIAS_STD_MPS2 = 0.05
"""The accelerometer bias's standard deviation before the filter has learnt it [m/s^2]."""
RELEARN_BIAS_STD_MPS2 = 1.0
"""... and when the wheels are taken back as new: the bias may be what went wrong (a grade
of 10 % reads 1 m/s^2 on the accelerometer) [m/s^2]."""


@register
@dataclasses.dataclass(frozen=True)
class EstimatorSettings:
    """Noise model of the Kalman filter (config/estimator.yaml)."""

    accel_noise_std_mps2: float = bounded(1e-4, 100.0, "process noise [m/s^2]")
    bias_walk_std_mps2_sqrt_s: float = bounded(0.0, 10.0, "bias random walk [m/s^2/sqrt(s)]")
    speed_meas_std_mps: float = bounded(1e-5, 10.0, "measurement noise [m/s]")
    wheel_gate_mps: float = bounded(0.0, 10.0, "rear wheels slower than V by more than "
                                    "this are distrusted [m/s]")
    wheel_gate_sigmas: float = bounded(1.0, 100.0, "... unless within this many standard "
                                       "deviations of the innovation [-]")
    wheel_window_s: float = bounded(0.01, 10.0, "a wheel sample is fused this late, once "
                                    "the wheels after it are known [s]")
    wheel_consistency_mps: float = bounded(0.0001, 10.0, "from a sample to now, the wheels' "
                                           "speed change may depart from the "
                                           "accelerometer's by this [m/s]")
    wheel_settle_s: float = bounded(0.0, 60.0, "distrusted wheels steady this long are "
                                    "taken back as new [s]")
    wheel_rolling_mps: float = bounded(0.0, 100.0, "steady wheels turn at this speed or "
                                       "more [m/s]")
    wheel_spread_mps: float = bounded(0.0, 100.0, "steady rear wheels differ by this at "
                                      "most [m/s]")
    wheel_rest_accel_mps2: float = bounded(0.0, 10.0, "wheels slower than wheel_rolling_mps "
                                           "are steady (at rest, not locked) while the "
                                           "accelerometer reads less than this [m/s^2]")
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
        # x = [V, b] of the lagged filter and its symmetric covariance [[p_vv, p_vb],
        # [p_vb, p_bb]] as scalars: at this size NumPy's per-call cost is most of the time
        self._lag_speed, self.bias_mps2 = float(initial_speed_mps), 0.0
        self._p_vv, self._p_vb, self._p_bb = 0.01, 0.0, INITIAL_BIAS_STD_MPS2**2
        # the samples not yet fused (time, dt, accelerometer, z, the rear wheels' spread)
        # and their sums of dt x a, dt; the fused ones of the last window (time, z)
        self._pending: collections.deque[tuple[float, float, float, float, float]] = \
            collections.deque()
        self._fused: collections.deque[tuple[float, float]] = collections.deque()
        self._pending_adt = self._pending_dt = 0.0
        self.speed_mps = float(initial_speed_mps)  # the estimate of now [m/s]
        self.position_m = 0.0
        self.load_accel_mps2 = 0.0  # acceleration as the load transfer sees it (pitch lag)
        self._last_time: float | None = None
        self._last_accel: float | None = None  # the last sample's accelerometer [m/s^2]
        self.rejected = 0
        self.gated = 0  # wheel samples not fused (braking slip, lock)
        self.wheels = WheelReference(settings)

    def _fuse_lagged(self, time_s: float, dt: float, accel_mps2: float, wheel_mps: float,
                     spread_mps: float, now_s: float, wheel_now_mps: float) -> None:
        """Advance the lagged filter by one sample; fuse its wheel speed if trusted (the
        samples still pending are those after it, up to now)."""
        s = self.settings
        if dt > 0.0:  # predict: x <- F x + [dt a, 0], P <- F P F' + Q with F = [[1, -dt], [0, 1]]
            self._lag_speed += dt * (accel_mps2 - self.bias_mps2)
            p_vb = self._p_vb - dt * self._p_bb
            self._p_vv = (self._p_vv - dt * self._p_vb) - dt * p_vb \
                + (s.accel_noise_std_mps2 * dt) ** 2
            self._p_vb = p_vb
            self._p_bb += s.bias_walk_std_mps2_sqrt_s**2 * dt
        innovation = wheel_mps - self._lag_speed
        denominator = self._p_vv + s.speed_meas_std_mps**2
        since = (wheel_now_mps - wheel_mps) \
            - (self._pending_adt - self.bias_mps2 * self._pending_dt)
        shortfall = -innovation if self._lag_speed >= 0.0 else innovation
        was_trusted = self.wheels.trusted
        fuse, as_new = self.wheels.decide(
            time_s, abs(since) <= s.wheel_consistency_mps,
            shortfall <= max(s.wheel_gate_mps, s.wheel_gate_sigmas * math.sqrt(denominator)),
            self._steady(time_s, wheel_mps, spread_mps, now_s, wheel_now_mps,
                         (wheel_now_mps - wheel_mps) - since))
        if not fuse:
            self.gated += 1
            return
        if not was_trusted:  # what built up while distrusted is no lesson for the bias
            self._p_vb = 0.0
        if as_new:  # the estimate drifted: forget how sure it was, and the bias's link to it
            self._p_vv, self._p_vb = max(self._p_vv, innovation**2), 0.0
            self._p_bb = max(self._p_bb, RELEARN_BIAS_STD_MPS2**2)
            denominator = self._p_vv + s.speed_meas_std_mps**2
        # update with z = V: gain K = P[:, 0] / (P_vv + r), P <- P - K P[0, :]
        gain_v, gain_b = self._p_vv / denominator, self._p_vb / denominator
        self._lag_speed += gain_v * innovation
        self.bias_mps2 += gain_b * innovation
        p_vv, p_vb = self._p_vv, self._p_vb
        self._p_vv = p_vv - gain_v * p_vv
        self._p_vb = p_vb - gain_v * p_vb
        self._p_bb -= gain_b * p_vb

    def _steady(self, time_s: float, wheel_mps: float, spread_mps: float, now_s: float,
                wheel_now_mps: float, accel_change_mps: float) -> bool:
        """The wheels roll alike, and their acceleration over the window after the sample
        at ``time_s`` is that over the window before it (no accelerometer involved); or
        they stand, and so does the car (the accelerometer's change over the window after
        the sample, ``accel_change_mps``, is under ``wheel_rest_accel_mps2``)."""
        s = self.settings
        fused = self._fused
        fused.append((time_s, wheel_mps))
        while len(fused) >= 2 and fused[1][0] <= time_s - s.wheel_window_s:
            fused.popleft()
        before_s, before_mps = fused[0]
        if time_s - before_s < s.wheel_window_s - 1e-9 or now_s <= time_s \
                or spread_mps > s.wheel_spread_mps:
            return False
        if abs(wheel_mps) < s.wheel_rolling_mps:  # locked, or at rest
            return (abs(wheel_now_mps) < s.wheel_rolling_mps
                    and abs(accel_change_mps) <= s.wheel_rest_accel_mps2 * (now_s - time_s))
        change = (wheel_now_mps - wheel_mps) / (now_s - time_s) \
            - (wheel_mps - before_mps) / (time_s - before_s)
        return abs(change) * s.wheel_window_s <= s.wheel_consistency_mps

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
        z = self.radius * 0.5 * (omega_rl + omega_rr)
        pending = self._pending
        # the car's acceleration over the interval since the last sample: trapezoidal
        interval_accel = accel_meas if self._last_accel is None \
            else 0.5 * (accel_meas + self._last_accel)
        self._last_accel = accel_meas
        pending.append((sample.time_s, dt, interval_accel, z,
                        self.radius * abs(omega_rl - omega_rr)))
        self._pending_adt += dt * interval_accel
        self._pending_dt += dt
        while pending and pending[0][0] <= sample.time_s - s.wheel_window_s:
            time_i, dt_i, accel_i, z_i, spread_i = pending.popleft()
            self._pending_adt -= dt_i * accel_i
            self._pending_dt -= dt_i
            self._fuse_lagged(time_i, dt_i, accel_i, z_i, spread_i, sample.time_s, z)
        self.speed_mps = (self._lag_speed + self._pending_adt
                          - self.bias_mps2 * self._pending_dt)
        self.position_m += 0.5 * dt * (speed_before + self.speed_mps)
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
