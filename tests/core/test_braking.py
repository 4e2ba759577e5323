"""Braking: the driver's brake pedal, the plant's brakes and, without the car's ABS, locked
wheels; and the speed estimator's cases that any braking design must keep (the ABS itself:
``test_antilock.py``)."""

from __future__ import annotations

import numpy as np
import pytest

from traction_control.errors import ConfigError
from traction_control.estimation.gnss_speed import GnssSpeed
from traction_control.estimation.speed import SensorSample, SpeedEstimator
from traction_control.friction.map import FrictionMap
from traction_control.model.plant import Plant, true_slip_ratio
from traction_control.params import from_mapping
from traction_control.sim.driver import DriverProfile
from traction_control.sim.experiment import Setup, run
from traction_control.sim.scenario import load_scenario


def test_the_driver_lifts_off_brakes_and_releases() -> None:
    driver = from_mapping(DriverProfile, {"pedal": 0.5, "start_s": 0.0, "ramp_s": 0.0,
                                          "brake_pedal": 0.8, "brake_start_s": 1.0,
                                          "brake_ramp_s": 0.2, "brake_release_s": 2.0}, "d")
    assert [driver.pedal_at(t) for t in (0.5, 1.0, 2.5)] == [0.5, 0.0, 0.0]
    assert [driver.brake_at(t) for t in (0.5, 1.0, 1.1, 1.5, 2.0)] == pytest.approx(
        [0.0, 0.0, 0.4, 0.8, 0.0])
    never = from_mapping(DriverProfile, {"pedal": 1.0, "start_s": 0.0, "ramp_s": 0.1}, "d")
    assert never.brake_at(100.0) == 0.0 and never.pedal_at(100.0) == 1.0


@pytest.mark.parametrize("driver,message", [
    ({"brake_pedal": 0.5}, "brake_pedal=0.5 needs brake_start_s"),
    ({"brake_pedal": 0.5, "brake_start_s": 2.0, "brake_release_s": 1.0},
     "brake_release_s=1.0 must come after brake_start_s=2.0")])
def test_a_brake_profile_that_never_brakes_is_refused(driver, message) -> None:
    with pytest.raises(ConfigError, match=message):
        from_mapping(DriverProfile, {"pedal": 1.0, "start_s": 0.0, "ramp_s": 0.0, **driver}, "d")


def full_brake(setup: Setup, mu: float, seconds: float) -> tuple[Plant, float]:
    """From 50 km/h, the brake pedal fully down: the plant after ``seconds`` and its mean
    deceleration over the last half [m/s^2]."""
    plant = Plant(setup.vehicle, FrictionMap.uniform(mu), initial_speed_mps=13.9)
    plant.set_brake(1.0)
    steps = int(seconds / plant.dt)
    plant.advance(0.0, steps // 2)
    speed_half = plant.speed_mps
    plant.advance(0.0, steps - steps // 2)
    return plant, (speed_half - plant.speed_mps) / (seconds / 2)


def test_without_abs_full_pedal_locks_every_wheel_on_ice_and_the_rear_on_dry(
        setup_without_abs) -> None:
    ice, decel_ice = full_brake(setup_without_abs, 0.15, 1.0)
    r = ice.radius_m
    assert np.all(np.abs(ice.omega * r) < 0.1)  # locked (they creep at a few cm/s)
    assert np.all(true_slip_ratio(ice.omega, ice.speed_mps, r) < -0.99)
    assert 0.8 < decel_ice < 0.15 * 9.81  # sliding friction is below the peak
    dry, decel_dry = full_brake(setup_without_abs, 1.0, 0.6)
    slip = dry.omega * r / dry.speed_mps - 1.0
    assert np.all(slip[:2] > -0.3) and np.all(slip[2:] < -0.9)  # front rolls, rear locked
    assert decel_dry > 7.0
    with pytest.raises(ValueError, match="brake pedal 1.5 outside"):
        dry.set_brake(1.5)


@pytest.fixture(scope="module")
def braking_run(setup_without_abs):
    """The brake-on-ice scenario in process with the preview controller, without ABS."""
    return run(setup_without_abs, load_scenario("brake-on-ice"), "preview")


@pytest.fixture(scope="module")
def braking(braking_run):
    """Its trace."""
    return braking_run.trace


def test_the_controller_solves_every_step_with_the_wheels_locked(braking_run) -> None:
    """Locked front wheels (slip speed -V, omega 0) are far from any traction state: the
    solver still returns on every step, with the driver's zero torque."""
    assert braking_run.solver_failures == 0
    assert np.all(np.isfinite(braking_run.trace["torque_mod_nm"]))


def test_a_locked_wheel_slips_minus_one_and_a_driven_one_by_eq_9() -> None:
    slip = true_slip_ratio(np.array([0.0, 10.0 / 0.29, 12.0 / 0.29, 1e-4]), 10.0, 0.29)
    np.testing.assert_allclose(slip, [-1.0, 0.0, 2.0 / 12.0, (1e-4 * 0.29 - 10.0) / 10.0])
    assert true_slip_ratio(np.array([1e-3]), 0.0, 0.29).tolist() == [0.0]  # both at rest


def test_the_brake_on_ice_trace_without_abs_reads_locked_wheels_as_minus_one(braking) -> None:
    t = braking["time_s"]
    locked = (t > 0.8) & (t < 2.0)
    assert np.all(braking["slip_fr"] >= -1.0)
    assert np.all(braking["slip_fr"][locked] < -0.99)


def drive(estimator: SpeedEstimator, times: np.ndarray, speed, wheel, accel,
          seed: int = 1, gnss: bool = False) -> np.ndarray:
    """Feed synthetic samples: car speed ``speed(t)`` [m/s] with acceleration ``accel(t)``
    [m/s^2], rear wheels at ``wheel(t, V)`` [m/s], and with ``gnss`` a GNSS speed of the
    car's (0.05 m/s noise) every 0.1 s; returns the estimates [m/s]."""
    rng = np.random.default_rng(seed)
    radius = estimator.radius
    out, next_fix = [], 0.0
    for t in times:
        v = speed(t)
        if gnss and t >= next_fix:
            estimator.add_speed(GnssSpeed(float(t), v + rng.normal(0, 0.05), 0.05**2))
            next_fix += 0.1
        omega = np.array([v, v, wheel(t, v), wheel(t, v)]) / radius + rng.normal(0, 0.02, 4)
        estimator.update(SensorSample(float(t), omega, accel(t) + rng.normal(0, 0.05), 0.0))
        out.append(estimator.speed_mps)
    return np.array(out)


# The speed estimator is the plain Kalman filter: it fuses the rear wheels always, so under
# a wheel lock (no ABS) it follows them down (README, "The vehicle"). Three designs that left the
# wheels out while braking were each found worse than it in some plausible case; the tests
# below are the cases where the plain filter is right, and any such design must keep them.

@pytest.mark.parametrize("gnss", [False, True], ids=["plain", "gnss"])
def test_irregular_sample_times_do_no_harm(setup, gnss) -> None:
    """One sample in ten 1 ms after the last instead of 5 ms (a per-sample wheel
    acceleration test left 38 % of those out)."""
    estimator = SpeedEstimator(setup.vehicle, setup.estimator, 10.0)
    times = np.cumsum([0.001 if k % 10 == 5 else 0.005 for k in range(4000)])
    estimate = drive(estimator, times, lambda t: 10.0, lambda t, v: v, lambda t: 0.0,
                     gnss=gnss)
    assert np.max(np.abs(estimate - 10.0)[times > 0.2]) < 0.02


@pytest.mark.parametrize("gnss", [False, True], ids=["plain", "gnss"])
def test_a_grade_coming_up_is_learnt_as_bias(setup, gnss) -> None:
    """The accelerometer reads 1 m/s^2 more from 5 s on (a 10 % grade, or an offset): the
    filter learns it as bias (a design that distrusted wheels disagreeing with the
    accelerometer drifted 34 m/s in 60 s)."""
    estimator = SpeedEstimator(setup.vehicle, setup.estimator, 10.0)
    times = np.arange(0.0, 15.0, 0.005)
    estimate = drive(estimator, times, lambda t: 10.0, lambda t, v: v,
                     lambda t: 1.0 if t >= 5.0 else 0.0, gnss=gnss)
    assert np.max(np.abs(estimate - 10.0)[times > 5.2]) < 0.05
    assert estimator.bias_mps2 == pytest.approx(1.0, abs=0.1)


@pytest.mark.parametrize("gnss", [False, True], ids=["plain", "gnss"])
@pytest.mark.parametrize("initial_error,knock", [(2.0, 0.0), (-1.0, 0.0), (0.0, 100.0)])
def test_a_wrong_start_or_a_knock_at_rest_is_soon_undone(setup, initial_error, knock,
                                                          gnss) -> None:
    """An initial speed 2 m/s high or 1 m/s low; or, at rest, the accelerometer knocked
    (100 m/s^2 for 5 ms at 2 s): gated designs kept such errors for 1-14 s."""
    estimator = SpeedEstimator(setup.vehicle, setup.estimator, initial_error)
    times = np.arange(0.0, 5.0, 0.005)
    estimate = drive(estimator, times, lambda t: 0.0, lambda t, v: v,
                     lambda t: knock if 2.0 <= t < 2.005 - 1e-9 else 0.0, gnss=gnss)
    assert np.max(np.abs(estimate)[(times > 0.2) & (times < 2.0)]) < 0.05
    assert np.max(np.abs(estimate)[times > 2.7]) < 0.05
