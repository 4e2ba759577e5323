"""Braking (no ABS): the driver's brake pedal, the plant's brakes and the speed estimator
carrying V on the accelerometer while the free wheels lock (scenario brake-on-ice)."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from traction_control.analysis.trace import Trace
from traction_control.errors import ConfigError
from traction_control.estimation.speed import SensorSample, SpeedEstimator
from traction_control.friction.map import FrictionMap
from traction_control.model.plant import Plant, true_slip_ratio
from traction_control.params import from_mapping, load_yaml
from traction_control.paths import scenario_file
from traction_control.sim.driver import DriverProfile
from traction_control.sim.experiment import Setup, run
from traction_control.sim.scenario import Scenario, load_scenario, parse_scenario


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


def test_full_pedal_locks_every_wheel_on_ice_and_the_rear_on_dry(setup) -> None:
    ice, decel_ice = full_brake(setup, 0.15, 1.0)
    r = ice.radius_m
    assert np.all(np.abs(ice.omega * r) < 0.1)  # locked (they creep at a few cm/s)
    assert 0.8 < decel_ice < 0.15 * 9.81  # sliding friction is below the peak
    dry, decel_dry = full_brake(setup, 1.0, 0.6)
    slip = dry.omega * r / dry.speed_mps - 1.0
    assert np.all(slip[:2] > -0.3) and np.all(slip[2:] < -0.9)  # front rolls, rear locked
    assert decel_dry > 7.0
    with pytest.raises(ValueError, match="brake pedal 1.5 outside"):
        dry.set_brake(1.5)


@pytest.fixture(scope="module")
def braking_run(setup):
    """The brake-on-ice scenario in process with the preview controller."""
    return run(setup, load_scenario("brake-on-ice"), "preview")


@pytest.fixture(scope="module")
def braking(braking_run):
    """Its trace."""
    return braking_run.trace


def test_the_controller_solves_every_step_with_the_wheels_locked(braking_run) -> None:
    """Locked front wheels (slip speed -V, omega 0) are far from any traction state: the
    solver still returns on every step, with the driver's zero torque."""
    assert braking_run.solver_failures == 0
    assert np.all(np.isfinite(braking_run.trace["torque_mod_nm"]))


def test_the_estimator_carries_the_speed_through_a_lock_and_takes_the_wheels_back(
        braking, setup) -> None:
    t = braking["time_s"]
    error = braking["speed_est_mps"] - braking["speed_mps"]
    locked = (t > 0.8) & (t < 2.0)
    assert np.all(np.abs(braking["omega_rl_radps"][locked] * 0.29) < 0.1)  # truly locked
    assert np.max(np.abs(error)) < 0.15
    # released at 2 s, the wheels spin back up and roll with the car again; the estimator
    # fuses them a window late, and within two windows the estimate is on them
    rolling = np.abs(braking["omega_rl_radps"] * 0.29 - braking["speed_mps"]) < 0.01
    rolls_from = t[(t > 2.0) & rolling][0]
    assert rolls_from < 2.6
    assert np.max(np.abs(error[t >= rolls_from + 2 * setup.estimator.wheel_window_s])) < 0.02
    position_error = braking["position_est_m"] - braking["position_m"]
    assert np.max(np.abs(position_error)) < 0.3  # what the preview is sampled at
    assert np.all(braking["torque_mod_nm"][t >= 0.5] == 0.0)  # the driver asks for none


def test_without_the_gate_the_locked_wheels_drag_the_estimate_to_zero(setup) -> None:
    ungated = dataclasses.replace(setup, estimator=dataclasses.replace(
        setup.estimator, wheel_gate_mps=100.0, wheel_gate_sigmas=100.0,
        wheel_consistency_mps=10.0))
    trace = run(ungated, load_scenario("brake-on-ice"), "preview").trace
    t = trace["time_s"]
    assert np.max(np.abs(trace["speed_est_mps"] - trace["speed_mps"])[t < 2.0]) > 10.0


def test_a_locked_wheel_slips_minus_one_and_a_driven_one_by_eq_9() -> None:
    slip = true_slip_ratio(np.array([0.0, 10.0 / 0.29, 12.0 / 0.29, 1e-4]), 10.0, 0.29)
    np.testing.assert_allclose(slip, [-1.0, 0.0, 2.0 / 12.0, (1e-4 * 0.29 - 10.0) / 10.0])
    assert true_slip_ratio(np.array([1e-3]), 0.0, 0.29).tolist() == [0.0]  # both at rest


def test_the_brake_on_ice_trace_reads_locked_wheels_as_minus_one(braking) -> None:
    t = braking["time_s"]
    locked = (t > 0.8) & (t < 2.0)
    assert np.all(braking["slip_fr"] >= -1.0)
    assert np.all(braking["slip_fr"][locked] < -0.99)


def brake_variant(**driver: float) -> Scenario:
    """brake-on-ice with other brake timing (and ``duration_s``, ``initial_speed_mps``)."""
    data = copy.deepcopy(load_yaml(scenario_file("brake-on-ice")))
    for key in ("duration_s", "initial_speed_mps"):
        if key in driver:
            data[key] = driver.pop(key)
    data["driver"].update(driver)
    return parse_scenario(data, "brake-variant")


def speed_error(setup: Setup, scenario: Scenario) -> tuple[np.ndarray, np.ndarray, Trace]:
    """(time [s], estimated minus true speed [m/s], trace) of a preview run."""
    trace = run(setup, scenario, "preview").trace
    return trace["time_s"], trace["speed_est_mps"] - trace["speed_mps"], trace


@pytest.mark.parametrize("release_s", [3.0, 5.0])
def test_wheels_rolling_again_after_a_long_lock_are_taken_back(setup, release_s) -> None:
    """A spinning-up wheel overshoots V; fusing that peak once left the filter refusing the
    rolling wheels for up to 2 s (the first wheel gates)."""
    t, error, trace = speed_error(setup, brake_variant(brake_release_s=release_s,
                                                       duration_s=release_s + 1.5))
    rolling = np.abs(trace["omega_rl_radps"] * 0.29 - trace["speed_mps"]) < 0.01
    rolls_from = t[(t > release_s) & rolling][0]
    assert np.max(np.abs(error)) < 0.1
    assert np.max(np.abs(error[t >= rolls_from + 2 * setup.estimator.wheel_window_s])) < 0.02


def test_a_slow_brake_ramp_does_not_teach_the_filter_a_bias(setup) -> None:
    """Over a 1 s ramp the rear wheels slip more and more before they lock; the first gates
    let the bias absorb that (0.55 m/s of error by the release)."""
    _, error, _ = speed_error(setup, brake_variant(brake_ramp_s=1.0, brake_release_s=6.0,
                                                   duration_s=6.0))
    assert np.max(np.abs(error)) < 0.2


def test_wheels_locked_down_to_standstill_are_never_taken_back(setup) -> None:
    """From 29 km/h on ice, full pedal held until the car stops (about 8 s): the first gates
    fused the locked wheel (0.04 m/s) at 1.3 m/s once the estimate had grown uncertain."""
    t, error, trace = speed_error(setup, brake_variant(initial_speed_mps=8.0,
                                                       brake_release_s=3600.0,
                                                       duration_s=10.0))
    moving = trace["speed_mps"] > 0.05
    assert not moving[-1]  # it stopped
    assert np.max(np.abs(error[moving])) < 0.3


def drive(estimator: SpeedEstimator, times: np.ndarray, speed, wheel, accel,
          seed: int = 1) -> np.ndarray:
    """Feed synthetic samples: car speed ``speed(t)`` [m/s] with acceleration ``accel(t)``
    [m/s^2], rear wheels at ``wheel(t, V)`` [m/s]; returns the estimates [m/s]."""
    rng = np.random.default_rng(seed)
    radius = estimator.radius
    out = []
    for t in times:
        v = speed(t)
        omega = np.array([v, v, wheel(t, v), wheel(t, v)]) / radius + rng.normal(0, 0.02, 4)
        estimator.update(SensorSample(float(t), omega, accel(t) + rng.normal(0, 0.05), 0.0))
        out.append(estimator.speed_mps)
    return np.array(out)


def test_rolling_backwards_a_locking_wheel_is_not_fused(setup) -> None:
    """Reversing at 3 m/s, braking at 1 m/s^2 with the rear wheels locked from 0.5 s: in
    the direction of travel they are slow, not fast."""
    estimator = SpeedEstimator(setup.vehicle, setup.estimator, -3.0)
    times = np.arange(0.0, 2.0, 0.005)

    def speed(t):
        return -3.0 + max(0.0, t - 0.5)
    estimate = drive(estimator, times, speed, lambda t, v: v if t < 0.5 else 0.0,
                     lambda t: 0.0 if t < 0.5 else 1.0)
    truth = np.array([speed(t) for t in times])
    assert np.max(np.abs(estimate - truth)[times > 0.5]) < 0.05
    assert estimator.gated > 250


def test_irregular_sample_times_do_not_distrust_rolling_wheels(setup) -> None:
    """One sample in ten 1 ms after the last instead of 5 ms (a per-sample acceleration test
    gated 38 % of those)."""
    estimator = SpeedEstimator(setup.vehicle, setup.estimator, 10.0)
    times = np.cumsum([0.001 if k % 10 == 5 else 0.005 for k in range(4000)])
    drive(estimator, times, lambda t: 10.0, lambda t, v: v, lambda t: 0.0)
    assert estimator.gated == 0


def test_a_grade_coming_up_does_not_lock_the_wheels_out(setup) -> None:
    """The accelerometer reads 1 m/s^2 more from 5 s on (a 10 % grade, or an offset): the
    wheels fail the accelerometer test while the bias is wrong, so they are taken back as
    new once steady, and the bias learnt again (the first gates drifted 34 m/s in 60 s)."""
    estimator = SpeedEstimator(setup.vehicle, setup.estimator, 10.0)
    times = np.arange(0.0, 15.0, 0.005)
    estimate = drive(estimator, times, lambda t: 10.0, lambda t, v: v,
                     lambda t: 1.0 if t >= 5.0 else 0.0)
    assert np.max(np.abs(estimate - 10.0)[times > 6.5]) < 0.05
    assert estimator.bias_mps2 == pytest.approx(1.0, abs=0.1)


def test_one_rear_wheel_locked_is_no_reference(setup) -> None:
    """The rear-left wheel locked, the right one rolling: their mean changes steadily at
    half the car's deceleration, but the two disagree, so they are never taken back (the
    first gates read V/2 after 1 s)."""
    estimator = SpeedEstimator(setup.vehicle, setup.estimator, 12.0)
    times = np.arange(0.0, 6.0, 0.005)

    def speed(t):
        return 12.0 - 0.7 * max(0.0, t - 1.0)
    radius = estimator.radius
    rng = np.random.default_rng(3)
    estimate = []
    for t in times:
        v = speed(t)
        omega = np.array([v, v, 0.0 if t >= 1.0 else v, v]) / radius + rng.normal(0, 0.02, 4)
        accel = (-0.7 if t >= 1.0 else 0.0) + rng.normal(0, 0.05)
        estimator.update(SensorSample(float(t), omega, accel, 0.0))
        estimate.append(estimator.speed_mps)
    truth = np.array([speed(t) for t in times])
    assert np.max(np.abs(np.array(estimate) - truth)) < 0.1


@pytest.mark.parametrize("initial_error,knock", [(2.0, 0.0), (-1.0, 0.0), (0.0, 100.0)])
def test_a_wrong_start_or_a_knock_at_rest_is_soon_undone(setup, initial_error, knock) -> None:
    """An initial speed 2 m/s high or 1 m/s low; or, at rest, the accelerometer knocked
    (100 m/s^2 for 5 ms at 2 s): the first gates kept such errors for 1-12 s."""
    estimator = SpeedEstimator(setup.vehicle, setup.estimator, initial_error)
    times = np.arange(0.0, 5.0, 0.005)
    estimate = drive(estimator, times, lambda t: 0.0, lambda t, v: v,
                     lambda t: knock if 2.0 <= t < 2.005 - 1e-9 else 0.0)
    assert np.max(np.abs(estimate)[(times > 0.2) & (times < 2.0)]) < 0.05
    assert np.max(np.abs(estimate)[times > 2.7]) < 0.05
