"""The plant's driveline: the open differential's equal split, the rotor's inertia and the
gear's efficiency in the direction the power flows (model/plant.py, gear_input_torque)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from traction_control.model.plant import Y, plant_rhs
from traction_control.params import load_vehicle


@pytest.fixture(scope="module")
def vehicle():
    """The repository's vehicle (eta = 0.97, a rotor that matters: J_m G^2 / 2 is about
    a third of a front wheel's inertia)."""
    return load_vehicle()


def evaluate(vehicle, y: np.ndarray, torque: float) -> dict[str, np.ndarray]:
    """dy/dt, the tyre forces [N] and the delivered torque [N m] at state ``y`` on dry road."""
    ys, ts, mus = ca.SX.sym("y", Y.size), ca.SX.sym("t"), ca.SX.sym("mu", 4)
    dy, force, _, _, delivered = plant_rhs(ys, ts, mus, np.zeros(4), vehicle)
    f = ca.Function("f", [ys, ts, mus], [dy, force, delivered])
    out = f(y, torque, np.ones(4))
    return {"dy": np.asarray(out[0]).ravel(), "force": np.asarray(out[1]).ravel(),
            "torque": float(out[2])}


def state(vehicle, speed: float, wheel_speeds: tuple[float, float], kappa: float,
          torque: float) -> np.ndarray:
    """Rolling at ``speed`` [m/s], the front wheels at ``wheel_speeds`` [m/s], every
    tyre's transient slip ``kappa``, the motor's lag at ``torque`` [N m]."""
    r = vehicle.wheels.radius_m
    y = np.zeros(Y.size)
    y[Y.speed] = speed
    y[Y.omega] = [wheel_speeds[0] / r, wheel_speeds[1] / r, speed / r, speed / r]
    y[Y.kappa] = [kappa, kappa, 0.0, 0.0]
    y[Y.torque] = torque
    return y


def gear_balance(vehicle, y: np.ndarray, out: dict[str, np.ndarray]) -> tuple[float, float,
                                                                             np.ndarray]:
    """(torque into the gear from the rotor T - J_m d(omega_m)/dt, torque out of the
    differential, per front wheel J_w d(omega)/dt - net) [N m]."""
    pt, w, b = vehicle.powertrain, vehicle.wheels, vehicle.body
    r = w.radius_m
    d_omega = out["dy"][Y.omega][:2]
    gear_in = out["torque"] - pt.motor_inertia_kgm2 * pt.gear_ratio * 0.5 * d_omega.sum()
    # the tyre's force and rolling resistance, as the plant has them (tanh(omega r / 0.05))
    static = 0.5 * b.mass_kg * b.gravity_mps2 * b.front_weight_fraction
    fz = static - b.mass_kg * b.cog_height_m / b.wheelbase_m / 2.0 * y[Y.accel_lag]
    omega = y[Y.omega][:2]
    rolling = b.rolling_resistance * fz * r * np.tanh(omega * r / 0.05)
    per_wheel = w.front_inertia_kgm2 * d_omega + out["force"][:2] * r + rolling
    return gear_in, pt.gear_ratio * gear_in, per_wheel


def test_traction_loses_eta_of_the_rotors_output_too(vehicle) -> None:
    """Driving (the tyres' force holds the wheels back): each wheel gets eta G T_g / 2, where
    T_g is what the rotor hands on after its own acceleration; the old plant had the rotor's
    inertia bypass the gear's losses."""
    y = state(vehicle, 10.0, (10.6, 10.4), kappa=0.05, torque=120.0)
    out = evaluate(vehicle, y, 120.0)
    gear_in, gear_out, per_wheel = gear_balance(vehicle, y, out)
    eta = vehicle.powertrain.efficiency
    assert gear_in > 0.0 and out["force"][0] > 0.0
    np.testing.assert_allclose(per_wheel, [eta * gear_out / 2.0] * 2, rtol=1e-9)


def test_wheels_driving_the_rotor_lose_eta_the_other_way(vehicle) -> None:
    """No motor torque, the wheels slower than the road (the tyres spin them up): the wheels
    drive the rotor, and the gear takes G T_g / eta from them."""
    y = state(vehicle, 10.0, (9.5, 9.7), kappa=-0.04, torque=0.0)
    out = evaluate(vehicle, y, 0.0)
    gear_in, gear_out, per_wheel = gear_balance(vehicle, y, out)
    eta = vehicle.powertrain.efficiency
    assert gear_in < 0.0 and out["force"][0] < 0.0
    np.testing.assert_allclose(per_wheel, [gear_out / eta / 2.0] * 2, rtol=1e-9)


def test_falling_torque_the_rotors_inertia_still_drives_the_wheels(vehicle) -> None:
    """The torque cut while the tyres brake the spinning wheels: the rotor's inertia pushes
    them on, power still flows to the wheels (eta), and the wheels' accelerations are
    continuous where T_g changes sign (both directions transmit nothing there)."""
    y = state(vehicle, 10.0, (11.0, 11.0), kappa=0.08, torque=0.0)
    out = evaluate(vehicle, y, 0.0)
    gear_in, gear_out, per_wheel = gear_balance(vehicle, y, out)
    assert gear_in > 0.0 and out["dy"][Y.omega][0] < 0.0
    np.testing.assert_allclose(per_wheel, [vehicle.powertrain.efficiency * gear_out / 2.0] * 2,
                               rtol=1e-9)
    # the torque at which T_g = 0: J_w T = J_m G / 2 (net_L + net_R)
    pt, j_w = vehicle.powertrain, vehicle.wheels.front_inertia_kgm2
    _, _, held = gear_balance(vehicle, y, out)
    net_front = -(held - j_w * out["dy"][Y.omega][:2]).sum()
    switch = 0.5 * pt.motor_inertia_kgm2 * pt.gear_ratio * net_front / j_w
    below, above = (evaluate(vehicle, state(vehicle, 10.0, (11.0, 11.0), 0.08, t), t)
                    for t in (switch - 1e-6, switch + 1e-6))
    np.testing.assert_allclose(below["dy"][Y.omega], above["dy"][Y.omega], atol=1e-5)
