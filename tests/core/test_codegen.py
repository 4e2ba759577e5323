"""Generated code: cached by a hash of the formulation, identical to the virtual machine."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from traction_control.control import codegen
from traction_control.control.nmpc import make_model
from traction_control.control.ocp import TractionOcp
from traction_control.errors import SolverError
from traction_control.model.plant import BATCHES, plant_functions


def _fun(scale: float) -> ca.Function:
    x = ca.SX.sym("x", 3)
    return ca.Function("tiny", [x], [scale * ca.sin(x) * ca.sumsqr(x)])


def test_cache_is_reused_and_rebuilt_when_the_formulation_changes(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("TRACTION_CACHE_DIR", str(tmp_path))
    first, origin1 = codegen.compile_functions([_fun(2.0)], "tiny")
    again, origin2 = codegen.compile_functions([_fun(2.0)], "tiny")
    other, origin3 = codegen.compile_functions([_fun(3.0)], "tiny")
    assert origin1.startswith("compiled:") and origin2.startswith("cache:")
    assert origin2.split(":", 1)[1] == origin1.split(":", 1)[1]
    assert origin3.startswith("compiled:") and origin3 != origin1
    x = [0.1, 0.2, 0.3]
    assert float(ca.norm_inf(first["tiny"](x) - _fun(2.0)(x))) < 1e-15
    assert float(ca.norm_inf(other["tiny"](x) - _fun(3.0)(x))) < 1e-15
    assert len(list(tmp_path.glob("codegen/tiny_*.so"))) == 2


def test_no_compiler_falls_back_to_the_vm_and_says_so(monkeypatch, capsys) -> None:
    monkeypatch.setattr(codegen, "compiler", lambda: None)
    monkeypatch.setattr(codegen, "_warned_no_compiler", False)
    funs, origin = codegen.compile_functions([_fun(2.0)], "tiny")
    assert origin == "vm"
    assert "no C compiler found" in capsys.readouterr().err
    assert float(funs["tiny"]([1.0, 0.0, 0.0])[0]) == pytest.approx(2.0 * np.sin(1.0))


def test_compiled_ocp_equals_the_virtual_machine(setup_experiment) -> None:
    model = make_model(setup_experiment.vehicle, setup_experiment.controller)
    compiled = TractionOcp(model, setup_experiment.controller)
    vm = TractionOcp(model, setup_experiment.controller, use_codegen=False)
    assert compiled.origin != "vm" and vm.origin == "vm"
    rng = np.random.default_rng(1)
    w = rng.uniform(0.1, 2.0, compiled.dims.nw)
    p = np.concatenate([rng.uniform(0.1, 2.0, 8),
                        np.tile([0.3, 0.5, 0.04, 0.06, 3400.0, 3500.0], compiled.dims.n)])
    for a, b in zip(compiled.fn["linearise"](w, p), vm.fn["linearise"](w, p), strict=True):
        assert float(ca.norm_inf(a - b)) <= 1e-9 * max(1.0, float(ca.norm_inf(b)))


def test_native_calls_equal_casadi_external_to_the_bit(setup) -> None:
    native, origin = plant_functions(setup.vehicle, 5e-4)
    library = Path(origin.split(":", 1)[1])
    rng = np.random.default_rng(7)
    y = np.concatenate([[8.0, 3.0], rng.uniform(20.0, 30.0, 4), rng.uniform(-0.05, 0.1, 4),
                        [300.0, 1.0]])
    mu, brake = rng.uniform(0.2, 1.0, 4), rng.uniform(0.0, 1500.0, 4)
    for name, args in (("plant_substep", (y, 250.0, mu, brake)),
                       (f"plant_steps_{BATCHES[0]}",
                        (y, rng.uniform(0, 400, BATCHES[0]), mu, brake)),
                       ("plant_outputs", (y, 250.0, mu))):
        ours = native[name](*args)
        theirs = ca.external(name, str(library))(*args)
        ours = ours if isinstance(ours, tuple) else (ours,)
        theirs = theirs if isinstance(theirs, tuple) else (theirs,)
        assert len(ours) == len(theirs)
        for a, b in zip(ours, theirs, strict=True):
            assert a.shape == b.shape and np.array_equal(a, np.asarray(b)), name
    with pytest.raises(SolverError, match="plant_substep: an argument of 3 values for an "
                                          r"input of shape \(12, 1\)"):
        native["plant_substep"](np.zeros(3), 0.0, mu, brake)
    with pytest.raises(SolverError, match="2 arguments for 4 inputs"):
        native["plant_substep"](y, 0.0)
    for one in (1.0, np.ones(1)):  # never spread over the four wheels
        with pytest.raises(SolverError, match="an argument of 1 values for an input of "
                                              r"shape \(4, 1\)"):
            native["plant_substep"](y, 0.0, one, brake)


def test_native_calls_refuse_sparse_inputs(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("TRACTION_CACHE_DIR", str(tmp_path))
    x = ca.SX.sym("x", ca.Sparsity.diag(2))
    with pytest.raises(SolverError, match="sparse_in: input 0 is sparse"):
        codegen.compile_functions([ca.Function("sparse_in", [x], [ca.sum1(ca.sum2(x))])],
                                  "sparse", native=True)
