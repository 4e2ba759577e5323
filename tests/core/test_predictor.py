"""Delay compensation (21): with model and plant equal, the prediction is exact."""

from __future__ import annotations

import collections
import dataclasses

import numpy as np
import pytest

from traction_control.control.nmpc import make_model
from traction_control.control.predictor import DelayPredictor, delay_steps
from traction_control.estimation.state import VehicleState
from traction_control.model.integrators import substep_function
from traction_control.model.internal import P, X
from traction_control.sim.stack import predicts_over_delay

H = 1e-3


class ModelPlant:
    """A plant that IS the internal model, with a pure delay on the torque command."""

    def __init__(self, model, delay_steps: int) -> None:
        self.step_fn = substep_function(model, H, "ros2")
        self.x = np.zeros(X.size)
        self.queue = collections.deque([0.0] * delay_steps)
        self.p = np.array([0.3, 0.3, 0.04, 0.04, 3500.0, 3500.0])

    def advance(self, command: float) -> None:
        self.queue.append(command)
        delayed = self.queue.popleft()
        self.x = np.asarray(self.step_fn(self.x, [delayed, 0.0, 0.0], self.p)).ravel()


def _state(x: np.ndarray, t: float, radius: float) -> VehicleState:
    speed = x[X.omega_fl] * radius - x[X.slip_speed_fl]
    return VehicleState(t, speed, 0.0, 0.0, x[X.omega_fl], x[X.omega_fr], x[X.slip_speed_fl],
                        x[X.slip_speed_fr], 0.0, 0.0, 3500.0, 3500.0, x[X.torque])


@pytest.mark.parametrize("delay_s", [0.02, 0.06])
def test_prediction_equals_the_plant_when_they_coincide(setup, delay_s: float) -> None:
    model = make_model(setup.vehicle, setup.controller)
    steps = round(delay_s / H)
    plant = ModelPlant(model, steps)
    predictor = DelayPredictor(model, delay_s, H, "ros2")
    rng = np.random.default_rng(0)
    ts = 0.005
    commands = rng.uniform(0.0, 212.0, 40)
    history = []  # (time, prediction)
    compared = 0
    for k, cmd in enumerate(commands):
        t = k * ts
        state = _state(plant.x, t, model.radius)
        pred = predictor.predict(state, np.array([0.3, 0.3]), np.array([0.04, 0.04]))
        history.append((t, pred))
        predictor.record_command(t, float(cmd))
        for _ in range(round(ts / H)):
            plant.advance(float(cmd))
        # compare predictions that have come due
        for t_pred, p in history:
            if abs(t_pred + delay_s - (k + 1) * ts) < 1e-12:
                assert np.allclose(p.x_phys, plant.x[:5], rtol=1e-9, atol=1e-9)
                compared += 1
    assert compared >= len(commands) - round(delay_s / ts) - 1


def test_no_delay_returns_the_state(setup) -> None:
    model = make_model(setup.vehicle, setup.controller)
    predictor = DelayPredictor(model, 0.0, H)
    state = VehicleState(1.0, 3.0, 1.0, 0.0, 11.0, 12.0, 0.2, 0.5, 0.0, 0.0, 3500, 3500, 90.0)
    pred = predictor.predict(state, np.array([1.0, 1.0]), np.array([0.1, 0.1]))
    assert np.array_equal(pred.x_phys, [90.0, 11.0, 12.0, 0.2, 0.5])
    assert np.array_equal(pred.e_int_increment, [0.0, 0.0]) and pred.dt_delay == 0.0
    assert P.size == 6
    # so it needs no friction (the graph's predictor then does not wait for the preview)
    assert not predictor.needs_friction
    alone = predictor.predict(state)
    assert np.array_equal(alone.x_phys, pred.x_phys)
    assert np.array_equal(alone.e_int_increment, pred.e_int_increment)


def test_whether_the_predictor_needs_friction_follows_its_integration_steps(setup) -> None:
    model = make_model(setup.vehicle, setup.controller)
    state = VehicleState(1.0, 3.0, 1.0, 0.0, 11.0, 12.0, 0.2, 0.5, 0.0, 0.0, 3500, 3500, 90.0)
    for delay_s, steps in ((0.0, 0), (0.4 * H, 0), (0.6 * H, 1), (0.04, 40)):
        assert delay_steps(delay_s, H) == steps
        predictor = DelayPredictor(model, delay_s, H)
        assert predictor.needs_friction == (steps > 0) and predictor.steps == steps
    with pytest.raises(ValueError, match="mu_now and sigma_ref_now are needed"):
        predictor.predict(state)
    # the graph's topology and the node decide alike (sim.stack.predicts_over_delay)
    vehicle = setup.vehicle
    delayed = dataclasses.replace(vehicle, powertrain=dataclasses.replace(
        vehicle.powertrain, delay_s=0.04))
    assert predicts_over_delay("preview", delayed, setup.controller)
    assert not predicts_over_delay("preview-nocomp", delayed, setup.controller)
    assert not predicts_over_delay("preview", dataclasses.replace(vehicle, powertrain=(
        dataclasses.replace(vehicle.powertrain, delay_s=0.0))), setup.controller)
