"""The car's anti-lock brakes (``model/antilock.py``): wheels kept turning under a full
pedal on ice and on dry tarmac, no intervention under a light pedal or at walking pace,
and what that leaves the speed estimator on brake-on-ice."""

from __future__ import annotations

import numpy as np
import pytest

from traction_control.errors import ConfigError
from traction_control.friction.map import FrictionMap
from traction_control.model.plant import Plant, true_slip_ratio
from traction_control.params import AntiLock, from_mapping
from traction_control.sim.experiment import Setup, run
from traction_control.sim.scenario import load_scenario

PEAK = 1.21  # the tyre's peak force over mu F_z at its nominal load (vehicle.yaml pDx1)


def brake(setup: Setup, mu: float, speed_mps: float, pedal: float, seconds: float,
          substeps: int = 10) -> tuple[Plant, np.ndarray, np.ndarray]:
    """Brake from ``speed_mps`` with ``pedal`` held: the plant afterwards, and every
    ``substeps`` substeps the four slip ratios and the car's speed."""
    plant = Plant(setup.vehicle, FrictionMap.uniform(mu), initial_speed_mps=speed_mps)
    plant.set_brake(pedal)
    slips, speeds = [], []
    for _ in range(int(round(seconds / plant.dt)) // substeps):
        plant.advance(0.0, substeps)
        slips.append(true_slip_ratio(plant.omega, plant.speed_mps, plant.radius_m))
        speeds.append(plant.speed_mps)
    return plant, np.array(slips), np.array(speeds)


def deceleration(speeds: np.ndarray, dt: float) -> float:
    """Mean deceleration over the second half of a speed series sampled every ``dt`` [m/s^2]."""
    half = speeds.size // 2
    return float((speeds[half] - speeds[-1]) / ((speeds.size - 1 - half) * dt))


@pytest.mark.parametrize("mu", [0.15, 1.0])
def test_a_full_pedal_keeps_every_wheel_turning(setup, setup_without_abs, mu) -> None:
    """From 50 km/h, full pedal at once: the ABS dumps each wheel past ``dump_slip`` and
    gives its torque back, so no wheel stays locked, and the car stops harder than on
    locked wheels (on ice) or as hard as the front tyres allow (on dry tarmac, where
    without ABS only the rear wheels lock)."""
    seconds = 1.0 if mu < 0.5 else 0.6
    plant, slips, speeds = brake(setup, mu, 13.9, 1.0, seconds)
    _, locked_slips, locked_speeds = brake(setup_without_abs, mu, 13.9, 1.0, seconds)
    dt = 10 * plant.dt
    settled = slips[int(0.2 / dt):]  # after the first dump of the sudden pedal
    assert np.all(settled > -0.5), settled.min(axis=0)
    assert np.all(np.mean(settled, axis=0) > -0.2)
    assert plant.antilock.cycles >= (4 if mu < 0.5 else 2)  # on dry tarmac the rear only
    decel, locked = deceleration(speeds, dt), deceleration(locked_speeds, dt)
    assert decel < PEAK * mu * 9.81
    if mu < 0.5:
        assert np.all(locked_slips[-1] < -0.99) and decel > 1.2 * locked
    else:
        assert np.all(locked_slips[-1][2:] < -0.9) and decel > 0.98 * locked
        assert np.all(slips[:, 2:] > -0.2)  # the rear wheels: caught within -0.05 of dump_slip


def test_a_light_pedal_or_walking_pace_leaves_the_brakes_alone(setup, setup_without_abs) -> None:
    """Pedal 0.3 on dry tarmac: no wheel passes ``dump_slip``, the ABS never intervenes and
    the car brakes exactly as without it (to the bit, though one plant takes its substeps
    one at a time and the other in batches). Below ``min_speed_mps`` the pedal acts
    directly and locks the wheels on ice."""
    light, _, _ = brake(setup, 1.0, 13.9, 0.3, 1.0)
    plain, _, _ = brake(setup_without_abs, 1.0, 13.9, 0.3, 1.0)
    assert light.antilock.cycles == 0 and not light.antilock.intervening
    np.testing.assert_array_equal(light.y, plain.y)
    np.testing.assert_array_equal(light.brake_torques_nm, setup.vehicle.brakes.torques_nm(0.3))
    slow, slips, _ = brake(setup, 0.15, 1.2, 1.0, 0.3)
    assert slow.antilock.cycles == 0 and np.all(slips[-1] < -0.9)


def test_the_abs_lets_go_when_the_pedal_is_released(setup) -> None:
    plant, _, _ = brake(setup, 0.15, 13.9, 1.0, 0.5)
    assert plant.antilock.cycles > 0
    plant.set_brake(0.0)
    plant.advance(0.0, 400)  # 0.2 s: the wheels spin up
    assert not plant.antilock.intervening
    np.testing.assert_array_equal(plant.brake_torques_nm, np.zeros(4))
    assert np.all(np.abs(true_slip_ratio(plant.omega, plant.speed_mps, plant.radius_m)) < 0.02)


def test_thresholds_in_the_wrong_order_are_refused() -> None:
    settings = {"enabled": True, "dump_slip": -0.05, "apply_slip": -0.15,
                "dump_rate_per_s": 10.0, "apply_rate_per_s": 3.0, "min_speed_mps": 1.5}
    with pytest.raises(ConfigError, match="dump_slip=-0.05 must be below apply_slip=-0.15"):
        from_mapping(AntiLock, settings, "vehicle.yaml: brakes.antilock")
    with pytest.raises(ConfigError, match=r"brakes.antilock.dump_slip=0.1 outside \[-0.9, -0.01\]"):
        from_mapping(AntiLock, settings | {"dump_slip": 0.1}, "vehicle.yaml: brakes.antilock")


def test_brake_on_ice_with_abs_leaves_the_estimate_close(setup, setup_without_abs) -> None:
    """brake-on-ice (full pedal from 50 km/h on mu 0.15 for 1.5 s): with the car's ABS the
    free rear wheels keep turning, so the speed estimator, which follows them, is low by
    their slip only, and the position estimate, which the preview is sampled at, stays
    within 3 m of the truth (without ABS the locked wheels drag both down: 21 m lost)."""
    scenario = load_scenario("brake-on-ice")
    results = {}
    for name, chosen in (("abs", setup), ("locked", setup_without_abs)):
        trace = run(chosen, scenario, "preview").trace
        results[name] = (trace, trace["position_est_m"][-1] - trace["position_m"][-1])
    trace, position_error = results["abs"]
    t = trace["time_s"]
    braking = (t > 0.5) & (t < 2.0)
    assert np.all(trace["slip_fr"][braking] > -0.5)
    assert abs(position_error) < 3.0 and abs(results["locked"][1]) > 15.0
    assert np.max(np.abs(trace["speed_est_mps"] - trace["speed_mps"])[t > 2.5]) < 0.05
    drop = trace["speed_mps"][t <= 0.8][-1] - trace["speed_mps"][t <= 2.0][-1]
    assert drop / 1.2 > 0.8 * 0.15 * 9.81  # near the tyre's peak, above the sliding 0.6 mu g
