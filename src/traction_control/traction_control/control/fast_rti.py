"""The fast real-time iteration: one compiled C step, with one of two QP solvers.

The same Gauss-Newton RTI as :mod:`traction_control.control.rti_solver`, with what
costs time there moved into C (:file:`rti_step.c`): the stage linearisation (which
also gives the rollout) is a CasADi-generated function called stage by stage, or four
stages per call on AVX2 vectors (:mod:`~traction_control.control.lane_codegen`; a rollout
then simulates first, stage after stage, with the map alone), and the QP is held in
persistent memory. Its solver (``qp_solver``) is either

* ``condensed`` (:file:`qp_condensed.c`): the slip slacks eliminated (their optimum is
  max(0, -(e + C dx))), the states condensed out in the preparation, and the QP in the
  N torque steps solved by a projected Newton method in the feedback; or
* ``hpipm``: HPIPM's OCP QP (torque and the two slacks per stage, the slip rows as
  general constraints), interior point, optionally partially condensed.

Python makes two calls per control step: :meth:`FastRtiSolver.prepare` (linearise and
condense; does not need the new state when the warm start is shifted) and
:meth:`FastRtiSolver.feedback` (set x_0 and solve). With ``background``, the classic
split's preparation (:meth:`FastRtiSolver.prepare_next`) is handed to a native worker
thread of the C step and runs while the caller publishes the command and waits for the
next state (without the interpreter lock); the next call waits for it, and the results are
those of the preparation in the caller's thread, bit for bit. The worker and a waiting
caller poll for up to 1 ms before they sleep (the worker only while posts come less than
1 ms apart), because a thread woken on an idle virtual CPU starts late and runs slowly.

The shared library is built from the generated source, the C files and the wheel's
HPIPM/BLASFEO headers, and cached by a hash like every generated function.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import time
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from traction_control.control.codegen import compiled_library, compiler, generate_source
from traction_control.control.lane_codegen import LaneMode, StagePipeline, lane_pipeline_source
from traction_control.control.settings import STAGE_LANES
from traction_control.control.native_function import DOUBLE_P, double_pointer
from traction_control.control.ocp import TractionOcp
from traction_control.control.solution import SolveResult
from traction_control.errors import SolverError
from traction_control.model.integrators import substep_chain, substep_count, substep_function
from traction_control.model.internal import P, U, X

HPIPM_MODES = {"speed_abs": 0, "speed": 1, "balance": 2, "robust": 3}
QP_SOLVERS = {"hpipm": 0, "condensed": 1}
_C_SOURCES = ("rti_step.c", "qp_condensed.c")


def _scaled_start(ocp: TractionOcp, xs: ca.SX, ts: ca.SX) -> ca.SX:
    """The start of both pipelines' carried vector: physical x = xs * x_scale and
    u = [ts * t_scale, 0, 0] (the slacks do not drive x). One expression for both, so that
    their f agree to the bit."""
    x_scale = ocp.w_scale[ocp.x_index[0]]
    t_scale = float(ocp.w_scale[ocp.u_index[0, U.torque_mod]])
    return ca.vertcat(xs * x_scale, ts * t_scale, 0.0, 0.0)


def _scaled_end(ocp: TractionOcp, x: ca.SX) -> ca.SX:
    """f in scaled states, f / x_scale, at the end of both pipelines."""
    return x * (1.0 / ocp.w_scale[ocp.x_index[0]])


def _stage_pipeline(ocp: TractionOcp) -> StagePipeline:
    """tc_stage as three SX functions over a carried vector z = [x, u, A, B] (physical x
    and u; A and B the nonzeros of the chain rule's Jacobians so far): ``first`` scales
    the stage's inputs (xs, ts, p) and starts A = I, B = 0; ``middle`` is one substep with
    its chain rule (:func:`~traction_control.model.integrators.substep_chain`), repeated
    once per substep; ``last`` scales the result and adds the slip errors and their
    Jacobian (f, df/dxs, df/dts, e, de/dxs: dense, as the C side reads them)."""
    x_scale = ocp.w_scale[ocp.x_index[0]]
    t_scale = float(ocp.w_scale[ocp.u_index[0, U.torque_mod]])
    eps_scale = float(ocp.w_scale[ocp.u_index[0, U.eps_fl]])
    hz = ocp.settings.horizon
    chain, sp_a, sp_b = substep_chain(ocp.model, hz.integration_step_s, ocp.settings.integrator)
    xs, ts, p = ca.SX.sym("xs", X.size), ca.SX.sym("ts"), ca.SX.sym("p", P.size)
    sizes = [X.size, U.size, sp_a.nnz(), sp_b.nnz()]
    z = ca.SX.sym("z", sum(sizes))
    x, u, a_nz, b_nz = ca.vertsplit(z, list(np.cumsum([0, *sizes])))
    a, b = ca.SX(sp_a, a_nz), ca.SX(sp_b, b_nz)

    def nonzeros(m: ca.SX) -> ca.SX:
        return ca.vertcat(*m.nonzeros())  # type: ignore[call-overload]  # SXElem: no stub

    first = ca.Function("tc_stage_first", [xs, ts, p], [ca.vertcat(
        _scaled_start(ocp, xs, ts), nonzeros(ca.project(ca.SX.eye(X.size), sp_a)),
        ca.SX.zeros(sp_b.nnz()))])
    x_next, a_next, b_next = chain(x, u, p, a, b)
    middle = ca.Function("tc_stage_middle", [z, xs, ts, p],
                         [ca.vertcat(x_next, u, nonzeros(a_next), nonzeros(b_next))])
    inv_x = 1.0 / x_scale  # scaled: A_s = A x_scale / x_scale, B_s = B t_scale / x_scale
    e_s = ocp.slip_error(xs * x_scale, p) / eps_scale
    outputs = [_scaled_end(ocp, x), ca.densify(a) * ca.DM(np.outer(inv_x, x_scale)),
               ca.densify(b)[:, U.torque_mod] * ca.DM(inv_x * t_scale), e_s,
               ca.jacobian(e_s, xs)]
    last = ca.Function("tc_stage_last", [z, xs, ts, p], [ca.densify(v) for v in outputs])
    return StagePipeline(first, middle, substep_count(hz.step_s, hz.integration_step_s), last)


def _map_pipeline(ocp: TractionOcp) -> StagePipeline:
    """The scaled stage map alone, (xs, ts, p) -> f, with the same operations as f in
    :func:`_stage_pipeline` (so that the two, and the exact lanes, give the same f to the
    bit; the fast lanes to rounding): a rollout simulates with it stage after stage and
    linearises the stages afterwards, four at a time."""
    hz = ocp.settings.horizon
    substep = substep_function(ocp.model, hz.integration_step_s, ocp.settings.integrator)
    xs, ts, p = ca.SX.sym("xs", X.size), ca.SX.sym("ts"), ca.SX.sym("p", P.size)
    z = ca.SX.sym("z", X.size + U.size)
    x, u = z[:X.size], z[X.size:]
    first = ca.Function("tc_map_first", [xs, ts, p], [_scaled_start(ocp, xs, ts)])
    middle = ca.Function("tc_map_middle", [z, xs, ts, p], [ca.vertcat(substep(x, u, p), u)])
    last = ca.Function("tc_map_last", [z, xs, ts, p], [_scaled_end(ocp, x)])
    return StagePipeline(first, middle, substep_count(hz.step_s, hz.integration_step_s), last)


def _lane_mode(lanes: str) -> LaneMode:
    """The lane code's mode for a ``lanes`` setting (``off`` builds the exact code, unused;
    libmvec is used where the C library has it)."""
    if lanes != "fast":
        return LaneMode()
    return LaneMode(exact=False, vector_math=ctypes.util.find_library("mvec") is not None)


def _casadi_dir() -> Path:
    return Path(ca.__file__).parent


def qp_blocks(n: int, block_stages: int) -> int:
    """Stages of the partially condensed QP for a horizon of ``n`` stages and
    ``block_stages`` per block (0: no condensing)."""
    blocks = -(-n // max(1, block_stages))
    return blocks if 1 <= blocks < n else 0


class FastRtiSolver:
    """RTI step in compiled C on HPIPM.

    Args:
        ocp: the problem (weights, horizon, scaling, stage function).
        qp_solver: ``condensed`` or ``hpipm`` (see the module's description).
        hpipm_mode: HPIPM preset.
        torque_damping: proximal weight on the scaled torque step (see RtiSolver).
        iter_max: the QP solver's iterations at most (Newton or interior-point).
        tol: the QP solver's tolerance (condensed: projected gradient relative to
            1 + |gradient at zero|; HPIPM: its residuals).
        mu0: initial barrier parameter (0: HPIPM's default for the mode).
        block_stages: stages of the OCP condensed into one stage of the QP that HPIPM
            solves (its partial condensing; 1: not condensed).
        background: run :meth:`prepare_next` in the C step's worker thread.
        lanes: ``fast``, ``exact`` or ``off``: linearise four stages per call of the stage
            function when the CPU has AVX2 (:mod:`~traction_control.control.lane_codegen`;
            ``exact``: equal to the one-stage code to the bit; ``fast``: to rounding, with
            shared reciprocals and libmvec's sin/cos/atan where glibc has it; a rollout first
            simulates the stages one by one with the map alone), or one at a time. The
            attribute ``lanes`` says what runs: 4, or 1 (off, or no AVX2); ``lane_mode``
            the mode (``fast, libmvec``, ``fast``, ``exact`` or ``off``).

    Raises:
        SolverError: without a C compiler (the fast solver exists only compiled), if
            the build fails, or for an unknown ``lanes``.
    """

    name = "fast"
    rolls_out = True  # solve() simulates the guess's torques from x_in itself (in C)

    def __init__(self, ocp: TractionOcp, *, qp_solver: str = "condensed",
                 hpipm_mode: str = "speed", torque_damping: float = 0.0,
                 iter_max: int = 50, tol: float = 1e-6, mu0: float = 0.0,
                 block_stages: int = 1, background: bool = False, lanes: str = "fast") -> None:
        if lanes not in STAGE_LANES:
            raise SolverError(f"lanes={lanes!r}: expected one of {STAGE_LANES}")
        cc = compiler()
        if cc is None:
            raise SolverError("the fast RTI solver needs a C compiler ($CC, gcc or cc); "
                              "use solver kind 'rti' (CasADi virtual machine) instead")
        self.ocp = ocp
        d = ocp.dims
        casadi_dir = _casadi_dir()
        name = f"traction_fast_rti_n{d.n}"
        # tc_stage: the scaled stage map, its slip errors and their Jacobians, (xs, ts, p)
        # -> (f, df/dxs, df/dts, e, de/dxs), stage by stage or four at once (tc_stage4);
        # tc_stage_next: the map alone
        stage = _stage_pipeline(ocp)
        functions = [stage.composed("tc_stage"), _map_pipeline(ocp).composed("tc_stage_next")]
        mode = _lane_mode(lanes)
        sources = {f"{name}_casadi.c": generate_source(functions, f"{name}_casadi"),
                   f"{name}_lanes.c": lane_pipeline_source(stage, "tc_stage4", mode)}
        for file_name in _C_SOURCES:
            sources[file_name] = Path(__file__).with_name(file_name).read_text(encoding="utf-8")
        # -O3 and direct calls inside the library; no flag that changes IEEE arithmetic
        flags = [f"-I{casadi_dir / 'include'}", f"-L{casadi_dir}", "-lhpipm", "-lblasfeo",
                 f"-Wl,-rpath,{casadi_dir}", *(["-lmvec"] if mode.vector_math else []), "-lm",
                 "-pthread", "-O3", "-fno-semantic-interposition"]
        self.library_path, self.origin = compiled_library(sources, name, cc, flags)
        lib = ctypes.CDLL(str(self.library_path), mode=os.RTLD_LOCAL)
        lib.rti_create.restype = ctypes.c_void_p
        lib.rti_create.argtypes = [ctypes.c_int, DOUBLE_P, DOUBLE_P, ctypes.c_double,
                                   ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_double,
                                   ctypes.c_double, ctypes.c_int, ctypes.c_int]
        lib.rti_lanes.restype = ctypes.c_int
        lib.rti_lanes.argtypes = [ctypes.c_void_p]
        lib.rti_free.argtypes = [ctypes.c_void_p]
        lib.rti_prepare.restype = ctypes.c_int
        lib.rti_prepare.argtypes = [ctypes.c_void_p, ctypes.c_double, DOUBLE_P, DOUBLE_P,
                                    DOUBLE_P, ctypes.c_int]
        lib.rti_prepare_start.restype = ctypes.c_int
        lib.rti_prepare_start.argtypes = [ctypes.c_void_p, ctypes.c_double, DOUBLE_P, DOUBLE_P,
                                          DOUBLE_P]
        lib.rti_prepare_wait.restype = ctypes.c_int
        lib.rti_prepare_wait.argtypes = [ctypes.c_void_p, DOUBLE_P]
        lib.rti_worker_feedbacks.restype = ctypes.c_long
        lib.rti_worker_feedbacks.argtypes = [ctypes.c_void_p]
        lib.rti_worker_cpu_s.restype = ctypes.c_double
        lib.rti_worker_cpu_s.argtypes = [ctypes.c_void_p]
        lib.rti_feedback.restype = ctypes.c_int
        lib.rti_feedback.argtypes = [ctypes.c_void_p, DOUBLE_P, ctypes.c_double, DOUBLE_P,
                                     DOUBLE_P, DOUBLE_P, DOUBLE_P]
        self._lib = lib
        wt = ocp.weights
        weights = np.array([wt.slack, wt.torque, wt.integral])
        scales = np.concatenate([ocp.w_scale[ocp.x_index[0]],
                                 [ocp.w_scale[ocp.u_index[0, U.torque_mod]],
                                  ocp.w_scale[ocp.u_index[0, U.eps_fl]]]])
        self.qp_solver = qp_solver
        self._handle = lib.rti_create(d.n, double_pointer(weights), double_pointer(scales),
                                      float(torque_damping), QP_SOLVERS[qp_solver],
                                      HPIPM_MODES[hpipm_mode], int(iter_max), float(tol),
                                      float(mu0), qp_blocks(d.n, block_stages),
                                      int(lanes != "off"))
        if not self._handle:
            raise SolverError("rti_create failed (out of memory)")
        self.lanes = int(lib.rti_lanes(self._handle))
        self.lane_mode = "off" if self.lanes == 1 else mode.name
        self._x = np.zeros((d.n + 1, X.size))
        self._t = np.zeros(d.n)
        self._eps = np.zeros((d.n, 2))
        self._info = np.zeros(3)
        self._p = np.zeros((d.n, P.size))
        self._x_in = np.zeros(X.size)
        self._prepare_s = np.zeros(1)
        # the buffers are filled in place, so their C pointers are taken once (2 us each)
        self._ptrs = {name: double_pointer(getattr(self, name))
                      for name in ("_x", "_t", "_eps", "_info", "_p", "_x_in", "_prepare_s")}
        u_idx = ocp.u_index
        self._w_parts = ((ocp.x_index.ravel(), self._x), (u_idx[:, U.torque_mod], self._t),
                         (u_idx[:, [U.eps_fl, U.eps_fr]].ravel(), self._eps))  # w from C's buffers
        self.background = bool(background)
        self.last_prepare_s = 0.0
        self.last_feedback_s = 0.0
        self._prepared = False
        self._posted = False  # a background preparation was posted and not yet waited for
        self._post_s = 0.0  # the caller's time for posting it [s]

    def __del__(self) -> None:
        handle = getattr(self, "_handle", None)
        if handle:
            self._lib.rti_free(handle)
            self._handle = None

    # --------------------------------------------------------------- phases
    def prepare(self, torque_driver: float, stage_params: np.ndarray, xs: np.ndarray,
                torques: np.ndarray, *, rollout: bool) -> bool:
        """Linearise at (xs, torques); with ``rollout``, at the simulation from xs[0].

        Returns False when the linearisation is not finite.
        """
        self._collect()
        start = time.perf_counter()
        ptrs = self._load(stage_params, xs, torques)
        ok = self._lib.rti_prepare(self._handle, float(torque_driver), ptrs["_p"],
                                   ptrs["_x"], ptrs["_t"], int(rollout)) == 0
        self.last_prepare_s = time.perf_counter() - start
        return ok

    def _load(self, stage_params: np.ndarray, xs: np.ndarray,
              torques: np.ndarray) -> dict[str, Any]:
        """Copy a linearisation point into the C step's buffers; their pointers."""
        self._x[:] = xs
        self._t[:] = torques
        self._p[:] = stage_params
        return self._ptrs

    def feedback(self, x_in: np.ndarray, torque_driver: float) -> tuple[int, int]:
        """Solve with x_0 = x_in; returns (QP status, iterations); the plan is updated."""
        self._collect()
        start = time.perf_counter()
        self._x_in[:] = x_in
        ptrs = self._ptrs
        status = self._lib.rti_feedback(self._handle, ptrs["_x_in"], float(torque_driver),
                                        ptrs["_x"], ptrs["_t"], ptrs["_eps"], ptrs["_info"])
        self.last_feedback_s = time.perf_counter() - start
        return int(status), int(self._info[1])

    # --------------------------------------------------------------- the solver interface
    def solve(self, params: np.ndarray, lbw: np.ndarray, ubw: np.ndarray,
              w0: np.ndarray) -> SolveResult:
        """One RTI step from the warm start ``w0`` (rolled out from x_in), physical units."""
        d = self.ocp.dims
        x_in = params[: d.nx]
        torque_driver = float(params[d.nx])
        stage_params = params[d.nx + 1:].reshape(d.n, P.size)
        xs, us = self.ocp.split(w0)
        xs = xs.copy()
        xs[0] = x_in
        if not (np.isfinite(xs).all() and np.isfinite(us).all()
                and np.isfinite(params).all()):
            return self._result(False, "non_finite_input", 0)
        if not self.prepare(torque_driver, stage_params, xs, us[:, U.torque_mod], rollout=True):
            return self._result(False, "non_finite_linearisation", 0)
        self._prepared = False
        status, iterations = self.feedback(x_in, torque_driver)
        ok = status == 0
        return self._result(ok, "ok" if ok else f"{self.qp_solver}_status:{status}", iterations)

    # --------------------------------------------------------------- the classic split
    def prepare_next(self, torque_driver: float, stage_params: np.ndarray, xs: np.ndarray,
                     torques: np.ndarray) -> None:
        """Preparation for the next step, before its state is known: linearise at the
        shifted plan (no rollout). :meth:`solve_prepared` then only sets x_0 and solves.
        With ``background`` the preparation is posted to the worker thread and this returns
        at once (in the caller's thread if the worker cannot be started)."""
        finite = bool(np.isfinite(xs).all() and np.isfinite(torques).all())
        if finite and self.background:
            self._collect()
            start = time.perf_counter()
            ptrs = self._load(stage_params, xs, torques)
            self._posted = self._lib.rti_prepare_start(
                self._handle, float(torque_driver), ptrs["_p"], ptrs["_x"], ptrs["_t"]) == 0
            self._post_s = time.perf_counter() - start
            if self._posted:
                return
        self._prepared = finite and self.prepare(torque_driver, stage_params, xs, torques,
                                                 rollout=False)

    def _collect(self) -> None:
        """Wait for a posted background preparation; its outcome and time become this
        solver's (``prepared``; ``last_prepare_s``: the worker's time plus the caller's for
        posting it, so that it compares with a preparation in the caller's thread)."""
        if self._posted:
            self._posted = False
            self._prepared = self._lib.rti_prepare_wait(self._handle,
                                                        self._ptrs["_prepare_s"]) == 0
            self.last_prepare_s = float(self._prepare_s[0]) + self._post_s

    @property
    def worker_feedbacks(self) -> int:
        """Feedbacks run by the background worker so far: those that found it polling for
        its next job (a loop faster than real time), where its CPU holds the prepared QP
        in cache. The numbers are the caller's own, bit for bit."""
        return int(self._lib.rti_worker_feedbacks(self._handle))

    @property
    def worker_cpu_s(self) -> float:
        """CPU time the background worker thread has used so far [s] (0 before it started)."""
        return float(self._lib.rti_worker_cpu_s(self._handle))

    @property
    def prepared(self) -> bool:
        """True when :meth:`prepare_next` ran since the last solve (and its linearisation
        is finite; waits for a background preparation)."""
        self._collect()
        return self._prepared

    def solve_prepared(self, x_in: np.ndarray, torque_driver: float) -> SolveResult:
        """Feedback phase of the split: x_0 = x_in on the prepared QP."""
        self._collect()
        self._prepared = False
        self.last_prepare_s, prepare_s = 0.0, self.last_prepare_s
        if not np.isfinite(x_in).all():
            return self._result(False, "non_finite_input", 0)
        status, iterations = self.feedback(x_in, torque_driver)
        ok = status == 0
        result = self._result(ok, "ok" if ok else f"{self.qp_solver}_status:{status}", iterations)
        result.prepare_s = prepare_s
        result.solve_time_s = prepare_s + self.last_feedback_s
        return result

    def _result(self, ok: bool, status: str, iterations: int) -> SolveResult:
        w = np.empty(self.ocp.dims.nw)
        for index, values in self._w_parts:
            w[index] = values.ravel()
        finite = bool(np.isfinite(w).all())
        return SolveResult(w=w, success=ok and finite, status=status if finite else "non_finite",
                           solve_time_s=self.last_prepare_s + self.last_feedback_s,
                           iterations=iterations, cost=float("nan"),
                           prepare_s=self.last_prepare_s, feedback_s=self.last_feedback_s)

