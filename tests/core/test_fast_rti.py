"""The fast RTI (compiled C; condensed QP or HPIPM) against the CasADi RTI and the
converged reference."""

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


@pytest.fixture(scope="module")
def ocp_sim(setup):
    return TractionOcp(make_model(setup.vehicle, setup.controller), setup.controller)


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
    fast = FastRtiSolver(ocp, qp_solver="hpipm", hpipm_mode="robust")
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
    plain = FastRtiSolver(ocp, qp_solver="hpipm", hpipm_mode="robust", tol=1e-10)
    condensed = FastRtiSolver(ocp, qp_solver="hpipm", hpipm_mode="robust", tol=1e-10,
                              block_stages=block_stages)
    a, b = plain.solve(params, lbw, ubw, w0), condensed.solve(params, lbw, ubw, w0)
    assert a.success and b.success
    xa, ua = ocp.split(a.w)
    xb, ub = ocp.split(b.w)
    # N m of 212; the interior point stops within its tolerance of an active bound
    assert np.max(np.abs(ua[:, U.torque_mod] - ub[:, U.torque_mod])) < 1e-3
    assert np.allclose(xa, xb, rtol=1e-6, atol=1e-6)
    assert np.allclose(ua[:, 1:], ub[:, 1:], rtol=1e-6, atol=1e-6)  # slacks
    assert not np.allclose(ua[:, U.torque_mod], ua[0, U.torque_mod])  # a real plan, not flat


def _assert_same_step(ocp, a, b) -> None:
    """``a`` from HPIPM at tolerance 1e-10, which on the N = 50 problems stops at its
    iteration limit at its accuracy floor (status 1) with the plan already within 1e-6
    N m of the exact solution; ``b`` from the condensed solver, converged."""
    assert a.status in ("ok", "hpipm_status:1") and np.all(np.isfinite(a.w)) and b.success
    xa, ua = ocp.split(a.w)
    xb, ub = ocp.split(b.w)
    assert np.max(np.abs(ua[:, U.torque_mod] - ub[:, U.torque_mod])) < 1e-3  # N m
    x_scale = ocp.w_scale[ocp.x_index[0]]  # torque, wheel speeds, slip speeds, integrals
    assert np.max(np.abs(xa - xb) / x_scale) < 2e-6
    assert np.max(np.abs(ua[:, 1:] - ub[:, 1:])) < 1e-7  # slacks [-]


@pytest.mark.parametrize("preset", ["experiment", "simulation"])
@pytest.mark.parametrize("case", CASES)
def test_condensed_qp_solves_the_same_qp_as_hpipm(request, preset, case) -> None:
    """One RTI step, two QP solvers: the condensed projected Newton (slacks eliminated,
    states condensed out) and HPIPM's interior point on the full OCP QP, both to tight
    tolerances, give the same torques, states and slacks."""
    ocp = request.getfixturevalue("ocp" if preset == "experiment" else "ocp_sim")
    x_in, mu = CASES[case]
    params, lbw, ubw, w0 = _problem(ocp, x_in, mu)
    hpipm = FastRtiSolver(ocp, qp_solver="hpipm", hpipm_mode="robust", tol=1e-10, iter_max=200)
    condensed = FastRtiSolver(ocp, qp_solver="condensed", tol=1e-12)
    a, b = hpipm.solve(params, lbw, ubw, w0), condensed.solve(params, lbw, ubw, w0)
    _assert_same_step(ocp, a, b)


def test_condensed_split_step_with_a_new_state_and_request(ocp_sim) -> None:
    """The classic split: linearised at a plan that is not consistent with the state
    (a gap at every stage), then solved for another x_in and another driver's request.
    The condensed QP carries x_0, the gaps and the request exactly as HPIPM does."""
    x_in, mu = CASES["near the wet-board peak"]
    params, _, _, w0 = _problem(ocp_sim, x_in, mu)
    xs, us = ocp_sim.split(w0)
    xs = xs * (1.0 + 0.02 * np.sin(np.arange(xs.size)).reshape(xs.shape))  # gaps
    stage = params[ocp_sim.dims.nx + 1:].reshape(ocp_sim.dims.n, -1)
    x_new = np.array(x_in) + np.array([5.0, 0.2, 0.1, 0.03, 0.02, 0.001, 0.0])
    results = []
    for solver in (FastRtiSolver(ocp_sim, qp_solver="hpipm", hpipm_mode="robust", tol=1e-10,
                                 iter_max=200),
                   FastRtiSolver(ocp_sim, qp_solver="condensed", tol=1e-12)):
        solver.prepare_next(212.0, stage, xs, us[:, U.torque_mod])
        assert solver.prepared
        results.append(solver.solve_prepared(x_new, 180.0))
    _assert_same_step(ocp_sim, *results)
    torques = ocp_sim.split(results[1].w)[1][:, U.torque_mod]
    assert np.all(torques <= 180.0 + 1e-9) and np.all(torques >= -1e-9)


def test_condensed_iteration_limit_is_a_failure(ocp_sim) -> None:
    """A QP stopped before it converged is reported, not passed on as a solution."""
    x_in, mu = CASES["spinning on wet boards"]
    params, lbw, ubw, w0 = _problem(ocp_sim, x_in, mu)
    result = FastRtiSolver(ocp_sim, qp_solver="condensed", iter_max=1).solve(params, lbw,
                                                                          ubw, w0)
    assert not result.success and result.status == "condensed_status:1"


def test_condensed_rollout_feedback_refuses_another_state(ocp_sim) -> None:
    """After a rollout preparation the condensed QP has no x_0 terms (the linearisation
    starts at the state): a feedback for another state is refused, not mis-solved."""
    x_in, mu = CASES["near the wet-board peak"]
    params, _, _, w0 = _problem(ocp_sim, x_in, mu)
    xs, us = ocp_sim.split(w0)
    stage = params[ocp_sim.dims.nx + 1:].reshape(ocp_sim.dims.n, -1)
    solver = FastRtiSolver(ocp_sim, qp_solver="condensed")
    assert solver.prepare(212.0, stage, xs, us[:, U.torque_mod], rollout=True)
    status, _ = solver.feedback(np.array(x_in) + np.array([1.0, 0, 0, 0, 0, 0, 0]), 212.0)
    assert status == 5
    assert solver.prepare(212.0, stage, xs, us[:, U.torque_mod], rollout=True)
    assert solver.feedback(np.array(x_in, float), 212.0)[0] == 0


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


class _Twin:
    """The condensed solver drives the loop; HPIPM solves every same QP beside it."""

    name = "fast"
    rolls_out = True

    def __init__(self, ocp) -> None:
        self.ocp = ocp
        self.condensed = FastRtiSolver(ocp, qp_solver="condensed", tol=1e-12)
        self.hpipm = FastRtiSolver(ocp, qp_solver="hpipm", hpipm_mode="robust", tol=1e-10,
                                   iter_max=200)
        self.pairs = []

    def solve(self, params, lbw, ubw, w0):
        a = self.hpipm.solve(params, lbw, ubw, w0)
        b = self.condensed.solve(params, lbw, ubw, w0)
        self.pairs.append((a, b))
        return b


@pytest.mark.parametrize("preset", ["experiment", "simulation"])
def test_condensed_and_hpipm_agree_along_the_step_mu_run(request, preset) -> None:
    """Every QP of a closed-loop step-mu run (launch, friction drop, recovery), solved by
    both: the same step each time, not only on hand-picked states."""
    from traction_control.control.nmpc import TractionController
    from traction_control.sim.experiment import run
    from traction_control.sim.scenario import load_scenario

    setup = request.getfixturevalue("setup_experiment" if preset == "experiment" else "setup")
    ocp = request.getfixturevalue("ocp" if preset == "experiment" else "ocp_sim")
    twin = _Twin(ocp)
    controller = TractionController(setup.vehicle, setup.controller, "preview", ocp=ocp,
                                    solver=twin)
    run(setup, load_scenario("step-mu"), "preview", controller=controller)
    assert len(twin.pairs) >= 80
    active = 0
    for a, b in twin.pairs:
        _assert_same_step(ocp, a, b)
        active += bool(np.any(ocp.split(b.w)[1][:, 1:] > 1e-6))
    assert active >= 10  # the slip rows were active on many of these QPs
