"""Discretisation x_{n+1} = f_d(x_n, u_n) of the internal model (eq. 22).

The slip dynamics are stiff at low speed: linearising (15), the slip speed relaxes
with a time constant of about J V / (R^2 C_x), below 0.1 ms near standstill for this
vehicle and still about 1 ms at 10 km/h - under the paper's 1 ms integration step.
An explicit Runge-Kutta scheme at 1 ms is unstable there. The default integrator is
therefore the two-stage Rosenbrock method ROS2 of Verwer et al. (SIAM J. Sci.
Comput. 20(4), 1999): second order, L-stable, linearly implicit (one 7x7 linear
solve per step, no Newton iterations), so it stays stable and follows the
quasi-static slip at any speed, and remains a closed-form expression that CasADi
can differentiate and generate code for. ROS2 keeps order two for any matrix in
place of the Jacobian (it is a W-method), which is used here: the matrix is the
Jacobian with the tyre slope clipped at zero (:func:`stable_jacobian`), because on
the falling branch of the Magic Formula the slip mode is unstable and fast near
standstill, and I - gamma h J would become singular. Explicit RK4 is kept as a
selectable alternative for comparison (see tests/test_integrator.py).
"""

from __future__ import annotations

import math

import casadi as ca

from traction_control.errors import ConfigError
from traction_control.model.internal import P, U, X, InternalModelParams, dynamics, stable_jacobian

INTEGRATORS = ("ros2", "rk4")
_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)


def substep_function(m: InternalModelParams, h: float, method: str = "ros2") -> ca.Function:
    """One integration step of length ``h`` [s] as a CasADi Function (x, u, p) -> x+."""
    x = ca.SX.sym("x", X.size)
    u = ca.SX.sym("u", U.size)
    p = ca.SX.sym("p", P.size)
    f = dynamics(x, u, p, m)
    if method == "rk4":
        fun = ca.Function("f", [x, u, p], [f])
        k1 = f
        k2 = fun(x + 0.5 * h * k1, u, p)
        k3 = fun(x + 0.5 * h * k2, u, p)
        k4 = fun(x + h * k3, u, p)
        x_next = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    elif method == "ros2":
        jac = stable_jacobian(x, u, p, m)
        w = ca.SX.eye(X.size) - _GAMMA * h * jac
        k1 = ca.solve(w, f)
        f2 = ca.substitute(f, x, x + h * k1)
        k2 = ca.solve(w, f2 - 2.0 * k1)
        x_next = x + 1.5 * h * k1 + 0.5 * h * k2
    else:
        raise ConfigError(f"integrator {method!r} unknown; expected one of {INTEGRATORS}")
    return ca.Function(f"step_{method}", [x, u, p], [x_next], ["x", "u", "p"], ["x_next"])


def stage_function(m: InternalModelParams, ts: float, h: float, method: str = "ros2") -> ca.Function:
    """One control interval of length ``ts`` as ``round(ts / h)`` substeps (x, u, p) -> x+.

    Raises:
        ConfigError: if ``ts`` is not a whole multiple of ``h``.
    """
    steps = round(ts / h)
    if steps < 1 or abs(steps * h - ts) > 1e-9:
        raise ConfigError(f"control step {ts} s is not a whole multiple of the integration "
                          f"step {h} s")
    sub = substep_function(m, h, method)
    x = ca.SX.sym("x", X.size)
    u = ca.SX.sym("u", U.size)
    p = ca.SX.sym("p", P.size)
    xk = x
    for _ in range(steps):
        xk = sub(xk, u, p)
    return ca.Function("stage", [x, u, p], [xk], ["x", "u", "p"], ["x_next"])
