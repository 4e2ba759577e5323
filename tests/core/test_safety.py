"""The controller may only reduce torque: 0 <= T_mod <= T_driver, finite, for any input."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from traction_control.control.command import safety_gate
from traction_control.control.predictor import PredictedState
from traction_control.estimation.state import VehicleState
from traction_control.friction.preview import FrictionPreview

N = 10  # experiment preset
anything = st.floats(allow_nan=True, allow_infinity=True, width=64)
plausible = st.floats(min_value=-50.0, max_value=300.0)
value = st.one_of(anything, plausible)


def _limit(t_driver: float) -> float:
    return max(t_driver, 0.0) if math.isfinite(t_driver) else 0.0


@given(candidate=anything, t_driver=anything)
def test_gate_bounds_every_candidate(candidate: float, t_driver: float) -> None:
    out = safety_gate(candidate, t_driver)
    assert math.isfinite(out) and 0.0 <= out <= _limit(t_driver)


state_fields = st.tuples(*[value] * 13)


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(fields=state_fields, x_phys=st.lists(value, min_size=5, max_size=5),
       mu=st.lists(value, min_size=2, max_size=2), sref=st.lists(value, min_size=2, max_size=2),
       t_driver=value, mu_scalar=st.one_of(st.floats(0.05, 1.5), anything))
def test_controller_output_is_bounded_for_any_input(preview_controller_exp, fields, x_phys, mu,
                                                    sref, t_driver, mu_scalar) -> None:
    ctrl = preview_controller_exp
    state = VehicleState(*fields)
    predicted = PredictedState(0.0, np.array(x_phys), np.zeros(2), 0.0, 0.0, 1.0, 0.0)
    mu_row = np.full(N + 1, mu_scalar)
    preview = FrictionPreview(np.zeros(N + 1), np.vstack([mu_row, mu_row]),
                              np.full((2, N + 1), 0.04), np.array(mu), np.array(sref), 0.0, 0.0,
                              True)
    cmd = ctrl.step(state, predicted, preview, t_driver)
    assert math.isfinite(cmd.torque_mod)
    assert 0.0 <= cmd.torque_mod <= _limit(t_driver)


def test_plausible_state_is_solved_and_bounded(preview_controller_exp) -> None:
    """A sane input runs the solver (mode preview, status ok) and respects the bound."""
    ctrl = preview_controller_exp
    ctrl.reset()
    state = VehicleState(1.0, 2.8, 1.0, 2.0, 10.0, 10.0, 0.1, 0.1, 0.03, 0.03, 3400, 3400, 150.0)
    predicted = PredictedState(1.0, np.array([150.0, 10.0, 10.0, 0.1, 0.1]), np.zeros(2), 0.0,
                               0.0, 2.8, 1.0)
    mu = np.where(np.arange(N + 1) > 4, 0.3, 1.0)
    preview = FrictionPreview(np.zeros(N + 1), np.vstack([mu, mu]), np.full((2, N + 1), 0.04),
                              np.array([1.0, 1.0]), np.array([0.11, 0.11]), 0.0, 0.0, True)
    cmd = ctrl.step(state, predicted, preview, 212.0)
    assert cmd.mode == "preview" and cmd.solver_status == "ok"
    assert 0.0 <= cmd.torque_mod < 212.0  # low friction ahead: the torque is reduced


finite = st.one_of(st.floats(min_value=-1e6, max_value=1e6),
                   st.floats(min_value=-5.0, max_value=50.0))


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(fields=st.tuples(*[finite] * 13), x_phys=st.lists(finite, min_size=5, max_size=5),
       t_driver=st.floats(min_value=-100.0, max_value=1e4), mu=st.floats(0.0, 1.5),
       sref=st.floats(0.0, 0.5))
def test_controller_output_is_bounded_for_any_finite_input(preview_controller_exp, fields, x_phys,
                                                           t_driver, mu, sref) -> None:
    """Finite inputs reach the solver (or its failure path): still bounded and finite."""
    ctrl = preview_controller_exp
    state = VehicleState(*fields)
    predicted = PredictedState(0.0, np.array(x_phys), np.zeros(2), 0.0, 0.0, 1.0, 0.0)
    row = np.full(N + 1, mu)
    preview = FrictionPreview(np.zeros(N + 1), np.vstack([row, row]), np.full((2, N + 1), sref),
                              np.array([mu, mu]), np.array([sref, sref]), 0.0, 0.0, True)
    cmd = ctrl.step(state, predicted, preview, t_driver)
    assert math.isfinite(cmd.torque_mod)
    assert 0.0 <= cmd.torque_mod <= max(t_driver, 0.0)
    assert cmd.mode in ("preview", "fallback")
