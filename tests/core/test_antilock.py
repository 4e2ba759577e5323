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


def stop(setup: Setup, road: FrictionMap, speed_mps: float = 13.9,
         until_mps: float = 3.0) -> tuple[Plant, np.ndarray]:
    """Full pedal at once from ``speed_mps`` until ``until_mps``: the plant and the slip
    ratios every 5 ms."""
    plant = Plant(setup.vehicle, road, initial_speed_mps=speed_mps)
    plant.set_brake(1.0)
    slips = []
    while abs(plant.speed_mps) > until_mps and plant.time_s < 20.0:
        plant.advance(0.0, 10)
        slips.append(true_slip_ratio(plant.omega, plant.speed_mps, plant.radius_m))
    return plant, np.array(slips)


@pytest.mark.parametrize("mu", [0.15, 0.5, 1.0])
def test_a_full_pedal_stops_near_the_tyres_peak_on_turning_wheels(setup, setup_without_abs,
                                                                   mu) -> None:
    """From 50 km/h to 3 m/s, full pedal at once: the ABS dumps each wheel past
    ``dump_slip`` and builds its torque up again, a few times a second, so no wheel stays
    locked and the car slows at 75 % or more of what the tyres can give (1.21 mu g at
    their peak; on locked wheels on ice about 52 %)."""
    plant, slips = stop(setup, FrictionMap.uniform(mu))
    decel = (13.9 - plant.speed_mps) / plant.time_s
    assert decel > 0.75 * PEAK * mu * 9.81
    settled = slips[40:]  # after the first dump of the sudden pedal
    assert np.all(settled > -0.5), settled.min(axis=0)
    assert np.all(np.mean(settled, axis=0) > -0.2)
    per_wheel_hz = plant.antilock.cycles / plant.time_s / 4
    assert 2.0 < per_wheel_hz < 15.0  # dumps begun, not substeps spent dumping
    if mu < 0.5:
        locked, _ = stop(setup_without_abs, FrictionMap.uniform(mu))
        assert (13.9 - locked.speed_mps) / locked.time_s < 0.6 * PEAK * mu * 9.81


def test_the_torque_comes_back_from_ice_onto_tarmac(setup) -> None:
    """Ice for the first 10 m, then dry tarmac: once every wheel is on tarmac, the hold's
    slow re-apply gives the front wheels the pedal's torque back within a second (a hold
    that never ended kept them at 1351 of 1540 N m for the rest of the stop), and the rear
    wheels what the tarmac takes (their 510 N m lock them on dry tarmac without ABS)."""
    road = FrictionMap.from_dicts([
        {"start_m": -10.0, "end_m": 10.0, "mu_left": 0.15, "mu_right": 0.15},
        {"start_m": 10.0, "end_m": 1000.0, "mu_left": 1.0, "mu_right": 1.0}],
        default_mu=1.0, where="ice then tarmac")
    plant = Plant(setup.vehicle, road, initial_speed_mps=13.9)
    plant.set_brake(1.0)
    wheelbase = setup.vehicle.body.wheelbase_m
    while plant.position_m - wheelbase < 10.0:
        plant.advance(0.0, 10)
    assert plant.antilock.intervening
    plant.advance(0.0, 2000)  # 1 s
    demand = setup.vehicle.brakes.torques_nm(1.0)
    torques = plant.brake_torques_nm
    assert np.all(torques[:2] >= 0.95 * demand[:2]) and np.all(torques[2:] > 0.7 * demand[2:])


def test_the_pedal_moved_while_the_abs_acts(setup) -> None:
    """On ice: a pedal eased to 0.05 (77 N m at the front, less than the ice can take) is
    followed at once and the ABS lets go; pressed fully again, it dumps anew; the torque
    is never above the pedal's demand, nor negative, on any substep."""
    plant = Plant(setup.vehicle, FrictionMap.uniform(0.15), initial_speed_mps=13.9)
    worst = 0.0
    for pedal, substeps in ((1.0, 600), (0.05, 400), (1.0, 600)):
        plant.set_brake(pedal)
        cycles = plant.antilock.cycles
        demand = setup.vehicle.brakes.torques_nm(pedal)
        for _ in range(substeps):
            plant.advance(0.0, 1)
            torques = plant.brake_torques_nm
            assert np.all(torques >= 0.0)
            worst = max(worst, float(np.max(torques - demand)))
        if pedal < 1.0:
            assert not plant.antilock.intervening
            np.testing.assert_array_equal(plant.brake_torques_nm, demand)
        else:
            assert plant.antilock.cycles >= cycles + 4
    assert worst <= 0.0


def test_reversing_the_abs_acts_the_same_way(setup, setup_without_abs) -> None:
    """At 5 m/s backwards on ice, full pedal: the wheels keep turning (backwards) with
    the ABS, and lock without it (the plant's slip ratio then reads +1: it is signed by
    the wheel's speed against the car's, not by the direction of travel)."""
    plant, slips = stop(setup, FrictionMap.uniform(0.15), speed_mps=-5.0, until_mps=2.0)
    locked, locked_slips = stop(setup_without_abs, FrictionMap.uniform(0.15), speed_mps=-5.0,
                                until_mps=2.0)
    assert plant.antilock.cycles >= 4 and np.all(np.abs(slips[40:]) < 0.5)
    assert np.all(locked_slips[-1] > 0.9)
    assert plant.time_s < locked.time_s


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
                "dump_rate_per_s": 30.0, "apply_rate_per_s": 3.0, "hold_s": 0.03,
                "reapply_rate_per_s": 1.0, "min_speed_mps": 1.5}
    with pytest.raises(ConfigError, match="dump_slip=-0.05 must be below apply_slip=-0.15"):
        from_mapping(AntiLock, settings, "vehicle.yaml: brakes.antilock")
    with pytest.raises(ConfigError, match=r"brakes.antilock.dump_slip=0.1 outside \[-0.9, -0.01\]"):
        from_mapping(AntiLock, settings | {"dump_slip": 0.1}, "vehicle.yaml: brakes.antilock")
    with pytest.raises(ConfigError, match=r"min_speed_mps=0.0 outside \[0.5, 50.0\]"):
        from_mapping(AntiLock, settings | {"dump_slip": -0.15, "apply_slip": -0.05,
                                           "min_speed_mps": 0.0}, "vehicle.yaml: brakes.antilock")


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
