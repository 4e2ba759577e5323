"""The fast RTI (C on HPIPM) against the CasADi RTI and the converged reference."""

from __future__ import annotations

import numpy as np
import pytest

from traction_control.control.fast_rti import FastRtiSolver, qp_blocks
from traction_control.control.ipopt_solver import IpoptSolver
from traction_control.control.nmpc import make_model
from traction_control.control.ocp import TractionOcp
from traction_control.control.rti_solver import RtiSolver
from traction_control.model.internal import U

CASES = {  # x_in (T, omega_FL, omega_FR, s_FL, s_FR, e_FL, e_FR), mu
    "spinning on wet boards": ([150.0, 10.0, 10.0, 0.3, 0.3, 0.0, 0.0], 0.3),
    "dry, below the reference": ([200.0, 8.0, 8.0, 0.05, 0.05, 0.0, 0.0], 1.0),
    "near the wet-board peak": ([90.0, 10.0, 10.0, 0.12, 0.12, 0.0, 0.0], 0.3),
}


@pytest.fixture(scope="module")
def ocp(setup_experiment):
    return TractionOcp(make_model(setup_experiment.vehicle, setup_experiment.controller),
                       setup_experiment.controller)


def _problem(ocp, x_in, mu, torque=212.0):
    n = ocp.dims.n
    sref = 0.037 * mu / 0.3
    stage = np.tile([mu, mu, sref, sref, 3300.0, 3300.0], (n, 1))
    params = ocp.pack_params(np.array(x_in), 212.0, stage)
    lbw, ubw = ocp.bounds(np.array(x_in), 212.0)
    us = np.zeros((n, 3))
    us[:, U.torque_mod] = torque
    xs, us = ocp.consistent_guess(np.array(x_in), us, stage)
    return params, lbw, ubw, ocp.join(xs, us)


@pytest.mark.parametrize("case", CASES)
def test_fast_step_equals_the_casadi_step(ocp, case) -> None:
    """Same QP (one Gauss-Newton step from the same rolled-out guess), two interfaces."""
    x_in, mu = CASES[case]
    params, lbw, ubw, w0 = _problem(ocp, x_in, mu)
    fast = FastRtiSolver(ocp, hpipm_mode="robust")
    slow = RtiSolver(ocp, hpipm_mode="robust")
    a, b = fast.solve(params, lbw, ubw, w0), slow.solve(params, lbw, ubw, w0)
    assert a.success and b.success
    ua, ub = ocp.split(a.w)[1], ocp.split(b.w)[1]
    assert np.max(np.abs(ua[:, U.torque_mod] - ub[:, U.torque_mod])) < 0.5  # N m, of 212
    assert a.prepare_s > 0 and a.feedback_s > 0


@pytest.mark.parametrize("block_stages", [2, 5])
def test_partial_condensing_solves_the_same_qp(ocp, block_stages) -> None:
    """HPIPM's partial condensing (``block_stages`` OCP stages per QP stage) changes how
    the QP is solved, not its solution: the same step, states and slacks included."""
    x_in, mu = CASES["spinning on wet boards"]
    params, lbw, ubw, w0 = _problem(ocp, x_in, mu)
    plain = FastRtiSolver(ocp, hpipm_mode="robust", tol=1e-10)
    condensed = FastRtiSolver(ocp, hpipm_mode="robust", tol=1e-10, block_stages=block_stages)
    a, b = plain.solve(params, lbw, ubw, w0), condensed.solve(params, lbw, ubw, w0)
    assert a.success and b.success
    xa, ua = ocp.split(a.w)
    xb, ub = ocp.split(b.w)
    # N m of 212; the interior point stops within its tolerance of an active bound
    assert np.max(np.abs(ua[:, U.torque_mod] - ub[:, U.torque_mod])) < 1e-3
    assert np.allclose(xa, xb, rtol=1e-6, atol=1e-6)
    assert np.allclose(ua, ub, rtol=1e-6, atol=1e-6)
    assert not np.allclose(ua[:, U.torque_mod], ua[0, U.torque_mod])  # a real plan, not flat


def test_block_counts() -> None:
    assert qp_blocks(50, 1) == 0 and qp_blocks(50, 2) == 25 and qp_blocks(50, 3) == 17
    assert qp_blocks(10, 10) == 1 and qp_blocks(10, 11) == 1 and qp_blocks(1, 2) == 0


@pytest.mark.parametrize("case", CASES)
def test_repeated_iterations_converge_to_the_reference(ocp, setup_experiment, case) -> None:
    """RTI steps on a fixed state, each from the last plan, reach IPOPT's solution: the
    proximal term changes the path, not the fixed point. (Measured: with a weight of 10,
    the 25 ms preset's closed-loop setting, full steps near the wet-board peak cycle
    between cutting and restoring torque on this fixed state; from 30 on they converge.)"""
    x_in, mu = CASES[case]
    params, lbw, ubw, w0 = _problem(ocp, x_in, mu)
    reference = IpoptSolver(ocp, setup_experiment.controller.solver).solve(params, lbw, ubw, w0)
    assert reference.success
    fast = FastRtiSolver(ocp, hpipm_mode="robust", torque_damping=30.0)
    w = w0
    for _ in range(100):
        result = fast.solve(params, lbw, ubw, w)
        assert result.success
        w = result.w
    t_fast = ocp.split(w)[1][:, U.torque_mod]
    t_ref = ocp.split(reference.w)[1][:, U.torque_mod]
    assert np.max(np.abs(t_fast - t_ref)) < 0.1  # N m


def test_non_finite_input_is_a_failure_not_a_crash(ocp) -> None:
    x_in, mu = CASES["spinning on wet boards"]
    params, lbw, ubw, w0 = _problem(ocp, x_in, mu)
    fast = FastRtiSolver(ocp)
    params[0] = np.nan
    result = fast.solve(params, lbw, ubw, w0)
    assert not result.success and result.status == "non_finite_input"
    params[0] = 150.0
    assert fast.solve(params, lbw, ubw, w0).success  # and it recovers
