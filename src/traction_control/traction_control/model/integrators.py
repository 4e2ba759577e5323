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
the falling branch of the Magic Formula the slip mode is unstable and, near
standstill, so fast that I - gamma h J would become singular.

Known limits, measured in tests/core/test_integrator.py: the unstable branch is
integrated explicitly, so where it is fast - a wheel spinning up at well under 1 m/s
right after a friction drop - the slip speed is off by up to ~10 % for a few
milliseconds before it rejoins the exact solution; and a wheel just turning, beyond
the peak, with the tyre force far above the drive torque falls back to the rising
branch within ~0.1 ms, a transient a step with its Jacobian frozen at the start does
not resolve (bounded error of a few cm/s of slip speed for a few ms). Explicit RK4 is kept as a
selectable alternative for comparison (see tests/test_integrator.py).
"""

from __future__ import annotations

import math
from typing import Any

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
        gh = _GAMMA * h
        jac = stable_jacobian(x, u, p, m)
        _check_structure(jac)
        k1 = _solve_w(jac, f, gh)
        f2 = ca.substitute(f, x, x + h * k1)
        k2 = _solve_w(jac, f2 - 2.0 * k1, gh)
        x_next = x + 1.5 * h * k1 + 0.5 * h * k2
    else:
        raise ConfigError(f"integrator {method!r} unknown; expected one of {INTEGRATORS}")
    return ca.Function(f"step_{method}", [x, u, p], [x_next], ["x", "u", "p"], ["x_next"])


def _solve_w(jac: ca.SX, rhs: ca.SX, gh: float) -> ca.SX:
    """Solve (I - gh J) k = rhs exploiting the model's structure.

    J couples the torque lag (row T: only T), one 2x2 block [omega, s] per side that
    depends on T, and the integrals e that depend on their side's [omega, s] only. The
    solve is therefore: T, then each side's 2x2 block, then each side's integral.
    """
    k: list[Any] = [None] * X.size
    k[X.torque] = rhs[X.torque] / (1.0 - gh * jac[X.torque, X.torque])
    for omega_i, slip_i, eint_i in ((X.omega_fl, X.slip_speed_fl, X.e_int_fl),
                                    (X.omega_fr, X.slip_speed_fr, X.e_int_fr)):
        b1 = rhs[omega_i] + gh * jac[omega_i, X.torque] * k[X.torque]
        b2 = rhs[slip_i] + gh * jac[slip_i, X.torque] * k[X.torque]
        a11 = 1.0 - gh * jac[omega_i, omega_i]
        a12 = -gh * jac[omega_i, slip_i]
        a21 = -gh * jac[slip_i, omega_i]
        a22 = 1.0 - gh * jac[slip_i, slip_i]
        det = a11 * a22 - a12 * a21
        k[omega_i] = (a22 * b1 - a12 * b2) / det
        k[slip_i] = (a11 * b2 - a21 * b1) / det
        k[eint_i] = rhs[eint_i] + gh * (jac[eint_i, omega_i] * k[omega_i]
                                         + jac[eint_i, slip_i] * k[slip_i])
    return ca.vertcat(*k)


def _check_structure(jac: ca.SX) -> None:
    """Refuse a Jacobian with couplings :func:`_solve_w` does not handle."""
    allowed = set()
    allowed.add((X.torque, X.torque))
    for omega_i, slip_i, eint_i in ((X.omega_fl, X.slip_speed_fl, X.e_int_fl),
                                    (X.omega_fr, X.slip_speed_fr, X.e_int_fr)):
        for r in (omega_i, slip_i):
            allowed.update({(r, X.torque), (r, omega_i), (r, slip_i)})
        allowed.update({(eint_i, omega_i), (eint_i, slip_i), (eint_i, X.torque)})
    sp = jac.sparsity()
    present = set(zip(sp.get_triplet()[0], sp.get_triplet()[1], strict=True))
    extra = present - allowed
    if extra:
        raise ConfigError(f"internal model Jacobian has couplings {sorted(extra)} that the "
                          "structured Rosenbrock solve does not handle")


def substep_count(ts: float, h: float) -> int:
    """Substeps of length ``h`` in a control interval ``ts`` [s].

    Raises:
        ConfigError: if ``ts`` is not a whole multiple of ``h``.
    """
    steps = round(ts / h)
    if steps < 1 or abs(steps * h - ts) > 1e-9:
        raise ConfigError(f"control step {ts} s is not a whole multiple of the integration "
                          f"step {h} s")
    return steps


def stage_function(m: InternalModelParams, ts: float, h: float,
                   method: str = "ros2") -> ca.Function:
    """One control interval of length ``ts`` as ``round(ts / h)`` substeps (x, u, p) -> x+.

    Raises:
        ConfigError: if ``ts`` is not a whole multiple of ``h``.
    """
    steps = substep_count(ts, h)
    sub = substep_function(m, h, method)
    x = ca.SX.sym("x", X.size)
    u = ca.SX.sym("u", U.size)
    p = ca.SX.sym("p", P.size)
    xk = x
    for _ in range(steps):
        xk = sub(xk, u, p)
    return ca.Function("stage", [x, u, p], [xk], ["x", "u", "p"], ["x_next"])


def stage_sensitivities(m: InternalModelParams, ts: float, h: float,
                        method: str = "ros2") -> ca.Function:
    """The control interval of :func:`stage_function` with its Jacobians, (x, u, p) ->
    (x+, dx+/dx, dx+/du), composed by the chain rule over the substeps: each substep's own
    Jacobians J_x, J_u are formed once and the interval's are A <- J_x A, B <- J_x B + J_u.

    The values are those of differentiating the interval's expression (equal to round-off,
    tested); the generated code has fewer operations (CasADi's ``n_instructions`` at the
    simulation preset: 1 600 per substep, 8 000 per stage, against 10 100 for the Jacobians
    of the whole interval; the products over A's and B's structural non-zeros only, 300 per
    substep fewer than dense ones), because the substep's Jacobian is sparse and cheaper to
    form than pushing every direction through it. The
    returned Function is MX calling one SX substep function ``round(ts / h)`` times, so
    generated code holds that substep once (it runs about 6-10 % faster than the same
    operations inlined five times). The fast RTI composes its stage from
    :func:`substep_chain` the same way, for its scalar and its lane code.

    Raises:
        ConfigError: if ``ts`` is not a whole multiple of ``h``.
    """
    steps = substep_count(ts, h)
    chain, sp_a, sp_b = substep_chain(m, h, method)
    xm = ca.MX.sym("x", X.size)
    um = ca.MX.sym("u", U.size)
    pm = ca.MX.sym("p", P.size)
    xk, ak, bk = xm, ca.MX(ca.project(ca.DM.eye(X.size), sp_a)), ca.MX(ca.DM(sp_b, 0.0))
    for _ in range(steps):
        xk, ak, bk = chain(xk, um, pm, ak, bk)
    return ca.Function("stage_sens", [xm, um, pm], [xk, ca.densify(ak), ca.densify(bk)],
                       ["x", "u", "p"], ["x_next", "dx_next_dx", "dx_next_du"])


def substep_chain(m: InternalModelParams, h: float,
                  method: str = "ros2") -> tuple[ca.Function, ca.Sparsity, ca.Sparsity]:
    """One substep of length ``h`` [s] with the chain rule of :func:`stage_sensitivities`:
    the SX Function (x, u, p, A, B) -> (x+, J_x A, J_x B + J_u), and the sparsities of A and
    B, those of the closure of J_x's (the sides are decoupled, the torque lag depends on
    itself only), so that the products skip the structural zeros."""
    x = ca.SX.sym("x", X.size)
    u = ca.SX.sym("u", U.size)
    p = ca.SX.sym("p", P.size)
    x_next = substep_function(m, h, method)(x, u, p)
    jx, ju = ca.jacobian(x_next, x), ca.jacobian(x_next, u)
    sp_a = _closure(ca.Sparsity.diag(X.size) + jx.sparsity(), jx.sparsity())
    sp_b = _closure(ju.sparsity(), jx.sparsity())
    a, b = ca.SX.sym("a", sp_a), ca.SX.sym("b", sp_b)
    chain = ca.Function("substep_chain", [x, u, p, a, b],
                        [x_next, ca.project(ca.mtimes(jx, a), sp_a),
                         ca.project(ca.mtimes(jx, b) + ju, sp_b)])
    return chain, sp_a, sp_b


def _closure(pattern: ca.Sparsity, left: ca.Sparsity) -> ca.Sparsity:
    """The smallest sparsity holding ``pattern`` and closed under multiplication from the
    left by a matrix of sparsity ``left``."""
    while True:
        grown = pattern + (ca.DM.ones(left) @ ca.DM.ones(pattern)).sparsity()
        if grown == pattern:
            return pattern
        pattern = grown
