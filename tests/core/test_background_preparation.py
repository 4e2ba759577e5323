"""The classic split: its preparation (and, while the worker polls, its feedback) in the C
step's worker thread gives the same numbers as in the caller's thread, its failures are seen,
a forked child starts its own worker; a controller never uses a preparation left over from
another run, nor one whose plan mispredicted the state."""

from __future__ import annotations

import dataclasses
import multiprocessing
import time

import numpy as np
import pytest

from traction_control.control.fast_rti import FastRtiSolver
from traction_control.control.nmpc import TractionController, make_model
from traction_control.control.ocp import TractionOcp
from traction_control.control.predictor import PredictedState
from traction_control.estimation.state import VehicleState
from traction_control.friction.preview import FrictionPreview
from traction_control.model.internal import P, U, X
from traction_control.sim.experiment import Setup, run
from traction_control.sim.scenario import load_scenario

X_IN = np.array([150.0, 10.0, 10.0, 0.3, 0.3, 0.0, 0.0])  # spinning on wet boards
MU = 0.3


@pytest.fixture(scope="module")
def ocp(setup):
    return TractionOcp(make_model(setup.vehicle, setup.controller), setup.controller)


def _stage(ocp, mu=MU):
    sref = 0.037 * mu / 0.3
    return np.tile([mu, mu, sref, sref, 3300.0, 3300.0], (ocp.dims.n, 1))


def _steps(solver, ocp, count=6):
    """``count`` split steps from a rolled-out start; the plans and preparation times."""
    stage = _stage(ocp)
    us = np.zeros((ocp.dims.n, U.size))
    us[:, U.torque_mod] = 212.0
    xs, us = ocp.consistent_guess(X_IN, us, stage)
    x_in = X_IN.copy()
    plans, prepare_s = [], []
    for k in range(count):
        solver.prepare_next(212.0, stage, xs, us[:, U.torque_mod])
        assert solver.prepared
        result = solver.solve_prepared(x_in, 212.0 - 5.0 * k)
        assert result.success
        plans.append(result.w.copy())
        prepare_s.append(result.prepare_s)
        xs, us = ocp.split(result.w)
        xs = np.vstack([xs[1:], xs[-1:]])
        us = np.vstack([us[1:], us[-1:]])
        x_in = xs[0] * (1.0 + 1e-3 * np.sin(k + np.arange(X.size)))  # not the plan's
    return plans, prepare_s


def test_background_preparation_gives_the_same_steps_bit_for_bit(ocp) -> None:
    """Also the feedbacks the polling worker ran (steps less than 1 ms apart: from the
    second post on it polls for its next job, and takes the feedback)."""
    inline, _ = _steps(FastRtiSolver(ocp), ocp)
    solver = FastRtiSolver(ocp, background=True)
    background, prepare_s = _steps(solver, ocp)
    assert all(np.array_equal(a, b) for a, b in zip(inline, background, strict=True))
    assert all(0.0 < t < 1.0 for t in prepare_s)  # the worker's time, measured
    assert solver.worker_feedbacks >= 3


def test_a_background_preparation_that_is_not_finite_is_not_prepared(ocp) -> None:
    solver = FastRtiSolver(ocp, background=True)
    params = _stage(ocp)
    params[3, P.mu_fl] = np.nan
    xs = np.tile(X_IN, (ocp.dims.n + 1, 1))
    solver.prepare_next(212.0, params, xs, np.full(ocp.dims.n, 212.0))
    assert not solver.prepared
    result = solver.solve_prepared(X_IN, 212.0)
    assert not result.success and result.status == "condensed_status:10"  # not prepared


_FORKED: dict = {}


def _child_steps(_: int) -> list:
    solver, ocp = _FORKED["solver"], _FORKED["ocp"]
    return _steps(solver, ocp)[0]


def test_at_a_graphs_pace_the_worker_takes_no_cpu_between_preparations(ocp) -> None:
    """Posts 20 ms apart (a node at the graph's pace): the worker sleeps between them
    instead of polling for the next post (which would add up to 1 ms of CPU per post).
    The worker thread's CPU time beyond the preparations' own stays under 0.2 ms per post."""
    solver = FastRtiSolver(ocp, background=True)
    stage = _stage(ocp)
    us = np.zeros((ocp.dims.n, U.size))
    us[:, U.torque_mod] = 212.0
    xs, us = ocp.consistent_guess(X_IN, us, stage)
    assert solver.worker_cpu_s == 0.0  # not started yet
    posts, prepare_s = 10, 0.0
    solver.prepare_next(212.0, stage, xs, us[:, U.torque_mod])  # starts the worker
    time.sleep(0.02)
    assert solver.prepared
    cpu = solver.worker_cpu_s
    for _ in range(posts):
        solver.prepare_next(212.0, stage, xs, us[:, U.torque_mod])
        time.sleep(0.02)  # the preparation (about 0.2 ms) ends long before this
        assert solver.prepared
        prepare_s += solver.last_prepare_s
    extra = solver.worker_cpu_s - cpu - prepare_s
    assert extra < 0.2e-3 * posts, f"{extra * 1e3:.2f} ms of worker CPU beyond the preparations"
    solver.solve_prepared(X_IN, 212.0)
    assert solver.worker_feedbacks == 0  # a sleeping worker is not woken for a feedback


def test_a_forked_child_starts_its_own_worker(ocp) -> None:
    """A solver whose worker ran in the parent still prepares in a forked child (the
    worker thread is not inherited), with the parent's numbers."""
    solver = FastRtiSolver(ocp, background=True)
    expected, _ = _steps(solver, ocp)
    _FORKED.update(solver=solver, ocp=ocp)
    try:
        with multiprocessing.get_context("fork").Pool(1) as pool:
            plans = pool.map_async(_child_steps, [0]).get(timeout=120)[0]  # hangs: no worker
    finally:
        _FORKED.clear()
    assert all(np.array_equal(a, b) for a, b in zip(expected, plans, strict=True))


def _split(setup: Setup, background: bool) -> Setup:
    solver = dataclasses.replace(setup.controller.solver, preparation="shift",
                                 background_preparation=background)
    return dataclasses.replace(setup, controller=setup.controller.replace(solver=solver))


def test_closed_loop_with_background_preparation_is_the_inline_one(setup) -> None:
    """step-mu through the whole loop: the same trace, column by column, bit for bit (the
    solver's wall time aside)."""
    scenario = load_scenario("step-mu")
    traces = [run(_split(setup, bg), scenario, "preview").trace for bg in (False, True)]
    columns = [c for c in traces[0].arrays() if c != "solve_ms"]
    differ = [c for c in columns if not np.array_equal(traces[0][c], traces[1][c])]
    assert not differ
    assert np.max(traces[1]["solve_ms"]) > 0.0


def test_a_reused_controller_does_not_start_on_the_last_runs_preparation(setup) -> None:
    """A run ends with the next step prepared; the next run with the same controller (as
    sweeps reuse them) must not feed its first state to that QP: the second run is the
    first, bit for bit."""
    st = _split(setup, True)
    scenario = load_scenario("step-mu")
    controller = TractionController(st.vehicle, st.controller, "preview")
    first = run(st, scenario, "preview", controller=controller).trace
    second = run(st, scenario, "preview", controller=controller).trace
    assert np.array_equal(first["torque_mod_nm"], second["torque_mod_nm"])
    assert np.array_equal(first["slip_fr"], second["slip_fr"])


@pytest.mark.parametrize("tolerance, relinearised", [(0.3, (20, 200)), (1e9, (1, 1))])
def test_the_split_relinearises_where_the_plan_mispredicted_the_state(setup, tolerance,
                                                                      relinearised) -> None:
    """The non-pre-emptive NMPC spins on the wet boards (it assumes mu now ahead): there the
    plan's prediction of the slip speeds is off by more than 0.3 m/s and the step
    linearises afresh from x_in; with the check off, only the first step does."""
    st = _split(setup, False)
    st = dataclasses.replace(st, controller=st.controller.replace(solver=dataclasses.replace(
        st.controller.solver, split_max_state_deviation=tolerance)))
    controller = TractionController(st.vehicle, st.controller, "nmpc")
    run(st, load_scenario("step-mu"), "nmpc", controller=controller)
    low, high = relinearised
    assert low <= controller.relinearised <= high
    preview = TractionController(st.vehicle, st.controller, "preview")
    run(st, load_scenario("step-mu"), "preview", controller=preview)
    assert preview.relinearised == 1  # with the patch known ahead the plan holds


N_EXP = 10  # experiment preset


def _preview(mu_row: np.ndarray, accepted: bool = True) -> FrictionPreview:
    return FrictionPreview(np.zeros(N_EXP + 1), np.vstack([mu_row, mu_row]),
                           np.full((2, N_EXP + 1), 0.04), np.array([1.0, 1.0]),
                           np.array([0.11, 0.11]), 0.0, 0.0, accepted)


def _split_steps(setup_experiment: Setup, previews: list[FrictionPreview],
                 prepare: bool = True, warm: bool = False) -> TractionController:
    """A split preview controller (its state check off) after one step per preview, each
    followed by ``prepare()`` as the node does after publishing (``prepare`` False: never
    called); what it prepared each time is in its ``prepared_params``, ``counts``
    (``relinearised`` after each step) and ``commands`` (T_mod of each step). ``warm``:
    ``warm_up()`` first, as the node does (its solve is in ``warm_solves``)."""
    settings = setup_experiment.controller.replace(solver=dataclasses.replace(
        setup_experiment.controller.solver, preparation="shift", split_max_state_deviation=1e9))
    ctrl = TractionController(setup_experiment.vehicle, settings, "preview")
    if warm:
        ctrl.solve_log = []
        ctrl.warm_up()
        ctrl.warm_solves, ctrl.solve_log = ctrl.solve_log, None
    prepare_next = ctrl.solver.prepare_next
    ctrl.prepared_params, ctrl.counts, ctrl.commands = [], [], []

    def record(limit, stage_params, xs, torque):  # type: ignore[no-untyped-def]
        ctrl.prepared_params.append(np.array(stage_params))
        prepare_next(limit, stage_params, xs, torque)
    ctrl.solver.prepare_next = record
    for k, preview in enumerate(previews):
        t = 0.025 * k
        state = VehicleState(t, 2.8, 1.0 + 0.07 * k, 2.0, 10.0, 10.0, 0.1, 0.1, 0.03, 0.03,
                             3400.0, 3400.0, 150.0)
        predicted = PredictedState(t, np.array([150.0, 10.0, 10.0, 0.1, 0.1]), np.zeros(2),
                                   0.0, 0.0, 2.8, state.position_m)
        command = ctrl.step(state, predicted, preview, 212.0)
        assert command.solver_status == "ok"
        ctrl.commands.append(command.torque_mod)
        if prepare:
            ctrl.prepare()
        ctrl.counts.append(ctrl.relinearised)
    return ctrl


def test_the_preparation_follows_the_command_and_the_commands_do_not_depend_on_it(
        setup_experiment) -> None:
    """step() is the RTI's feedback: it returns the command and leaves the next step's
    preparation pending; prepare() runs it (the node calls it after publishing), and a
    step that finds it still pending runs it first. The commands are the same to the bit
    whether prepare() is called or not."""
    ahead = _preview(np.where(np.arange(N_EXP + 1) > 4, 0.3, 1.0))
    previews = [ahead] * 4
    called = _split_steps(setup_experiment, previews)
    lazy = _split_steps(setup_experiment, previews, prepare=False)
    assert len(called.prepared_params) == 4 and len(lazy.prepared_params) == 3
    assert called.commands == lazy.commands
    assert len(set(called.commands)) > 1  # the steps did act (not one passed-through value)
    assert all(np.array_equal(a, b) for a, b in zip(called.prepared_params,
                                                    lazy.prepared_params, strict=False))
    lazy.prepare()
    assert len(lazy.prepared_params) == 4
    lazy.prepare()  # nothing pending: nothing prepared
    assert len(lazy.prepared_params) == 4


def test_a_warmed_up_controller_steps_as_one_that_never_stepped(setup_experiment) -> None:
    """warm_up() (one solve on a rolling car, then a reset; the node's first command is
    then not late) leaves nothing behind: the next steps, with no reset between, are a
    fresh controller's, bit for bit."""
    ahead = _preview(np.where(np.arange(N_EXP + 1) > 4, 0.3, 1.0))
    previews = [ahead] * 3 + [_preview(np.full(N_EXP + 1, 1.0), accepted=False)]
    fresh = _split_steps(setup_experiment, previews)
    warmed = _split_steps(setup_experiment, previews, warm=True)
    assert [r.status for r in warmed.warm_solves] == ["ok"]
    assert warmed.commands == fresh.commands and warmed.counts == fresh.counts
    assert all(np.array_equal(a, b) for a, b in zip(warmed.prepared_params,
                                                    fresh.prepared_params, strict=True))


def test_the_prepared_qp_has_the_previews_last_node(setup_experiment) -> None:
    """Shifted by one node, the preview's node N (which the step's own stages 0..N-1 do not
    use) becomes the next step's last stage: low friction at node N only is prepared for
    the last stage, and nowhere else."""
    mu = np.where(np.arange(N_EXP + 1) == N_EXP, 0.3, 1.0)
    ctrl = _split_steps(setup_experiment, [_preview(mu)])
    (prepared,) = ctrl.prepared_params
    assert prepared.shape == (N_EXP, P.size)
    assert np.array_equal(prepared[:, P.mu_fl], mu[1:]) and np.array_equal(
        prepared[:, P.mu_fr], mu[1:])


def test_a_refused_preview_acts_on_the_step_it_arrives(setup_experiment) -> None:
    """The prepared QP has the preview of the step before. When the map server refuses the
    map (its preview then holds mu under the wheels now along the horizon) or takes it back,
    that step linearises afresh instead of acting on the friction it no longer trusts;
    previews of the same source take the prepared QP."""
    ahead = _preview(np.where(np.arange(N_EXP + 1) > 4, 0.3, 1.0))
    refused = _preview(np.full(N_EXP + 1, 1.0), accepted=False)
    ctrl = _split_steps(setup_experiment, [ahead] * 3 + [refused] * 3 + [ahead] * 2)
    assert ctrl.counts == [1, 1, 1, 2, 2, 2, 3, 3]
