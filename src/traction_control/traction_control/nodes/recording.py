"""The run's trace as the plant simulator records it (ROS-free).

The ground-truth part of each row is taken from the plant when its sensors are sampled, with
:func:`traction_control.sim.loop.trace_row` itself; the columns that come from the vehicle
stack (the command, the estimate, the reference the controller used) arrive later over the
graph and are joined by stamp when the trace is written. :class:`TraceRecorder` computes them
exactly as ``trace_row`` does (a test checks the two agree).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from traction_control.analysis.trace import COLUMNS, Trace
from traction_control.control.command import MODES, TorqueCommand
from traction_control.control.reference_slip import ReferenceSlipMap
from traction_control.errors import TractionError
from traction_control.estimation.state import VehicleState
from traction_control.friction.preview import FrictionPreview
from traction_control.model.plant import Plant
from traction_control.sim.loop import trace_row
from traction_control.sim.stack import StackOutput

STACK_COLUMNS = ("torque_driver_nm", "torque_mod_nm", "speed_est_mps", "position_est_m",
                 "ctrl_sigma_ref_fl", "ctrl_sigma_ref_fr", "mode", "solver_ok", "solve_ms")
# The plant's own columns: its ground truth at the sample (published as /sim/ground_truth).
TRUTH_COLUMNS = tuple(c for c in COLUMNS if c not in STACK_COLUMNS)

_NAN2 = np.full(2, math.nan)
_BLANK = StackOutput(
    state=VehicleState(*([math.nan] * 13)),
    preview=FrictionPreview(distances_m=_NAN2, mu=_NAN2, sigma_ref=_NAN2, mu_now=_NAN2,
                            sigma_ref_now=_NAN2, dt_delay=math.nan, dx_delay=math.nan,
                            preview=False),
    predicted=None,  # type: ignore[arg-type]  # trace_row does not read it
    command=TorqueCommand(math.nan, math.nan, math.nan, "passthrough", "not_run"))


def command_columns(command: TorqueCommand) -> dict[str, float]:
    """The trace columns of a command (as :func:`trace_row` computes them)."""
    return {"torque_driver_nm": command.torque_driver, "torque_mod_nm": command.torque_mod,
            "mode": MODES.index(command.mode),
            "solver_ok": {"ok": 1, "failed": 0}.get(command.solver_status, -1),
            "solve_ms": command.solve_time_s * 1e3}


@dataclasses.dataclass
class _Step:
    truth: dict[str, float]
    command: dict[str, float] | None = None
    applied: dict[str, float] | None = None
    estimate: dict[str, float] | None = None


class TraceRecorder:
    """Rows keyed by the sample stamp [ns], completed as the stack's messages arrive.

    Args:
        reference: eq. (18), for the true reference slip of each row (None when the truth
            comes as columns, see :meth:`truth_columns`).
    """

    def __init__(self, reference: ReferenceSlipMap | None) -> None:
        self.reference = reference
        self._steps: dict[int, _Step] = {}

    def truth(self, stamp_ns: int, plant: Plant) -> dict[str, float]:
        """The ground truth at the sample instant (call before the plant steps).

        Returns:
            Its :data:`TRUTH_COLUMNS` (what the plant publishes on /sim/ground_truth).
        """
        if self.reference is None:
            raise TractionError("TraceRecorder.truth needs the reference slip map")
        row = trace_row(plant, _BLANK, self.reference)
        truth = {c: row[c] for c in TRUTH_COLUMNS}
        self.truth_columns(stamp_ns, truth)
        return truth

    def truth_columns(self, stamp_ns: int, truth: dict[str, float]) -> None:
        """The ground truth of the sample ``stamp_ns`` as columns (e.g. read from a bag)."""
        self._steps[stamp_ns] = _Step(truth=dict(truth))

    def command(self, stamp_ns: int, command: TorqueCommand) -> None:
        """The controller's command computed for the sample ``stamp_ns``."""
        step = self._steps.get(stamp_ns)
        if step is not None and step.command is None:
            step.command = command_columns(command)

    def applied(self, stamp_ns: int, torque_driver: float, torque: float) -> None:
        """What the plant applied when no command came for ``stamp_ns`` (driver's torque)."""
        step = self._steps.get(stamp_ns)
        if step is not None:
            step.applied = command_columns(TorqueCommand(math.nan, torque, torque_driver,
                                                         "passthrough", "not_run"))

    def estimate(self, stamp_ns: int, state: VehicleState) -> None:
        """The estimate of the sample ``stamp_ns``."""
        self._note(stamp_ns, speed_est_mps=state.speed_mps, position_est_m=state.position_m)

    def preview(self, stamp_ns: int, preview: FrictionPreview) -> None:
        """The controller's reference now, from the preview of ``stamp_ns``."""
        self._note(stamp_ns, ctrl_sigma_ref_fl=preview.sigma_ref_now[0],
                   ctrl_sigma_ref_fr=preview.sigma_ref_now[1])

    def command_basis(self, stamp_ns: int, speed_mps: float, position_m: float,
                      sigma_ref: tuple[float, float]) -> None:
        """What the command of ``stamp_ns`` was computed for, as its message carries it (the
        estimate's V and S, the reference slip now), standing for :meth:`estimate` and
        :meth:`preview`; NaN values (a command passed through without a state) are not
        noted."""
        if math.isfinite(speed_mps) and math.isfinite(position_m):
            self._note(stamp_ns, speed_est_mps=speed_mps, position_est_m=position_m)
        if math.isfinite(sigma_ref[0]) and math.isfinite(sigma_ref[1]):
            self._note(stamp_ns, ctrl_sigma_ref_fl=sigma_ref[0], ctrl_sigma_ref_fr=sigma_ref[1])

    def _note(self, stamp_ns: int, **columns: float) -> None:
        step = self._steps.get(stamp_ns)
        if step is not None:
            step.estimate = {**(step.estimate or {}), **columns}

    def __len__(self) -> int:
        return len(self._steps)

    def missing(self) -> dict[str, int]:
        """Rows without a controller command, and rows without estimate/preview."""
        steps = self._steps.values()
        return {"rows_without_command": sum(s.command is None for s in steps),
                "rows_without_estimate": sum(len(s.estimate or {}) < 4 for s in steps)}

    def trace(self) -> Trace:
        """The rows in stamp order; columns nothing arrived for are NaN."""
        trace = Trace()
        blank = {c: math.nan for c in STACK_COLUMNS}
        for stamp_ns in sorted(self._steps):
            step = self._steps[stamp_ns]
            row = {**step.truth, **blank, **(step.estimate or {}),
                   **(step.command or step.applied or {})}
            trace.append(**row)
        return trace
