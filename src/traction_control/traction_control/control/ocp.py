"""The optimal control problem (22)-(24), built once with CasADi.

Decision vector, stage by stage (the order structure-exploiting QP solvers want):
``w = [x_0, u_0, x_1, u_1, ..., x_{N-1}, u_{N-1}, x_N]``.

Constraint rows, stage by stage: the dynamics gap ``f_d(x_n, u_n) - x_{n+1}`` (7 rows)
then the soft slip constraints ``e_Fj,n + eps_Fj,n >= 0`` (2 rows) of eq. (24).
``x_0 = x_in`` and ``0 <= T_mod,n <= T_driver``, ``eps >= 0`` are simple bounds.

Parameter vector: ``[x_in (7), T_driver (1), p_0, ..., p_{N-1}]`` with p_n the stage
parameters of :mod:`traction_control.model.internal` (mu and sigma_ref of the
preview at point n, vertical loads).

Stage cost (23), a sum of squares of quantities that are decision variables:
``W_eps (eps_FL^2 + eps_FR^2) + W_T (T_driver - T_mod)^2 + W_int (e_FL^2 + e_FR^2)``.

Solvers see the problem scaled (:meth:`TractionOcp.scaled_nlp`): every variable and
constraint row divided by a nominal magnitude (torques by the motor's peak torque,
slacks and slip errors by 0.01, ...), so the QP's numbers are of order one.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from traction_control.control.codegen import compile_functions
from traction_control.control.settings import ControllerSettings
from traction_control.model.integrators import stage_function
from traction_control.model.internal import P, U, X, InternalModelParams, slip_error


@dataclasses.dataclass(frozen=True)
class OcpDims:
    """Sizes of the OCP."""

    n: int
    nx: int = X.size
    nu: int = U.size
    np_stage: int = P.size
    ng_stage: int = X.size + 2

    @property
    def nw(self) -> int:
        """Number of decision variables."""
        return self.n * (self.nx + self.nu) + self.nx

    @property
    def n_params(self) -> int:
        """Length of the parameter vector."""
        return self.nx + 1 + self.n * self.np_stage


class TractionOcp:
    """Symbolic OCP and the index bookkeeping around it.

    Args:
        model: internal-model constants.
        settings: horizon, integrator, weights.
        use_codegen: compile the numeric functions to C (cached); else CasADi's VM.

    Attributes:
        fn: numeric functions by name - ``linearise`` (w_s, p) -> (g_s, dg_s/dw_s,
            grad f, f); ``evaluate`` (w_s, p) -> (g_s, f); ``rollout`` (x_in, U, P) ->
            (X, eps_min): the model simulated from x_in with controls U (3 x N) and stage
            parameters P (6 x N), and the smallest slacks that satisfy (24) on it.
        hessian: the constant Gauss-Newton Hessian of f in scaled variables.
        origin: where ``fn`` came from (compiled, cache or vm).
    """

    def __init__(self, model: InternalModelParams, settings: ControllerSettings,
                 use_codegen: bool = True) -> None:
        self.model = model
        self.settings = settings
        hz = settings.horizon
        self.dims = OcpDims(n=hz.horizon_steps)
        self.stage = stage_function(model, hz.step_s, hz.integration_step_s, settings.integrator)
        xs = ca.SX.sym("x", X.size)
        ps = ca.SX.sym("p", P.size)
        self.slip_error = ca.Function("slip_error", [xs, ps], [slip_error(xs, ps, model)])
        self.weights = settings.weights
        d = self.dims
        stride = d.nx + d.nu
        self._x_idx = np.array([[k * stride + i for i in range(d.nx)] for k in range(d.n + 1)])
        self._u_idx = np.array([[k * stride + d.nx + i for i in range(d.nu)] for k in range(d.n)])
        torque = model.max_torque
        omega = 50.0
        x_scale = np.array([torque, omega, omega, 1.0, 1.0, 0.01, 0.01])
        u_scale = np.array([torque, 0.01, 0.01])
        self.w_scale = self.join(np.tile(x_scale, (d.n + 1, 1)), np.tile(u_scale, (d.n, 1)))
        self.g_scale = np.tile(np.concatenate([x_scale, [0.1, 0.1]]), d.n)
        self.hessian, functions = self._numeric_functions()
        self.fn, self.origin = compile_functions(functions, f"traction_ocp_n{d.n}",
                                                 use_codegen=use_codegen)

    def _numeric_functions(self) -> tuple[ca.DM, list[ca.Function]]:
        d = self.dims
        nlp = self.scaled_nlp()
        w, p, g, r, f = nlp["x"], nlp["p"], nlp["g"], nlp["r"], nlp["f"]
        linearise = ca.Function("linearise", [w, p], [g, ca.jacobian(g, w), ca.gradient(f, w), f])
        evaluate = ca.Function("evaluate", [w, p], [g, f])
        jr = ca.Function("jr", [w, p], [ca.jacobian(r, w)])(np.zeros(d.nw), np.zeros(d.n_params))
        hessian = ca.sparsify(2.0 * ca.mtimes(jr.T, jr))
        x_in = ca.MX.sym("x_in", d.nx)
        us = ca.MX.sym("U", d.nu, d.n)
        ps = ca.MX.sym("P", P.size, d.n)
        xs = ca.horzcat(x_in, self.stage.mapaccum(d.n)(x_in, us, ps))
        eps = ca.fmax(0.0, -self.slip_error.map(d.n)(xs[:, :d.n], ps))
        rollout = ca.Function("rollout", [x_in, us, ps], [xs, eps])
        return hessian, [linearise, evaluate, rollout]

    # ------------------------------------------------------------------ indices
    @property
    def x_index(self) -> np.ndarray:
        """Positions of x_n in w, shape (N+1, 7)."""
        return self._x_idx

    @property
    def u_index(self) -> np.ndarray:
        """Positions of u_n in w, shape (N, 3)."""
        return self._u_idx

    def split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States (N+1, 7) and controls (N, 3) of a decision vector."""
        w = np.asarray(w).ravel()
        return w[self._x_idx], w[self._u_idx]

    def join(self, xs: np.ndarray, us: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`split`."""
        w = np.empty(self.dims.nw)
        w[self._x_idx] = xs
        w[self._u_idx] = us
        return w

    def pack_params(self, x_in: np.ndarray, torque_driver: float,
                    stage_params: np.ndarray) -> np.ndarray:
        """Parameter vector from x_in (7), T_driver [N m] and stage parameters (N, 6)."""
        stages = np.asarray(stage_params, float).reshape(self.dims.n, P.size)
        return np.concatenate([np.asarray(x_in, float).ravel(), [float(torque_driver)],
                               stages.ravel()])

    def bounds(self, x_in: np.ndarray, torque_driver: float) -> tuple[np.ndarray, np.ndarray]:
        """Simple bounds (lbw, ubw): x_0 = x_in, 0 <= T_mod <= T_driver, eps >= 0."""
        lbw = np.full(self.dims.nw, -np.inf)
        ubw = np.full(self.dims.nw, np.inf)
        lbw[self._x_idx[0]] = x_in
        ubw[self._x_idx[0]] = x_in
        lbw[self._u_idx[:, U.torque_mod]] = 0.0
        ubw[self._u_idx[:, U.torque_mod]] = torque_driver
        lbw[self._u_idx[:, U.eps_fl]] = 0.0
        lbw[self._u_idx[:, U.eps_fr]] = 0.0
        return lbw, ubw

    def constraint_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lbg, ubg): gaps = 0, slip constraints >= 0."""
        d = self.dims
        lbg = np.zeros((d.n, d.ng_stage))
        ubg = np.zeros((d.n, d.ng_stage))
        ubg[:, d.nx:] = np.inf
        return lbg.ravel(), ubg.ravel()

    # ------------------------------------------------------------------ symbols
    def residuals(self, w: ca.MX, params: ca.MX) -> ca.MX:
        """Least-squares residuals r(w) with cost = sum r^2 (eq. 23), stacked per stage."""
        d, wt = self.dims, self.weights
        t_driver = params[d.nx]
        rows = []
        for k in range(d.n):
            xk = w[self._x_idx[k].tolist()]
            uk = w[self._u_idx[k].tolist()]
            rows += [np.sqrt(wt.slack) * uk[U.eps_fl], np.sqrt(wt.slack) * uk[U.eps_fr],
                     np.sqrt(wt.torque) * (t_driver - uk[U.torque_mod]),
                     np.sqrt(wt.integral) * xk[X.e_int_fl], np.sqrt(wt.integral) * xk[X.e_int_fr]]
        return ca.vertcat(*rows)

    def constraints(self, w: ca.MX, params: ca.MX) -> ca.MX:
        """Constraint rows g(w) in the stage order documented above."""
        d = self.dims
        xs = ca.horzcat(*[w[self._x_idx[k].tolist()] for k in range(d.n + 1)])
        us = ca.horzcat(*[w[self._u_idx[k].tolist()] for k in range(d.n)])
        ps = ca.reshape(params[d.nx + 1:], P.size, d.n)
        x_next = self.stage.map(d.n)(xs[:, :d.n], us, ps)
        gaps = x_next - xs[:, 1:]
        errors = self.slip_error.map(d.n)(xs[:, :d.n], ps)
        slip_rows = errors + us[[U.eps_fl, U.eps_fr], :]
        return ca.vec(ca.vertcat(gaps, slip_rows))

    def scaled_nlp(self) -> dict[str, ca.MX]:
        """The NLP {x, p, f, g, r} in scaled variables w / w_scale and rows g / g_scale.

        ``r`` are the least-squares residuals (f = sum r^2).
        """
        ws = ca.MX.sym("w_scaled", self.dims.nw)
        params = ca.MX.sym("params", self.dims.n_params)
        w = ws * self.w_scale
        r = self.residuals(w, params)
        g = self.constraints(w, params) / self.g_scale
        return {"x": ws, "p": params, "f": ca.sumsqr(r), "g": g, "r": r}

    # ------------------------------------------------------------------ numbers
    def rollout(self, x_in: np.ndarray, us: np.ndarray, stage_params: np.ndarray) -> np.ndarray:
        """Simulate the internal model over the horizon: states (N+1, 7)."""
        return self.consistent_guess(x_in, us, stage_params)[0]

    def consistent_guess(self, x_in: np.ndarray, us: np.ndarray,
                         stage_params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States simulated from x_in with controls ``us`` (N, 3), and those controls with
        the smallest admissible slacks: a guess with no dynamics gaps and (24) satisfied.

        Linearising at such a trajectory keeps the QP well posed when the wheel is on
        the unstable side of the tyre peak, where a shifted guess with a gap at x_0 is
        amplified along the horizon.
        """
        ps = np.asarray(stage_params).reshape(self.dims.n, P.size)
        xs_dm, eps_dm = self.fn["rollout"](x_in, np.asarray(us).T, ps.T)
        us = np.array(us, dtype=float)
        us[:, [U.eps_fl, U.eps_fr]] = np.asarray(eps_dm).T
        return np.asarray(xs_dm).T, us
