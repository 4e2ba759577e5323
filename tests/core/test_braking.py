"""Braking (no ABS): the driver's brake pedal, the plant's brakes and the speed estimator
carrying V on the accelerometer while the free wheels lock (scenario brake-on-ice)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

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
        braking) -> None:
    t = braking["time_s"]
    error = braking["speed_est_mps"] - braking["speed_mps"]
    locked = (t > 0.8) & (t < 2.0)
    assert np.all(np.abs(braking["omega_rl_radps"][locked] * 0.29) < 0.1)  # truly locked
    assert np.max(np.abs(error)) < 0.15
    assert np.max(np.abs(error[t > 2.5])) < 0.02  # the wheels are fused again
    position_error = braking["position_est_m"] - braking["position_m"]
    assert np.max(np.abs(position_error)) < 0.3  # what the preview is sampled at
    assert np.all(braking["torque_mod_nm"][t >= 0.5] == 0.0)  # the driver asks for none


def test_without_the_gate_the_locked_wheels_drag_the_estimate_to_zero(setup) -> None:
    ungated = dataclasses.replace(setup, estimator=dataclasses.replace(
        setup.estimator, wheel_gate_mps=100.0, wheel_gate_sigmas=100.0,
        wheel_accel_gate_mps2=1000.0))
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
