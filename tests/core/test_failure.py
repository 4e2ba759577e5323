"""A failed or non-finite solve gives the defined safe output and is counted."""

from __future__ import annotations

import numpy as np

from traction_control.control.nmpc import TractionController
from traction_control.control.predictor import PredictedState
from traction_control.control.solution import SolveResult
from traction_control.estimation.state import VehicleState
from traction_control.friction.preview import FrictionPreview

N = 10


class FlakySolver:
    """Wraps the real solver; fails (NaN, no success) on the steps listed."""

    def __init__(self, inner, fail_on: set[int]) -> None:
        self.inner, self.fail_on, self.calls = inner, fail_on, 0

    def solve(self, params, lbw, ubw, w0):
        self.calls += 1
        result = self.inner.solve(params, lbw, ubw, w0)
        if self.calls in self.fail_on:
            return SolveResult(np.full_like(result.w, np.nan), False, "injected", 0.0, 1, np.nan)
        return result


def _inputs(slip: float):
    state = VehicleState(1.0, 2.8, 1.0, 2.0, 10.0, 10.0, slip, slip, slip / 2.9, slip / 2.9,
                         3400, 3400, 150.0)
    predicted = PredictedState(1.0, np.array([150.0, 10.0, 10.0, slip, slip]), np.zeros(2), 0.0,
                               0.0, 2.8, 1.0)
    mu = np.full(N + 1, 0.3)
    preview = FrictionPreview(np.zeros(N + 1), np.vstack([mu, mu]), np.full((2, N + 1), 0.036),
                              np.array([0.3, 0.3]), np.array([0.036, 0.036]), 0.0, 0.0, True)
    return state, predicted, preview


def test_failures_follow_the_last_plan_then_hold_then_count(setup_experiment,
                                                            preview_controller_exp):
    base = preview_controller_exp
    ctrl = TractionController(setup_experiment.vehicle, setup_experiment.controller, "preview",
                              ocp=base.ocp, solver=FlakySolver(base.solver, fail_on={2, 3}))
    ctrl.reset()
    state, predicted, preview = _inputs(slip=1.0)  # heavy spin on low mu
    first = ctrl.step(state, predicted, preview, 212.0)
    assert first.solver_status == "ok"
    plan_torque = first.plan_controls[:, 0]
    second = ctrl.step(state, predicted, preview, 212.0)
    third = ctrl.step(state, predicted, preview, 212.0)
    assert (second.mode, second.solver_status) == ("fallback", "failed")
    assert second.torque_mod == np.clip(plan_torque[1], 0.0, 212.0)  # plan's torque for now
    assert third.torque_mod == np.clip(plan_torque[2], 0.0, 212.0)
    assert ctrl.failures == 2 and third.solver_failures == 2
    assert ctrl.step(state, predicted, preview, 212.0).solver_status == "ok"


def test_failure_without_plan_holds_while_slipping_and_passes_otherwise(setup_experiment,
                                                                        preview_controller_exp):
    base = preview_controller_exp
    ctrl = TractionController(setup_experiment.vehicle, setup_experiment.controller, "preview",
                              ocp=base.ocp,
                              solver=FlakySolver(base.solver, fail_on=set(range(100))))
    ctrl.reset()
    spinning = _inputs(slip=1.0)
    out = ctrl.step(*spinning, 212.0)
    assert out.mode == "fallback" and out.torque_mod == 212.0  # nothing to hold yet
    ctrl._last = out.__class__(**{**out.__dict__, "torque_mod": 40.0})
    assert ctrl.step(*spinning, 212.0).torque_mod == 40.0     # slipping: hold, never raise
    assert ctrl.step(*spinning, 30.0).torque_mod == 30.0      # and never above the driver
    calm = _inputs(slip=0.0)
    assert ctrl.step(*calm, 212.0).torque_mod == 212.0        # not slipping: pass through
    assert ctrl.failures == 4
