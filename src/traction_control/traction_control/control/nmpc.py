"""The traction controller: the paper's four benchmark configurations around one OCP.

* ``passive``        - no intervention, T_mod = T_driver;
* ``nmpc``           - non-pre-emptive NMPC: mu now along the horizon, no delay compensation;
* ``preview``        - pre-emptive NMPC: mu ahead (19)-(20) and delay compensation (21);
* ``preview-nocomp`` - mu ahead, but the controller assumes dt_delay = 0.

The controller owns the integral states e_int of eq. (16): between steps it integrates
the measured slip error (17) with conditional integration (only while it is reducing
torque or the slip is above its reference; reset otherwise) and a clamp, so that no
error accumulated while the driver's torque was passing through winds up the next
intervention.

Near standstill the slip ratio is ill-defined. The error (17) then uses the slip
ratio with the low-speed floor v_ctrl (:func:`~traction_control.model.internal.slip_ratio`):
below about v_ctrl the controller limits slip *speed* to sigma_ref v_ctrl instead of
slip ratio, which lets the tyre build up its force on a launch without a false
intervention, and still stops a wheel that spins up from rest on ice.
"""

from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np

from traction_control.control.command import TorqueCommand, admissible_driver_torque, safety_gate
from traction_control.control.ocp import TractionOcp
from traction_control.control.predictor import PredictedState
from traction_control.control.settings import CONFIGURATIONS, ControllerSettings
from traction_control.control.solution import SolveResult, shift_trajectory
from traction_control.control.rti_solver import RtiSolver
from traction_control.errors import ConfigError
from traction_control.estimation.state import VehicleState
from traction_control.friction.preview import FrictionPreview, is_finite_preview
from traction_control.model.internal import P, U, InternalModelParams, slip_ratio
from traction_control.params import VehicleParams


def make_model(vehicle: VehicleParams, settings: ControllerSettings) -> InternalModelParams:
    """The internal model for ``vehicle`` with the controller's regularisation."""
    return InternalModelParams.from_vehicle(
        vehicle, v_reg=settings.model.slip_regularisation_speed_mps,
        v_ctrl=settings.model.control_floor_speed_mps)


def make_solver(ocp: TractionOcp, settings: ControllerSettings) -> Any:
    """The solver named in ``settings.solver.kind``."""
    cfg = settings.solver
    if cfg.kind == "ipopt":
        from traction_control.control.ipopt_solver import IpoptSolver
        return IpoptSolver(ocp, cfg)
    damping = cfg.rti_torque_damping_s / settings.horizon.step_s
    if cfg.kind == "fast":
        from traction_control.control.codegen import compiler
        from traction_control.control.fast_rti import FastRtiSolver
        if compiler() is not None:
            return FastRtiSolver(ocp, qp_solver=cfg.qp_solver, hpipm_mode=cfg.hpipm_mode,
                                 torque_damping=damping,
                                 iter_max=cfg.qp_iter_max, tol=cfg.qp_tol,
                                 block_stages=cfg.qp_block_stages,
                                 background=cfg.preparation == "shift"
                                 and cfg.background_preparation, lanes=cfg.stage_lanes)
        print("traction_control: solver 'fast' needs a C compiler; using 'rti' (CasADi's "
              "virtual machine), same iteration, slower", file=sys.stderr)
    if cfg.kind in ("rti", "fast"):
        return RtiSolver(ocp, iterations=cfg.rti_iterations, hpipm_mode=cfg.hpipm_mode,
                         torque_damping=damping)
    raise ConfigError(f"solver.kind={cfg.kind!r}: expected fast, rti or ipopt")


class TractionController:
    """NMPC traction controller of Sec. 3 in one of :data:`CONFIGURATIONS`.

    Args:
        vehicle: vehicle parameters (the internal model derives from them).
        settings: controller settings.
        configuration: one of :data:`CONFIGURATIONS`.
        ocp, solver: reuse an already built problem/solver (sweeps build them once).
    """

    def __init__(self, vehicle: VehicleParams, settings: ControllerSettings, configuration: str,
                 *, ocp: TractionOcp | None = None, solver: Any = None) -> None:
        if configuration not in CONFIGURATIONS:
            raise ConfigError(f"controller configuration {configuration!r}: expected one of "
                              f"{CONFIGURATIONS}")
        self.configuration = configuration
        self.settings = settings
        self.step_s = settings.horizon.step_s
        self.model = ocp.model if ocp is not None else make_model(vehicle, settings)
        self.ocp: TractionOcp | None = None
        self.solver: Any = None
        if configuration != "passive":
            self.ocp = ocp or TractionOcp(self.model, settings)
            self.solver = solver or make_solver(self.ocp, settings)
            self._inv_x_nominal = 1.0 / self.ocp.w_scale[self.ocp.x_index[0]]
        self.e_int = np.zeros(2)
        self.failures = 0
        self.relinearised = 0  # split: steps that did not use the prepared QP
        self.solve_log: list[SolveResult] | None = None  # set to a list to keep every solve
        self._plan: tuple[np.ndarray, np.ndarray] | None = None
        self._plan_age = 0
        self._prepared_source: bool | None = None  # split: preview.preview of the prepared QP
        # split: the arguments of _prepare_next that the last step left to prepare()
        self._pending: tuple[np.ndarray, np.ndarray, FrictionPreview, VehicleState,
                             float] | None = None
        self._last: TorqueCommand | None = None
        self._static_fz = vehicle.static_front_wheel_load_n  # warm_up's loads [N]

    @property
    def uses_preview(self) -> bool:
        """True for the configurations that see mu ahead."""
        return self.configuration in ("preview", "preview-nocomp")

    def reset(self) -> None:
        """Forget integral states and the warm start (a new run)."""
        self.e_int[:] = 0.0
        self.failures = 0
        self.relinearised = 0
        self._plan = None
        self._plan_age = 0
        self._prepared_source = None
        self._pending = None
        self._last = None

    def warm_up(self) -> None:
        """Step once on a car at 10 m/s rolling without slip on mu = 1 with 100 N m asked,
        then forget it (:meth:`reset`). The first step in a process runs code and touches
        memory for the first time (0.6 ms in the controller node here, against 0.1-0.2 ms
        after); the node warms up before its first input, so that its first command is not
        late. Later steps are those of a controller that never stepped (tested)."""
        if self.ocp is None:
            return
        n, step_s, fz = self.ocp.dims.n, self.step_s, self._static_fz
        speed = 10.0
        omega = speed / self.model.radius
        state = VehicleState(0.0, speed, 0.0, 0.0, omega, omega, 0.0, 0.0, 0.0, 0.0, fz, fz,
                             0.0)
        predicted = PredictedState(0.0, np.array([0.0, omega, omega, 0.0, 0.0]), np.zeros(2),
                                   0.0, 0.0, speed, 0.0)
        preview = FrictionPreview(np.arange(n + 1) * speed * step_s, np.ones((2, n + 1)),
                                  np.full((2, n + 1), 0.1), np.ones(2), np.full(2, 0.1),
                                  0.0, 0.0, True)
        self.step(state, predicted, preview, 100.0)
        self.prepare()
        self.reset()

    # ---------------------------------------------------------------- the step
    def step(self, state: VehicleState, predicted: PredictedState, preview: FrictionPreview,
             torque_driver: float) -> TorqueCommand:
        """Decide T_mod for the current step: the RTI's feedback phase.

        With the classic split (``preparation: shift``) the preparation for the next step
        is left pending, to run once the command is out: :meth:`prepare`. A step that finds
        it still pending runs it first, so the commands do not depend on whether, or when,
        the caller calls :meth:`prepare` (tested).

        Args:
            state: the current estimate (for the integral update).
            predicted: x_in from the delay predictor (equal to ``state`` without delay).
            preview: mu and sigma_ref over the horizon.
            torque_driver: the driver's request T_m,F,driver [N m].

        Returns:
            A command with 0 <= torque_mod <= max(torque_driver, 0), finite, always.
        """
        self.prepare()
        limit = admissible_driver_torque(torque_driver)
        if self.configuration == "passive":
            return self._finish(TorqueCommand(state.time_s, limit, limit, "passive", "not_run"))
        if not (state.is_finite() and predicted.is_finite() and is_finite_preview(preview)):
            self._plan = None
            return self._finish(TorqueCommand(state.time_s, limit, limit, "passthrough", "not_run",
                                              solver_failures=self.failures))
        self._update_integral(state, preview)
        assert self.ocp is not None and self.solver is not None
        x_in = np.concatenate([predicted.x_phys, self.e_int + predicted.e_int_increment])
        split = self.settings.solver.preparation == "shift" and hasattr(self.solver, "prepare_next")
        if split and self._prepared_for(x_in, preview) and self.solver.prepared:
            # the prepared QP has its stage parameters from the last step's preparation
            result: SolveResult = self.solver.solve_prepared(x_in, limit)
        else:
            self.relinearised += split
            stage_params = self._stage_params(preview, state)
            lbw, ubw = self.ocp.bounds(x_in, limit)
            result = self.solver.solve(self.ocp.pack_params(x_in, limit, stage_params), lbw, ubw,
                                       self._initial_guess(x_in, limit, stage_params))
        if self.solve_log is not None:
            self.solve_log.append(result)
        mode = self.configuration
        if self.uses_preview and not preview.preview:  # the preview was refused
            mode = "map-fallback"
        xs: np.ndarray | None = None
        us: np.ndarray | None = None
        if result.success:
            xs, us = self.ocp.split(result.w)
            self._plan = (xs, us)
            self._plan_age = 0
            candidate = float(us[0, U.torque_mod])
            status = "ok"
            if split:
                self._pending = (xs, us, preview, state, limit)
        else:
            self.failures += 1
            candidate = self._fallback_torque(limit, state, preview)
            status, mode = "failed", "fallback"
        return self._finish(TorqueCommand(
            state.time_s, safety_gate(candidate, limit), limit, mode, status,
            solve_time_s=result.solve_time_s, solver_failures=self.failures,
            plan_states=xs, plan_controls=us))

    def prepare(self) -> None:
        """The RTI's preparation phase for the next step, if the last step left one
        pending (:meth:`_prepare_next`); nothing otherwise. Call it after the command went
        out: the node does after publishing, so that the linearisation (posted to the C
        step's worker with ``background_preparation``) is not between the inputs and
        the command."""
        if self._pending is not None:
            pending, self._pending = self._pending, None
            self._prepare_next(*pending)

    # ---------------------------------------------------------------- pieces
    def _finish(self, cmd: TorqueCommand) -> TorqueCommand:
        self._last = cmd
        return cmd

    def _update_integral(self, state: VehicleState, preview: FrictionPreview) -> None:
        """Conditional integration of the measured error (17) with a clamp."""
        v_ctrl, radius = self.model.v_ctrl, self.model.radius
        last = self._last
        active = last is not None and last.torque_mod < last.torque_driver - 1e-6
        limit = self.settings.integral.limit_s
        e_int = []
        for side, (slip_speed, omega) in enumerate(((state.slip_speed_fl, state.omega_fl),
                                                    (state.slip_speed_fr, state.omega_fr))):
            error = float(preview.sigma_ref_now[side]) - slip_ratio(slip_speed, omega, radius,
                                                                     v_ctrl, math.sqrt)
            value = self.e_int[side] + self.step_s * error if active or error < 0.0 else 0.0
            e_int.append(min(max(value, -limit), limit))
        self.e_int = np.array(e_int)

    def _stage_params(self, preview: FrictionPreview, state: VehicleState,
                      first: int = 0) -> np.ndarray:
        """The parameters of stages 0..N-1: mu and sigma_ref of the preview's nodes
        ``first``..``first``+N-1 (it has N+1; ``first`` 1: the next step's stages, the
        preview shifted by one node) and the loads of ``state``."""
        # the two mu and the two sigma_ref are adjacent in p: filled as slices
        assert (P.mu_fr, P.sigma_ref_fr) == (P.mu_fl + 1, P.sigma_ref_fl + 1)
        n = self.ocp.dims.n  # type: ignore[union-attr]
        nodes = slice(first, first + n)
        sp = np.empty((n, P.size))
        np.maximum(preview.mu[:, nodes].T, self.settings.reference_slip.min_mu,
                   out=sp[:, P.mu_fl:P.mu_fr + 1])
        sp[:, P.sigma_ref_fl:P.sigma_ref_fr + 1] = preview.sigma_ref[:, nodes].T
        sp[:, P.fz_fl] = state.fz_fl
        sp[:, P.fz_fr] = state.fz_fr
        return sp

    def _initial_guess(self, x_in: np.ndarray, limit: float,
                       stage_params: np.ndarray) -> np.ndarray:
        """Warm start: the previous plan's controls shifted by one step (the driver's
        torque when there is none), simulated from x_in (no gaps, see
        :meth:`TractionOcp.consistent_guess`). A solver that simulates the guess itself
        (``rolls_out``: the fast RTI, in its C step) gets the shifted plan as it is."""
        assert self.ocp is not None
        if self._plan is not None:
            xs, us = self._plan
            for _ in range(self._plan_age + 1):
                xs, us = shift_trajectory(xs, us, x_in)
        else:
            xs = np.tile(x_in, (self.ocp.dims.n + 1, 1))
            us = np.zeros((self.ocp.dims.n, U.size))
            us[:, U.torque_mod] = limit
        us[:, U.torque_mod] = np.clip(us[:, U.torque_mod], 0.0, limit)
        if not getattr(self.solver, "rolls_out", False):
            xs, us = self.ocp.consistent_guess(x_in, us, stage_params)
        return self.ocp.join(xs, us)

    def _prepared_for(self, x_in: np.ndarray, preview: FrictionPreview) -> bool:
        """Split: whether the prepared QP may take ``x_in`` and this step's preview. It is
        the last step's, linearised along that step's plan with that step's preview shifted
        by one node (as RTI schemes take parameters in their preparation: a new map acts
        from the next step on). It is used right after that step succeeded (not after a
        reset, a passthrough or a failure); while the friction comes from where it came
        then (``preview.preview``: a preview refused, or accepted again, changes what mu
        ahead is and acts on the step it arrives); and while x_in is within
        ``split_max_state_deviation`` nominal magnitudes of the state the plan predicted
        (in a spin with no friction ahead known, the model mispredicts the slip speeds by
        more than that, and the plan is a poor linearisation point)."""
        if self._plan is None or self._plan_age != 0 or preview.preview != self._prepared_source:
            return False
        predicted = self._plan[0][1]  # where _prepare_next shifted the plan to start
        deviation = np.abs(x_in - predicted) * self._inv_x_nominal
        return bool(deviation.max() <= self.settings.solver.split_max_state_deviation)

    def _prepare_next(self, xs: np.ndarray, us: np.ndarray, preview: FrictionPreview,
                      state: VehicleState, limit: float) -> None:
        """Classic RTI split: linearise for the next step now, at the plan shifted by one
        step, with the preview shifted by one node (its nodes 1..N: constant speed, as
        eq. 20 assumes) and this step's loads."""
        xs_next, us_next = shift_trajectory(xs, us, xs[1])
        params_next = self._stage_params(preview, state, first=1)
        self._prepared_source = preview.preview
        # min(max(T, 0), limit): np.clip's result, without its Python wrapper
        self.solver.prepare_next(limit, params_next, xs_next,
                                 np.minimum(np.maximum(us_next[:, U.torque_mod], 0.0), limit))

    def _fallback_torque(self, limit: float, state: VehicleState,
                         preview: FrictionPreview) -> float:
        """Safe output after a failed solve (then clamped to [0, T_driver] by the gate).

        1. While the last successful plan still covers this instant (fewer than N steps
           old), follow it: its torque for now.
        2. Otherwise, if a front wheel slips more than its reference, hold the last
           command (no increase while slipping).
        3. Otherwise pass the driver's request through.
        """
        if self._plan is not None:
            self._plan_age += 1
            controls = self._plan[1]
            if self._plan_age < len(controls):
                return float(controls[self._plan_age, U.torque_mod])
            self._plan = None
        slipping = min(preview.sigma_ref_now[0] - state.slip_ratio_fl,
                       preview.sigma_ref_now[1] - state.slip_ratio_fr) < 0.0
        if slipping and self._last is not None:
            return self._last.torque_mod
        return limit
