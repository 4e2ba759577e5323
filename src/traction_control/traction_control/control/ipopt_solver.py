"""The converged reference: IPOPT with the exact Hessian on the same scaled OCP.

The NLP's functions (cost, constraints, their first and second derivatives) are
generated as C, compiled and cached like the RTI's (:mod:`traction_control.control.codegen`);
without a compiler IPOPT evaluates them in CasADi's virtual machine.
"""

from __future__ import annotations

import time
from typing import Any

import casadi as ca
import numpy as np

from traction_control.control.codegen import compiled_library, compiler, nlp_dependencies_source
from traction_control.control.ocp import TractionOcp
from traction_control.control.settings import SolverSettings
from traction_control.control.solution import SolveResult


class IpoptSolver:
    """IPOPT (exact Hessian, MUMPS) to a tight tolerance, warm-started from the guess.

    Args:
        ocp: the problem.
        settings: ``max_iter`` and ``tol``.
        use_codegen: compile the NLP's functions (cached) when a compiler exists.
    """

    name = "ipopt"

    def __init__(self, ocp: TractionOcp, settings: SolverSettings,
                 use_codegen: bool = True) -> None:
        self.ocp = ocp
        opts: dict[str, Any] = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.max_iter": settings.max_iter,
            "ipopt.tol": settings.tol,
            "ipopt.acceptable_iter": 0,  # no early "acceptable" exit: converge or fail
        }
        nlp = ocp.scaled_nlp()
        nlp.pop("r")
        # Not expanded: the generated code then keeps the per-stage derivative functions
        # and their map (2.8 MB of C, 20 s to compile); the expanded graph took gcc
        # more than 14 min and 6 GB.
        symbolic = ca.nlpsol("traction_ipopt", "ipopt", nlp, opts)
        cc = compiler() if use_codegen else None
        self.origin = "vm"
        self._solver = symbolic
        if cc is not None:
            name = f"traction_nlp_n{ocp.dims.n}"
            library, self.origin = compiled_library(nlp_dependencies_source(symbolic, name),
                                                    name, cc)
            self._solver = ca.nlpsol("traction_ipopt", "ipopt", str(library), opts)
        self._lbg, self._ubg = ocp.constraint_bounds()

    def solve(self, params: np.ndarray, lbw: np.ndarray, ubw: np.ndarray,
              w0: np.ndarray) -> SolveResult:
        """Solve from the initial guess ``w0`` (physical units, as are bounds and result)."""
        scale = self.ocp.w_scale
        args = {"x0": w0 / scale, "p": params, "lbx": lbw / scale, "ubx": ubw / scale,
                "lbg": self._lbg, "ubg": self._ubg}
        start = time.perf_counter()
        if not all(np.all(np.isfinite(v)) for v in (args["x0"], params)):
            return SolveResult(w=np.full_like(w0, np.nan), success=False, status="non_finite_input",
                               solve_time_s=0.0, iterations=0, cost=float("nan"))
        try:
            sol = self._solver(**args)
        except RuntimeError as exc:  # CasADi refuses an ill-posed problem
            return SolveResult(w=np.full_like(w0, np.nan), success=False,
                               status=f"error:{str(exc).splitlines()[-1][:80]}",
                               solve_time_s=time.perf_counter() - start, iterations=0,
                               cost=float("nan"))
        elapsed = time.perf_counter() - start
        stats = self._solver.stats()
        w = np.asarray(sol["x"]).ravel() * scale
        ok = bool(stats.get("success", False)) and bool(np.all(np.isfinite(w)))
        return SolveResult(w=w, success=ok, status=str(stats.get("return_status", "?")),
                           solve_time_s=elapsed, iterations=int(stats.get("iter_count", -1)),
                           cost=float(sol["f"]))
