"""Four-lane generated code (lane_codegen): equal to CasADi's scalar code to the bit
(exact mode), or to rounding (fast mode: shared reciprocals, libmvec)."""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import os

import casadi as ca
import numpy as np
import pytest

from traction_control.control.codegen import compiled_library, compiler, generate_source
from traction_control.control.fast_rti import FastRtiSolver
from traction_control.control.lane_codegen import (EXACT, LANES, LaneMode, StagePipeline,
                                                   lane_pipeline_source, lane_source)
from traction_control.control.native_function import DOUBLE_P, NativeFunction
from traction_control.control.nmpc import make_model
from traction_control.control.ocp import TractionOcp
from traction_control.errors import SolverError
from traction_control.model.internal import U


def _every_operation() -> ca.Function:
    x = ca.SX.sym("x", 3)
    y = ca.SX.sym("y")
    first = ca.sin(x[0]) * y + ca.atan(x[1]) / x[2] - ca.cos(x[2]) ** 2
    second = ca.sqrt(x[0] * x[0] + 1.0) + 1.0 / x[1] + 2.0 * x[0]
    return ca.Function("ops", [x, y], [ca.vertcat(first, second, -(x[0] * y)),
                                       ca.horzcat(x[:2], x[1:])])


FAST_MODES = [LaneMode(exact=False), LaneMode(exact=False, vector_math=True)]


def _lanes_library(fun: ca.Function, tmp_path, monkeypatch, lanes_code: str | None = None,
                   mode: LaneMode = EXACT):
    if compiler() is None:
        pytest.skip("no C compiler")
    if mode.vector_math and ctypes.util.find_library("mvec") is None:
        pytest.skip("no libmvec")
    monkeypatch.setenv("TRACTION_CACHE_DIR", str(tmp_path))
    sources = {"scalar.c": generate_source([fun], "scalar"),
               "lanes.c": lanes_code or lane_source(fun, f"{fun.name()}4", mode)}
    flags = ["-lmvec", "-lm"] if mode.vector_math else ["-lm"]
    library, _ = compiled_library(sources, "lanes_test", compiler(), flags)
    return library


def _call_lanes(library, fun: ca.Function, inputs: list[list[np.ndarray]]) -> list[np.ndarray]:
    """Call NAME4 with lane l's inputs ``inputs[l]``; outputs (nnz, LANES) per output."""
    lib = ctypes.CDLL(str(library), mode=os.RTLD_LOCAL)
    if not lib[f"{fun.name()}4_supported"]():
        pytest.skip("this CPU has no AVX2")
    packed = [np.ascontiguousarray(np.stack([np.ravel(inputs[lane][i], order="F")
                                             for lane in range(LANES)], axis=1))
              for i in range(fun.n_in())]
    outs = [np.zeros((fun.nnz_out(i), LANES)) for i in range(fun.n_out())]
    arg = (DOUBLE_P * fun.n_in())(*(p.ctypes.data_as(DOUBLE_P) for p in packed))
    res = (DOUBLE_P * fun.n_out())(*(o.ctypes.data_as(DOUBLE_P) for o in outs))
    assert lib[f"{fun.name()}4"](arg, res) == 0
    return outs


def _check_against_scalar(library, fun: ca.Function, seed: int, compare) -> None:
    """25 x LANES random (x in [-3, 3]^3, y in [-3, 3]) inputs: compare(lane, scalar) for
    every output of every lane."""
    scalar = NativeFunction(library, fun)
    rng = np.random.default_rng(seed)
    for _ in range(25):
        inputs = [[rng.uniform(-3.0, 3.0, 3), rng.uniform(-3.0, 3.0, 1)] for _ in range(LANES)]
        lanes = _call_lanes(library, fun, inputs)
        for lane in range(LANES):
            for out, value in zip(lanes, scalar(*inputs[lane]), strict=True):
                compare(out[:, lane], np.ravel(value, order="F"))


def test_lanes_equal_the_scalar_generated_code_to_the_bit(tmp_path, monkeypatch) -> None:
    fun = _every_operation()
    used = {fun.instruction_id(k) for k in range(fun.n_instructions())}
    assert {ca.OP_ADD, ca.OP_SUB, ca.OP_MUL, ca.OP_DIV, ca.OP_NEG, ca.OP_TWICE, ca.OP_SQ,
            ca.OP_INV, ca.OP_SQRT, ca.OP_SIN, ca.OP_COS, ca.OP_ATAN} <= used
    library = _lanes_library(fun, tmp_path, monkeypatch)
    _check_against_scalar(library, fun, 3, np.testing.assert_array_equal)


@pytest.mark.parametrize("mode", FAST_MODES, ids=["reciprocals", "reciprocals+libmvec"])
def test_fast_lanes_equal_the_scalar_code_to_rounding(tmp_path, monkeypatch, mode) -> None:
    """Divisions by one value share its reciprocal (the source has fewer divisions), and
    the results stay within rounding of the scalar code."""
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y")
    shared = ca.sin(x[0]) / x[2] + ca.atan(x[1]) / x[2] - x[0] / ca.cos(x[1] + y) * y
    norm = x[1] * x[1] + 1.0
    fun = ca.Function("fastops", [x, y], [ca.vertcat(shared, y / norm, x[0] / norm),
                                          ca.sqrt(x[0] * x[0] + 1.0) / x[2]])
    code = lane_source(fun, "fastops4", mode)
    assert code.count(" / w") < lane_source(fun, "fastops4").count(" / w")
    library = _lanes_library(fun, tmp_path, monkeypatch, code, mode)
    _check_against_scalar(library, fun, 11, functools.partial(np.testing.assert_allclose,
                                                              rtol=1e-13, atol=1e-13))


@pytest.mark.parametrize("repeats", [0, 1, 4, 5])
def test_a_pipeline_on_lanes_equals_casadis_mx_composition(tmp_path, monkeypatch, repeats) -> None:
    x, y = ca.SX.sym("x", 2), ca.SX.sym("y")
    z = ca.SX.sym("z", 3)
    pipe = StagePipeline(
        first=ca.Function("first", [x, y], [ca.vertcat(x * y, ca.atan(x[0]))]),
        middle=ca.Function("middle", [z, x, y], [ca.vertcat(z[1] * ca.cos(y), z[0] / z[2] + x[1],
                                                            ca.sqrt(z[2] * z[2] + 1.0))]),
        repeats=repeats,
        last=ca.Function("last", [z, x, y], [z[:2] * 0.5 - x, ca.sin(z[2]) * y]))
    composed = pipe.composed("piped")
    library = _lanes_library(composed, tmp_path, monkeypatch,
                             lane_pipeline_source(pipe, "piped4"))
    scalar = NativeFunction(library, composed)
    rng = np.random.default_rng(7)
    inputs = [[rng.uniform(0.5, 2.0, 2), rng.uniform(0.5, 2.0, 1)] for _ in range(LANES)]
    lanes = _call_lanes(library, composed, inputs)
    for lane in range(LANES):
        for out, value in zip(lanes, scalar(*inputs[lane]), strict=True):
            np.testing.assert_array_equal(out[:, lane], np.ravel(value, order="F"))
    assert not np.allclose(lanes[0][:, 0], lanes[0][:, 1])  # the lanes hold different inputs


def test_a_pipeline_whose_sizes_disagree_is_refused() -> None:
    x, z = ca.SX.sym("x"), ca.SX.sym("z", 2)
    pipe = StagePipeline(ca.Function("f", [x], [ca.vertcat(x, x)]),
                         ca.Function("m", [z, x], [z[0]]), 1,
                         ca.Function("l", [z, x], [z]))
    with pytest.raises(ValueError, match="carried vector"):
        lane_pipeline_source(pipe, "bad4")


def test_an_unknown_lane_mode_is_refused(setup) -> None:
    ocp = TractionOcp(make_model(setup.vehicle, setup.controller), setup.controller)
    with pytest.raises(SolverError,
                       match=r"lanes=True: expected one of \('fast', 'exact', 'off'\)"):
        FastRtiSolver(ocp, lanes=True)  # type: ignore[arg-type]


def test_unsupported_operations_are_named() -> None:
    x = ca.SX.sym("x")
    with pytest.raises(ValueError, match="OP_EXP.*'bad'"):
        lane_source(ca.Function("bad", [x], [ca.exp(x)]), "bad4")


@pytest.mark.parametrize("preset_fixture", ["setup_experiment", "setup"])
@pytest.mark.parametrize("preparation", ["shift", "rollout"])
@pytest.mark.parametrize("mode", ["exact", "fast"])
def test_preparation_on_lanes_equals_one_stage_at_a_time(request, preset_fixture,
                                                         preparation, mode) -> None:
    """N = 10 and N = 50 (the last group of four stages is partly beyond the horizon); the
    split's preparation at the shifted plan, and a full step with its rollout (simulated
    with the map alone, then linearised on lanes): exact lanes give the same step to the
    bit, fast lanes to rounding."""
    setup = request.getfixturevalue(preset_fixture)
    ocp = TractionOcp(make_model(setup.vehicle, setup.controller), setup.controller)
    solvers = [FastRtiSolver(ocp, torque_damping=50.0, lanes=on) for on in ("off", mode)]
    if solvers[1].lanes != LANES:
        pytest.skip("this CPU has no AVX2")
    assert solvers[0].lanes == 1 and solvers[0].lane_mode == "off"
    assert solvers[1].lane_mode.startswith(mode)
    n = ocp.dims.n
    rng = np.random.default_rng(5)
    x_in = np.array([150.0, 10.0, 10.0, 0.3, 0.3, 0.001, 0.0]) * (1 + 0.1 * rng.standard_normal(7))
    stage = np.tile([0.3, 0.35, 0.03, 0.035, 3300.0, 3400.0], (n, 1))
    stage *= 1 + 0.05 * rng.standard_normal((n, 6))
    us = np.zeros((n, 3))
    us[:, U.torque_mod] = 150.0 + 10.0 * rng.standard_normal(n)
    xs = ocp.rollout(x_in, us, stage) * (1 + 1e-3 * rng.standard_normal((n + 1, 7)))
    results = []
    for solver in solvers:
        if preparation == "shift":
            solver.prepare_next(212.0, stage, xs.copy(), us[:, U.torque_mod].copy())
            results.append(solver.solve_prepared(x_in, 212.0))
        else:
            lbw, ubw = ocp.bounds(x_in, 212.0)
            results.append(solver.solve(ocp.pack_params(x_in, 212.0, stage), lbw, ubw,
                                        ocp.join(xs, us)))
    assert all(r.success for r in results)
    if mode == "exact":
        np.testing.assert_array_equal(results[0].w, results[1].w)
    else:
        np.testing.assert_allclose(results[1].w, results[0].w, rtol=1e-10, atol=1e-12)
    assert np.ptp(ocp.split(results[0].w)[1][:, U.torque_mod]) > 1.0  # a real plan
