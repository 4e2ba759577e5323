"""Controller settings from ``config/controller.yaml`` (Table 1 presets, weights, solver)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from traction_control.errors import ConfigError
from traction_control.params import bounded, from_mapping, load_yaml, register
from traction_control.paths import config_file

CONFIGURATIONS = ("passive", "nmpc", "preview", "preview-nocomp")
PRESETS = ("experiment", "simulation")
SOLVERS = ("fast", "rti", "ipopt")
PREPARATIONS = ("rollout", "shift")
STAGE_LANES = ("fast", "exact", "off")


@register
@dataclasses.dataclass(frozen=True)
class Horizon:
    """Discretisation of the horizon: H_P = N T_s (Table 1)."""

    horizon_steps: int = bounded(1, 500, "N")
    step_s: float = bounded(1e-4, 0.2, "T_s [s]")
    integration_step_s: float = bounded(1e-5, 0.05, "integration step [s]")

    @property
    def horizon_s(self) -> float:
        """H_P = N T_s [s]."""
        return self.horizon_steps * self.step_s


@register
@dataclasses.dataclass(frozen=True)
class ModelSettings:
    """Low-speed regularisation of the slip ratio."""

    slip_regularisation_speed_mps: float = bounded(0.01, 5.0, "v_reg [m/s]")
    control_floor_speed_mps: float = bounded(0.01, 10.0, "v_ctrl [m/s]")


@register
@dataclasses.dataclass(frozen=True)
class ReferenceSlip:
    """Reference slip of eq. (18)."""

    fraction_of_peak: float = bounded(0.1, 1.0, "sigma_ref / sigma_peak [-]")
    min_mu: float = bounded(0.01, 1.0, "lowest mu used [-]")


@register
@dataclasses.dataclass(frozen=True)
class Weights:
    """Stage-cost weights of eq. (23)."""

    slack: float = bounded(0.0, 1e12, "W_eps [1]")
    torque: float = bounded(0.0, 1e6, "W_T [1/(N m)^2]")
    integral: float = bounded(0.0, 1e12, "W_int [1/s^2]")


@register
@dataclasses.dataclass(frozen=True)
class IntegralSettings:
    """Anti-windup of the integral states e_int carried between steps."""

    limit_s: float = bounded(0.0, 10.0, "|e_int| clamp [s]")


@register
@dataclasses.dataclass(frozen=True)
class SolverSettings:
    """Which solver and its termination.

    ``fast``: the real-time iteration as one compiled C step (default), its QP solved by
    ``qp_solver`` (``condensed``: projected Newton on the condensed torque QP, default;
    ``hpipm``: HPIPM's interior point on the OCP QP); ``rti``: the same iteration
    through CasADi's ``conic`` interface, ``rti_iterations`` per step (runs without a
    compiler); ``ipopt``: IPOPT with the exact Hessian on the same OCP to ``tol`` (the
    converged reference).

    ``preparation`` (fast): ``shift`` (default) is the classic split, linearising at the
    shifted plan right after the command, with ``background_preparation`` in the C step's
    worker thread while the command goes out; ``rollout`` linearises at the warm start
    simulated from x_in, once x_in is known. The prepared QP is used only while x_in stays
    within ``split_max_state_deviation`` nominal magnitudes (the OCP's scaling, largest
    over the states) of the state the plan predicted; otherwise that step linearises
    afresh with a rollout from x_in.

    ``stage_lanes`` (fast): how the preparation linearises the N stages. ``fast``
    (default): four per call on AVX2 lanes, divisions by one value sharing its reciprocal
    and sin/cos/atan from glibc's vector maths library where it is installed: equal to the
    one-stage code to rounding (about 1e-15 relative). ``exact``: four per call, equal to
    the one-stage code to the bit. ``off``: one at a time. Without AVX2 both lane modes run
    one at a time.
    """

    rti_iterations: int = bounded(1, 100, "SQP iterations per step of rti")
    qp_iter_max: int = bounded(1, 1000, "QP solver iterations at most (fast)")
    qp_tol: float = bounded(1e-14, 1e-1, "QP solver tolerance (fast)")
    qp_block_stages: int = bounded(1, 1000, "OCP stages per QP stage, partial condensing (fast)")
    rti_torque_damping_s: float = bounded(
        0.0, 1e4, "proximal weight x T_s on the scaled torque step [s]")
    split_max_state_deviation: float = bounded(
        0.0, 1e9, "shift: largest |x_in - predicted x_0| / x_nominal for which the prepared "
        "QP is used [-]")
    max_iter: int = bounded(1, 10000, "iterations of ipopt")
    tol: float = bounded(1e-14, 1.0, "KKT tolerance of ipopt")
    hpipm_mode: str = "robust"
    qp_solver: str = "condensed"
    preparation: str = "shift"
    background_preparation: bool = True
    stage_lanes: str = "fast"
    kind: str = "fast"


@dataclasses.dataclass(frozen=True)
class ControllerSettings:
    """All controller settings, with the horizon of the selected preset."""

    preset: str
    horizon: Horizon
    integrator: str
    model: ModelSettings
    reference_slip: ReferenceSlip
    weights: Weights
    integral: IntegralSettings
    solver: SolverSettings

    def replace(self, **changes: Any) -> "ControllerSettings":
        """A copy with top-level fields replaced."""
        return dataclasses.replace(self, **changes)


def load_controller_settings(path: Path | None = None, *, preset: str | None = None,
                             solver: str | None = None) -> ControllerSettings:
    """Load ``config/controller.yaml``; ``preset``/``solver`` override the file's choice.

    Raises:
        ConfigError: naming the field that is missing or out of range.
    """
    path = path or config_file("controller.yaml")
    data = load_yaml(path)
    where = path.name
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping")
    known = {"preset", "presets", "integrator", "model", "reference_slip", "weights",
             "integral", "solver"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; expected {sorted(known)}")
    name = preset or data.get("preset")
    if name not in PRESETS:
        raise ConfigError(f"{where}: preset={name!r}: expected one of {PRESETS}")
    presets = data.get("presets") or {}
    if name not in presets:
        raise ConfigError(f"{where}: presets.{name}: missing")
    horizon = from_mapping(Horizon, presets[name], f"{where}: presets.{name}")
    integrator = data.get("integrator", "ros2")
    if integrator not in ("ros2", "rk4"):
        raise ConfigError(f"{where}: integrator={integrator!r}: expected ros2 or rk4")
    solver_cfg = from_mapping(SolverSettings, data.get("solver"), f"{where}: solver")
    kind = solver or solver_cfg.kind
    if kind not in SOLVERS:
        raise ConfigError(f"{where}: solver.kind={kind!r}: expected one of {SOLVERS}")
    if solver_cfg.preparation not in PREPARATIONS:
        raise ConfigError(f"{where}: solver.preparation={solver_cfg.preparation!r}: expected "
                          f"one of {PREPARATIONS}")
    if solver_cfg.hpipm_mode not in ("speed_abs", "speed", "balance", "robust"):
        raise ConfigError(f"{where}: solver.hpipm_mode={solver_cfg.hpipm_mode!r}: expected "
                          "speed_abs, speed, balance or robust")
    if solver_cfg.stage_lanes not in STAGE_LANES:
        raise ConfigError(f"{where}: solver.stage_lanes={solver_cfg.stage_lanes!r}: expected "
                          f"one of {STAGE_LANES}")
    if solver_cfg.qp_solver not in ("condensed", "hpipm"):
        raise ConfigError(f"{where}: solver.qp_solver={solver_cfg.qp_solver!r}: expected "
                          "condensed or hpipm")
    solver_cfg = dataclasses.replace(solver_cfg, kind=kind)
    return ControllerSettings(
        preset=name, horizon=horizon, integrator=integrator,
        model=from_mapping(ModelSettings, data.get("model"), f"{where}: model"),
        reference_slip=from_mapping(ReferenceSlip, data.get("reference_slip"),
                                    f"{where}: reference_slip"),
        weights=from_mapping(Weights, data.get("weights"), f"{where}: weights"),
        integral=from_mapping(IntegralSettings, data.get("integral"), f"{where}: integral"),
        solver=solver_cfg)
