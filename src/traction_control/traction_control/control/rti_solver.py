"""Real-time iteration: Gauss-Newton SQP steps on the structure-exploiting QP solver HPIPM.

The stage cost (23) is a sum of squares of decision variables (slacks, the torque
deviation, integral states), so the Gauss-Newton Hessian 2 J_r^T J_r is exact for the
cost, constant, and positive semi-definite; only the constraints are linearised. Each
iteration solves one QP in the OCP structure HPIPM wants (variables x_0, u_0, x_1, ...;
rows per stage: the dynamics gap, then the slip constraints), via CasADi's
``conic("hpipm")``:

    min  1/2 dw' H dw + grad f(w)' dw
    s.t. J_g(w) dw + g(w) in [lbg, ubg],  lbw - w <= dw <= ubw - w

One iteration per control step (``iterations = 1``) is the real-time iteration of
Diehl et al.; it converges along the closed loop rather than within a step. The
linearisation point is the warm start the controller builds: the previous plan's
controls shifted by one step and simulated from x_in (no dynamics gaps).
"""

from __future__ import annotations

import time
from typing import Any

import casadi as ca
import numpy as np

from traction_control.control.ocp import TractionOcp
from traction_control.control.solution import SolveResult

_REGULARISATION = 1e-9  # on every diagonal entry, so no stage block of H is empty
# HPIPM puts a box on every variable; "no bound" becomes +-_INF in scaled units. The
# scaled variables stay below ~100; with HPIPM's default 1e8 the interior point method
# stalled at its iteration limit on the complementarity of these far-away bounds.
_INF = 1e4


class RtiSolver:
    """Gauss-Newton SQP iterations with HPIPM, without globalisation.

    Args:
        ocp: the problem.
        iterations: SQP iterations per call (1 = RTI).
        hpipm_mode: ``speed_abs``, ``speed``, ``balance`` or ``robust`` (HPIPM's presets).
        torque_damping: weight of a proximal term on the torque step, in the scaled
            variables (T_mod / T_max). It damps the full Gauss-Newton step where the
            slip's response to torque changes sharply (at the tyre's peak), which made
            undamped RTI alternate between cutting and restoring torque; it vanishes at
            a fixed point, so the converged solution is unchanged. The controller sets it
            as ``rti_torque_damping_s / T_s``: one iteration runs per step, so the same
            damping in time needs a weight inversely proportional to the step.
    """

    name = "rti"

    def __init__(self, ocp: TractionOcp, *, iterations: int = 1, hpipm_mode: str = "robust",
                 torque_damping: float = 0.0) -> None:
        self.ocp = ocp
        self.iterations = iterations
        d = ocp.dims
        self._linearise = ocp.fn["linearise"]
        damping = np.full(d.nw, _REGULARISATION)
        damping[ocp.u_index[:, 0]] += torque_damping
        self._hess = ca.sparsify(ocp.hessian + ca.diag(damping))
        qp = {"h": self._hess.sparsity(), "a": self._linearise.sparsity_out(1)}
        opts: dict[str, Any] = {"N": d.n, "nx": [d.nx] * (d.n + 1), "nu": [d.nu] * d.n + [0],
                "ng": [d.ng_stage - d.nx] * d.n + [0], "hpipm": {"mode": hpipm_mode},
                "error_on_fail": False, "inf": _INF}
        self._qp = ca.conic("traction_qp", "hpipm", qp, opts)
        self._lbg, self._ubg = ocp.constraint_bounds()

    def solve(self, params: np.ndarray, lbw: np.ndarray, ubw: np.ndarray,
              w0: np.ndarray) -> SolveResult:
        """Iterate from ``w0``; bounds, guess and result in physical units."""
        start = time.perf_counter()
        scale = self.ocp.w_scale
        lbw, ubw = lbw / scale, ubw / scale
        w = np.clip(np.asarray(w0, float) / scale, lbw, ubw)
        status, ok, f = "ok", True, float("nan")
        for _ in range(self.iterations):
            g_dm, jac, grad, f_dm = self._linearise(w, params)
            g, f = np.asarray(g_dm).ravel(), float(f_dm)
            if not (np.all(np.isfinite(g)) and np.all(np.isfinite(w))
                    and np.all(np.isfinite(np.asarray(jac.nonzeros())))):
                status, ok = "non_finite_linearisation", False
                break
            try:
                sol = self._qp(h=self._hess, g=grad, a=jac, lba=self._lbg - g,
                               uba=self._ubg - g, lbx=lbw - w, ubx=ubw - w)
            except RuntimeError as exc:  # CasADi refuses an ill-posed QP
                status, ok = f"qp_error:{str(exc).splitlines()[-1][:80]}", False
                break
            stats = self._qp.stats()
            if not stats.get("success", False):
                status, ok = f"qp_failed:{stats.get('return_status')}", False
                break
            w = w + np.asarray(sol["x"]).ravel()
        if not np.all(np.isfinite(w)):
            status, ok = "non_finite", False
        return SolveResult(w=w * scale, success=ok, status=status,
                           solve_time_s=time.perf_counter() - start,
                           iterations=self.iterations, cost=f)
