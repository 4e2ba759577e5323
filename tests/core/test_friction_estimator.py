"""On-board friction estimation from torque balance and slip."""

from __future__ import annotations

import math

import numpy as np
import pytest

from traction_control.control.nmpc import make_model
from traction_control.estimation.friction_estimator import FrictionEstimator
from traction_control.estimation.state import VehicleState
from traction_control.model.plant import Plant
from traction_control.model.tire import (full_mf_force, full_mf_peak_kappa, kappa_to_sigma,
                                         sigma_to_kappa)
from traction_control.sim.loop import PLANT_STEP_S
from traction_control.sim.scenario import load_scenario
from traction_control.sim.sensors import Sensors
from traction_control.sim.stack import VehicleStack


@pytest.fixture(scope="module")
def model(setup):
    return make_model(setup.vehicle, setup.controller)


def _steady_state(model, tire, mu: float, sigma: float, t: float,
                  fz: float = 3400.0) -> VehicleState:
    """A wheel at constant speed transmitting exactly the tyre's force at (sigma, mu)."""
    omega = 12.0
    force = full_mf_force(sigma_to_kappa(sigma), fz, mu, tire)
    torque = force * model.radius * 2.0 / model.gear_ratio
    slip = sigma * omega * model.radius
    return VehicleState(t, omega * model.radius - slip, 3.0 * t, 0.0, omega, omega, slip, slip,
                        sigma, sigma, fz, fz, torque)


def _peak_sigma(tire, mu: float, fz: float = 3400.0) -> float:
    return float(kappa_to_sigma(full_mf_peak_kappa(fz, mu, tire)))


@pytest.mark.parametrize("mu", [0.2, 0.3, 0.6, 1.0])
@pytest.mark.parametrize("where", [0.9, 3.0, 10.0])
def test_recovers_mu_near_and_beyond_the_peak(setup, model, mu: float, where: float) -> None:
    """At 0.9, 3 and 10 times the peak slip (deep spin) the estimate is within 1 %."""
    tire = setup.vehicle.tire
    est = FrictionEstimator(model, tire)
    sigma = min(where * _peak_sigma(tire, mu), 0.9)
    out = None
    for k in range(10):
        out = est.update(_steady_state(model, tire, mu, sigma, 0.005 * k)) or out
    left, right = out
    assert left.mu == pytest.approx(mu, rel=0.01) and right.mu == pytest.approx(mu, rel=0.01)
    assert left.confidence > 0.5


def test_small_slip_tells_nothing(setup, model) -> None:
    """At 10 % of the peak slip the force is nearly the same on every road."""
    tire = setup.vehicle.tire
    est = FrictionEstimator(model, tire)
    sigma = 0.1 * _peak_sigma(tire, 0.6)
    out = None
    for k in range(10):
        out = est.update(_steady_state(model, tire, 0.6, sigma, 0.005 * k)) or out
    assert out[0].confidence < 0.15


def test_standstill_and_garbage_are_not_estimated(setup, model) -> None:
    est = FrictionEstimator(model, setup.vehicle.tire)
    still = VehicleState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 3400, 3400, 200.0)
    assert est.update(still) is None
    out = est.update(VehicleState(0.005, *[0.0] * 9, 3400, 3400, 200.0))
    assert all(math.isnan(e.mu) and e.confidence == 0.0 for e in out)
    assert est.update(VehicleState(0.01, math.nan, *[0.0] * 11)) is None


def test_closed_loop_reads_the_wet_boards(setup) -> None:
    """Driving step-mu with the NMPC, the confident estimates on the boards average
    within 10 % of the true 0.3."""
    sc = load_scenario("step-mu")
    vehicle = sc.vehicle(setup.vehicle)
    plant = Plant(vehicle, sc.road, PLANT_STEP_S, 0.0)
    sensors = Sensors(setup.sensors, sc.seed)
    stack = VehicleStack(vehicle, setup.controller, "nmpc", sc.controller_map, setup.estimator)
    est = FrictionEstimator(stack.controller.model, vehicle.tire)
    pt = vehicle.powertrain
    on_boards = []
    for _ in range(round(sc.duration_s / setup.controller.horizon.step_s)):
        sample = sensors.sample(plant)
        motor = pt.gear_ratio * 0.5 * (plant.omega[0] + plant.omega[1])
        out = stack.step(sample, sc.driver.torque_request(plant.time_s, motor, pt))
        estimates = est.update(out.state)
        if estimates and plant.outputs().mu[1] < 0.5:
            on_boards += [e.mu for e in estimates if e.confidence > 0.5]
        for _ in range(round(setup.controller.horizon.step_s / PLANT_STEP_S)):
            plant.step(out.command.torque_mod)
    assert len(on_boards) > 50
    assert np.mean(on_boards) == pytest.approx(0.3, rel=0.10)
