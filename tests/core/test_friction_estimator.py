"""On-board friction estimation from torque balance and slip."""

from __future__ import annotations

import math

import numpy as np
import pytest

from traction_control.control.nmpc import make_model
from traction_control.estimation.friction_estimator import FrictionEstimator
from traction_control.estimation.state import VehicleState
from traction_control.model.plant import Plant
from traction_control.sim.loop import PLANT_STEP_S
from traction_control.sim.scenario import load_scenario
from traction_control.sim.sensors import Sensors
from traction_control.sim.stack import VehicleStack


@pytest.fixture(scope="module")
def model(setup):
    return make_model(setup.vehicle, setup.controller)


def _steady_state(model, mu: float, sigma: float, t: float, fz: float = 3400.0) -> VehicleState:
    """A wheel at constant speed transmitting exactly the model's force at (sigma, mu)."""
    omega = 12.0
    force = model.mf.force_coefficient(sigma, mu) * fz
    torque = force * model.radius * 2.0 / model.gear_ratio
    slip = sigma * omega * model.radius
    return VehicleState(t, omega * model.radius - slip, 3.0 * t, 0.0, omega, omega, slip, slip,
                        sigma, sigma, fz, fz, torque)


@pytest.mark.parametrize("mu", [0.2, 0.3, 0.6, 1.0])
def test_recovers_mu_near_the_peak(model, mu: float) -> None:
    est = FrictionEstimator(model)
    sigma = 0.9 * model.mf.peak_sigma(mu)
    out = None
    for k in range(10):
        out = est.update(_steady_state(model, mu, sigma, 0.005 * k)) or out
    left, right = out
    assert left.mu == pytest.approx(mu, rel=0.01) and right.mu == pytest.approx(mu, rel=0.01)
    assert left.confidence > 0.5


def test_small_slip_tells_nothing(model) -> None:
    """At 10 % of the peak slip the force is nearly the same on every road."""
    est = FrictionEstimator(model)
    sigma = 0.1 * model.mf.peak_sigma(0.6)
    out = None
    for k in range(10):
        out = est.update(_steady_state(model, 0.6, sigma, 0.005 * k)) or out
    assert out[0].confidence < 0.15


def test_standstill_and_garbage_are_not_estimated(model) -> None:
    est = FrictionEstimator(model)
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
    est = FrictionEstimator(stack.controller.model)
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
