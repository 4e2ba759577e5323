"""The internal model, eq. (1)-(18)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from traction_control.control.nmpc import make_model
from traction_control.model.internal import U, X, dynamics, slip_ratio, tyre_forces


@pytest.fixture(scope="module")
def model(setup):
    return make_model(setup.vehicle, setup.controller)


def _eval(model, x, u, p):
    return np.asarray(dynamics(ca.DM(x), ca.DM(u), ca.DM(p), model)).ravel()


def test_vectors_have_the_papers_size() -> None:
    assert X.size == 7 and U.size == 3  # (2) and (3)
    names = [n for n in vars(X) if not n.startswith("_")]
    assert len(set(getattr(X, n) for n in names if n != "size")) == 7


def test_slip_dynamics_15_equal_5_with_14(model) -> None:
    """d s / dt of (15) equals R d omega/dt of (5) minus dV/dt of (14)."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = np.array([rng.uniform(0, 212), rng.uniform(1, 60), rng.uniform(1, 60),
                      rng.uniform(0, 5), rng.uniform(0, 5), 0.0, 0.0])
        u = np.array([rng.uniform(0, 212), 0.0, 0.0])
        p = np.array([0.3, 0.8, 0.03, 0.1, 3300.0, 3500.0])
        f = _eval(model, x, u, p)
        forces = np.asarray(tyre_forces(ca.DM(x), ca.DM(p), model)[1]).ravel()
        for side, (w, s) in enumerate(((X.omega_fl, X.slip_speed_fl),
                                       (X.omega_fr, X.slip_speed_fr))):
            v_dot = 2.0 * forces[side] / model.mass  # (14)
            assert f[s] == pytest.approx(model.radius * f[w] - v_dot, rel=1e-12, abs=1e-9)


def test_torque_lag_4_and_wheel_balance_5(model) -> None:
    x = np.array([100.0, 10.0, 10.0, 0.0, 0.0, 0.0, 0.0])
    u = np.array([50.0, 0.0, 0.0])
    p = np.array([1.0, 1.0, 0.1, 0.1, 3500.0, 3500.0])
    f = _eval(model, x, u, p)
    assert f[X.torque] == pytest.approx((50.0 - 100.0) / model.tau)
    # zero slip: no tyre force, the wheel accelerates with T G / 2 / J  (5)-(6)
    assert f[X.omega_fl] == pytest.approx(100.0 * model.gear_ratio / 2.0 / model.inertia)


def test_mu_scaling_11_12(model) -> None:
    """Same slip, friction halved: the force at small slip is nearly unchanged (same
    stiffness), the peak halves."""
    x = np.array([0.0, 10.0, 10.0, 0.002 * 10 * model.radius, 0.0, 0.0, 0.0])
    lo = np.asarray(tyre_forces(ca.DM(x), ca.DM([0.5, 0.5, 0, 0, 3500, 3500]), model)[1]).ravel()
    hi = np.asarray(tyre_forces(ca.DM(x), ca.DM([1.0, 1.0, 0, 0, 3500, 3500]), model)[1]).ravel()
    assert lo[0] == pytest.approx(hi[0], rel=0.01)
    assert model.mf.peak_sigma(0.5) == pytest.approx(0.5 * model.mf.peak_sigma(1.0))


def test_integral_states_16_17(model) -> None:
    x = np.array([0.0, 10.0, 10.0, 0.29, 0.0, 0.0, 0.0])
    p = np.array([1.0, 1.0, 0.08, 0.05, 3500.0, 3500.0])
    f = _eval(model, x, np.zeros(3), p)
    sigma = float(slip_ratio(0.29, 10.0, model.radius, model.v_ctrl, np.sqrt))
    assert f[X.e_int_fl] == pytest.approx(0.08 - sigma)
    assert f[X.e_int_fr] == pytest.approx(0.05)


def test_slip_ratio_regularisation() -> None:
    """Equal to (9) at speed; bounded and of slip-speed form at standstill."""
    assert slip_ratio(1.0, 100.0, 0.3, 0.3, np.sqrt) == pytest.approx(1.0 / 30.0, rel=1e-4)
    assert slip_ratio(0.03, 0.0, 0.3, 0.3, np.sqrt) == pytest.approx(0.1)
    assert np.isfinite(slip_ratio(1.0, 0.0, 0.3, 0.01, np.sqrt))
