"""A CasADi-generated C function called directly through ctypes.

``ca.external`` calls a compiled function through CasADi's Python interface, converting
every argument to a DM and every result back: about 50 us per call on this project's
machine, several times what the plant's substeps cost in C. :class:`NativeFunction` calls
the same symbol of the same library with its arguments copied into buffers allocated once
(CasADi's C API: ``int f(const double** arg, double** res, casadi_int* iw, double* w,
int mem)`` with the work sizes from ``f_work``), for functions whose inputs and outputs are
all dense. The values are those of ``ca.external`` to the bit (tested).
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from traction_control.errors import SolverError

_CASADI_INT = ctypes.c_longlong  # casadi_int of the generated code (long long int)
DOUBLE_P = ctypes.POINTER(ctypes.c_double)


def double_pointer(array: np.ndarray) -> "ctypes._Pointer[ctypes.c_double]":
    """The C pointer to ``array``'s data (contiguous float64 only)."""
    if array.dtype != np.float64 or not array.flags["C_CONTIGUOUS"]:
        raise SolverError("internal: arrays handed to C must be contiguous float64")
    return array.ctypes.data_as(DOUBLE_P)


class NativeFunction:
    """Call ``template``'s compiled symbol in ``library`` (inputs and outputs dense).

    Calling it with one numeric argument per input returns what ``ca.Function`` would, as
    NumPy: one 2-D array per output (a tuple when there are several), each a new array.

    Raises:
        SolverError: when an input or output is not dense, or the symbol is missing.
    """

    def __init__(self, library: Path, template: ca.Function) -> None:
        self.name = template.name()
        for kind, count, sparsity in (("input", template.n_in(), template.sparsity_in),
                                      ("output", template.n_out(), template.sparsity_out)):
            for i in range(count):
                if not sparsity(i).is_dense():
                    raise SolverError(f"{self.name}: {kind} {i} is sparse; NativeFunction "
                                      "takes dense inputs and outputs only")
        self._lib = ctypes.CDLL(str(library), mode=os.RTLD_LOCAL)
        try:
            function = getattr(self._lib, self.name)
            work = getattr(self._lib, f"{self.name}_work")
        except AttributeError:
            raise SolverError(f"{library}: no generated function {self.name!r}") from None
        sizes = [_CASADI_INT() for _ in range(4)]
        work.restype = ctypes.c_int
        if work(*(ctypes.byref(s) for s in sizes)) != 0:
            raise SolverError(f"{self.name}_work failed")
        n_arg, n_res, n_iw, n_w = (max(int(s.value), 1) for s in sizes)
        self._in_shapes = [template.size_in(i) for i in range(template.n_in())]
        self._out_shapes = [template.size_out(i) for i in range(template.n_out())]
        self._inputs = [np.zeros(r * c) for r, c in self._in_shapes]
        self._outputs = [np.zeros(r * c) for r, c in self._out_shapes]
        # vectors and scalars go into and come out of their buffers as they are (their
        # column-major order is their order); only matrices are reordered
        self._vector_in = [min(shape) == 1 for shape in self._in_shapes]
        self._out_plan = [(buffer, shape, min(shape) == 1)
                          for buffer, shape in zip(self._outputs, self._out_shapes, strict=True)]
        self._arg = (DOUBLE_P * n_arg)(*(double_pointer(b) for b in self._inputs))
        self._res = (DOUBLE_P * n_res)(*(double_pointer(b) for b in self._outputs))
        self._iw = (_CASADI_INT * n_iw)()
        self._w = (ctypes.c_double * n_w)()
        function.restype = ctypes.c_int
        function.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                             ctypes.c_void_p, ctypes.c_int]
        self._function = function
        self._pointers = (ctypes.addressof(self._arg), ctypes.addressof(self._res),
                          ctypes.addressof(self._iw), ctypes.addressof(self._w))

    def __call__(self, *args: Any) -> Any:
        if len(args) != len(self._inputs):
            raise SolverError(f"{self.name}: {len(args)} arguments for {len(self._inputs)} "
                              "inputs")
        for buffer, shape, vector, value in zip(self._inputs, self._in_shapes, self._vector_in,
                                                args, strict=True):
            if vector and type(value) is float and buffer.size == 1:
                buffer[0] = value
                continue
            if (vector and type(value) is np.ndarray and value.ndim == 1
                    and value.size == buffer.size):  # the plant's states and inputs
                buffer[:] = value
                continue
            flat = (value if vector and np.ndim(value) <= 1
                    else np.asarray(value, dtype=float).reshape(-1, order="F"))  # CasADi's order
            if np.size(flat) != buffer.size:
                raise SolverError(f"{self.name}: an argument of {np.size(flat)} values for an "
                                  f"input of shape {shape}")
            buffer[:] = flat
        if self._function(*self._pointers, 0) != 0:
            raise SolverError(f"{self.name}: the generated function failed")
        out = tuple([buffer.copy().reshape(shape) if vector
                     else buffer.reshape(shape, order="F").copy()
                     for buffer, shape, vector in self._out_plan])
        return out[0] if len(out) == 1 else out

