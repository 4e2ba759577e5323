"""Stability and accuracy of the discretisation from standstill (the stiff slip dynamics)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from traction_control.control.nmpc import make_model
from traction_control.model.integrators import substep_function
from traction_control.model.internal import dynamics

H = 1e-3  # the paper's integration step (Table 1)


@pytest.fixture(scope="module")
def model(setup):
    return make_model(setup.vehicle, setup.controller)


def _reference(model, x0, u, p_of_t, t_end):
    x, uu, pp = ca.SX.sym("x", 7), ca.SX.sym("u", 3), ca.SX.sym("p", 6)
    f = ca.Function("f", [x, uu, pp], [dynamics(x, uu, pp, model)])
    sol = solve_ivp(lambda t, y: np.asarray(f(y, u, p_of_t(t))).ravel(), (0.0, t_end), x0,
                    method="Radau", rtol=1e-10, atol=1e-10, dense_output=True, max_step=H)
    return sol.sol


def _simulate(step, x0, u, p_of_t, t_end):
    xs = [np.array(x0, float)]
    for k in range(round(t_end / H)):
        xs.append(np.asarray(step(xs[-1], u, p_of_t(k * H))).ravel())
    return np.array(xs)


def _road(mu_high, mu_low, t_step, fz=3500.0):
    def p_of_t(t):
        mu = mu_high if t < t_step else mu_low
        return np.array([mu, mu, 0.1, 0.1, fz, fz])
    return p_of_t


# (mu before, mu after, time of the step [s], length [s], tolerance factor): the
# step-mu manoeuvre as it happens (10 km/h at the step), the launch on the wet boards
# from rest, and a harsher step at 0.5 m/s where the explicit unstable branch shows.
CASES = {
    "launch on dry": (1.0, 1.0, 1.0, 0.4, 1.0),
    "step-mu manoeuvre: dry launch, wet at 10 km/h": (1.0, 0.3, 0.75, 1.2, 1.0),
    "launch on wet boards": (0.3, 0.3, 1.0, 0.4, 3.0),
    "dry to wet at 0.5 m/s": (1.0, 0.3, 0.2, 0.4, 15.0),
}


def _error(xs, exact, i):
    """Largest error of state i relative to 1e-3 + 2e-3 |exact| (mixed tolerance)."""
    return float(np.max(np.abs(xs[:, i] - exact[:, i]) / (1e-3 + 2e-3 * np.abs(exact[:, i]))))


@pytest.mark.parametrize("case", CASES)
def test_ros2_follows_the_exact_solution_from_standstill(model, case) -> None:
    """Full torque from rest: ROS2 at 1 ms stays within (1e-3 + 0.2 %) x factor of a tight
    Radau solution in wheel speed and slip speed, through the stiff start, the spin-up past
    the tyre peak and the friction step; factor 1 for the manoeuvre as it happens, larger
    (the measured limit, see the module docstring) where the drop comes at walking pace."""
    hi, lo, t_step, t_end, factor = CASES[case]
    p_of_t = _road(hi, lo, t_step)
    x0, u = np.zeros(7), np.array([212.0, 0.0, 0.0])
    ref = _reference(model, x0, u, p_of_t, t_end)
    xs = _simulate(substep_function(model, H, "ros2"), x0, u, p_of_t, t_end)
    exact = ref(np.arange(len(xs)) * H).T
    assert np.all(np.isfinite(xs))
    assert _error(xs, exact, 1) < factor   # omega_FL [rad/s]
    assert _error(xs, exact, 3) < factor   # s_FL [m/s]
    assert np.abs(xs[-1, 1] - exact[-1, 1]) < 1e-3 * abs(exact[-1, 1]) + 1e-3  # back on track


def test_explicit_rk4_at_1ms_is_unstable_near_standstill(model) -> None:
    """Why an L-stable method: the wheel barely turning (omega R = 6 cm/s) on the rising
    branch of the tyre curve, where the slip mode's time constant is ~0.1 ms. Explicit RK4
    at 1 ms is thrown far off; ROS2 settles on the exact solution."""
    p_of_t = _road(1.0, 1.0, 1.0)
    x0 = np.array([50.0, 0.2, 0.2, 0.01, 0.01, 0.0, 0.0])
    u, t_end = np.array([50.0, 0.0, 0.0]), 0.05
    exact = _reference(model, x0, u, p_of_t, t_end)(np.arange(round(t_end / H) + 1) * H).T
    ros2 = _simulate(substep_function(model, H, "ros2"), x0, u, p_of_t, t_end)
    rk4 = _simulate(substep_function(model, H, "rk4"), x0, u, p_of_t, t_end)
    err_ros2 = _error(ros2, exact, 3)
    err_rk4 = _error(rk4, exact, 3) if np.all(np.isfinite(rk4)) else np.inf
    assert err_ros2 < 1.0
    assert err_rk4 > 10.0


def test_known_limit_collapse_beyond_the_peak_at_rest(model) -> None:
    """The documented limit of the frozen-Jacobian step: a wheel just turning, beyond the
    tyre peak, with the tyre force far above the drive torque, falls back to the rising
    branch within ~0.1 ms. ROS2 does not resolve that sub-step transient; its error stays
    bounded (below 0.2 m/s of slip speed) and the state stays finite."""
    p_of_t = _road(1.0, 1.0, 1.0)
    x0 = np.array([50.0, 0.2, 0.2, 0.05, 0.05, 0.0, 0.0])
    u, t_end = np.array([50.0, 0.0, 0.0]), 0.05
    exact = _reference(model, x0, u, p_of_t, t_end)(np.arange(round(t_end / H) + 1) * H).T
    ros2 = _simulate(substep_function(model, H, "ros2"), x0, u, p_of_t, t_end)
    assert np.all(np.isfinite(ros2))
    assert np.max(np.abs(ros2[:, 3] - exact[:, 3])) < 0.2


@pytest.mark.parametrize("method", ["ros2", "rk4"])
def test_chain_rule_sensitivities_equal_the_stage_jacobians(model, method) -> None:
    """The fast RTI's linearisation composes the substeps' Jacobians; it must give the
    Jacobians of the whole interval (and the same interval), here at states on both sides
    of the tyre peak, wheels at rest and spinning, both frictions."""
    from traction_control.model.integrators import stage_function, stage_sensitivities
    ts = 5e-3
    stage = stage_function(model, ts, H, method)
    x, u, p = ca.SX.sym("x", 7), ca.SX.sym("u", 3), ca.SX.sym("p", 6)
    xn = stage(x, u, p)
    exact = ca.Function("exact", [x, u, p], [xn, ca.jacobian(xn, x), ca.jacobian(xn, u)])
    chain = stage_sensitivities(model, ts, H, method)
    rng = np.random.default_rng(3)
    for _ in range(20):
        xv = np.array([rng.uniform(0, 212), *rng.uniform(0, 30, 2), *rng.uniform(0, 2, 2),
                       *rng.uniform(-0.05, 0.05, 2)])
        mu = rng.choice([0.3, 1.0])
        pv = np.array([mu, mu, 0.1, 0.1, 3300.0, 3300.0])
        uv = np.array([rng.uniform(0, 212), 0.0, 0.0])
        for a, b in zip(exact(xv, uv, pv), chain(xv, uv, pv), strict=True):
            a, b = np.asarray(a), np.asarray(b)
            assert np.all(np.isfinite(b))
            assert np.allclose(a, b, rtol=1e-10, atol=1e-12 * max(1.0, np.max(np.abs(a))))
