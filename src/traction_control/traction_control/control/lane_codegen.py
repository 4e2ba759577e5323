"""C source that evaluates a CasADi SX function on four inputs at once (AVX2 lanes).

CasADi's generated code evaluates one input at a time, in scalar double arithmetic. The
RTI's preparation evaluates the stage function at N independent points (the stages of
the shifted plan), so four of them can share each instruction of a 256-bit vector unit.
:func:`lane_source` walks the function's instruction list (``instruction_id``,
``instruction_input``, ``instruction_output``, ``instruction_constant``) and writes each
operation once, on a GCC vector of four doubles. Two modes:

``exact`` (equal to the scalar code to the bit):

- ``+ - * /`` and the square root are the vector unit's, which IEEE 754 rounds exactly
  like the scalar ones; there is no fused multiply-add (the function is compiled for
  ``avx2`` without ``fma``) and nothing is reordered.
- ``sin``, ``cos``, ``atan`` call the C library's scalar functions lane by lane (a vector
  maths library rounds differently).

``fast`` (equal to the scalar code to rounding, about 1e-15 relative):

- divisions by one value (the same slot, not rewritten in between) share one
  reciprocal, ``a / b`` becoming ``a * (1 / b)``: a vector division costs as much as
  several multiplications, and the fast RTI's substep has 218 divisions by 54 distinct
  values;
- with ``vector_math``, ``sin``, ``cos`` and ``atan`` of four lanes are one call of
  glibc's vector maths library (libmvec, ``_ZGVdN4v_*``, within 4 ulp; link ``-lmvec``).

Memory layout, for ``arg[i]`` and ``res[i]`` alike: the nonzeros of input (output) ``i``
of the four lanes interleaved, nonzero-major: element ``nz`` of lane ``l`` is at
``4 * nz + l``.

The emitted file defines ``int NAME(const double **arg, double **res)`` (returns 0) and
``int NAME_supported(void)`` (1 when the CPU runs AVX2). :func:`lane_pipeline_source`
writes a composition first -> middle x repeats -> last (:class:`StagePipeline`) the same
way, with each body once and a loop, so that a stage of many substeps stays small code
(inlined, the experiment preset's 25 substeps would be 37 000 operations). Built anywhere
but on x86-64 with GCC or Clang, ``NAME_supported`` returns 0 and ``NAME`` returns 1
without evaluating, and callers use the scalar function instead.
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca

LANES = 4

_BINARY = {ca.OP_ADD: "+", ca.OP_SUB: "-", ca.OP_MUL: "*", ca.OP_DIV: "/"}
_LIBM = {ca.OP_SIN: "sin", ca.OP_COS: "cos", ca.OP_ATAN: "atan"}

_HEADER = """\
#if (defined(__x86_64__) || defined(__i386__)) && (defined(__GNUC__) || defined(__clang__))
#include <math.h>
#include <string.h>
#include <immintrin.h>
typedef double tc_lanes_t __attribute__((vector_size(32)));
#define TC_LANES_ATTR __attribute__((target("avx2")))
#define TC_LANES_INLINE static inline TC_LANES_ATTR __attribute__((always_inline))
"""
_LANE_BY_LANE = """\
#define TC_LANES_FN(f) TC_LANES_INLINE \\
    tc_lanes_t tc_lanes_##f(tc_lanes_t x) { \\
        return (tc_lanes_t){f(x[0]), f(x[1]), f(x[2]), f(x[3])}; }
"""
_VECTOR_MATH = """\
#define TC_LANES_FN(f) __m256d _ZGVdN4v_##f(__m256d); TC_LANES_INLINE \\
    tc_lanes_t tc_lanes_##f(tc_lanes_t x) { return (tc_lanes_t)_ZGVdN4v_##f((__m256d)x); }
"""
_FUNCTIONS = """\
TC_LANES_FN(sin)
TC_LANES_FN(cos)
TC_LANES_FN(atan)
TC_LANES_INLINE tc_lanes_t tc_lanes_sqrt(tc_lanes_t x) {
    return (tc_lanes_t)_mm256_sqrt_pd((__m256d)x); }
"""


@dataclasses.dataclass(frozen=True)
class LaneMode:
    """How the lanes compute: ``exact`` (to the bit as the scalar code), or not exact,
    with shared reciprocals and, with ``vector_math``, libmvec's sin/cos/atan (see the
    module's description)."""

    exact: bool = True
    vector_math: bool = False

    @property
    def name(self) -> str:
        """``exact``, ``fast`` or ``fast, libmvec``."""
        return "exact" if self.exact else "fast, libmvec" if self.vector_math else "fast"

    def header(self) -> str:
        math = _VECTOR_MATH if self.vector_math and not self.exact else _LANE_BY_LANE
        return _HEADER + math + _FUNCTIONS


EXACT = LaneMode()


def _constant(value: float) -> str:
    if math.isnan(value):
        text = "NAN"
    elif math.isinf(value):
        text = "INFINITY" if value > 0 else "-INFINITY"
    else:
        text = repr(float(value))
    return "(tc_lanes_t){" + ", ".join([text] * LANES) + "}"


def _shared_denominators(fun: ca.Function) -> dict[int, tuple[int, bool]]:
    """For each division by a value that other divisions divide by too (the same work
    slot, not rewritten in between): instruction -> (the number of that value's
    reciprocal, whether it is the first of them, which computes it)."""
    version: dict[int, int] = {}
    divisions: dict[tuple[int, int], list[int]] = {}
    for k in range(fun.n_instructions()):
        op = fun.instruction_id(k)
        if op == ca.OP_DIV:
            slot = fun.instruction_input(k)[1]
            divisions.setdefault((slot, version.get(slot, 0)), []).append(k)
        if op != ca.OP_OUTPUT:
            slot = fun.instruction_output(k)[0]
            version[slot] = version.get(slot, 0) + 1
    shared = [ks for ks in divisions.values() if len(ks) > 1]
    return {k: (number, k == ks[0]) for number, ks in enumerate(shared) for k in ks}


def _statement(fun: ca.Function, k: int,
               reciprocals: dict[int, tuple[int, bool]] | None = None) -> str:
    op = fun.instruction_id(k)
    ins = fun.instruction_input(k)
    out = fun.instruction_output(k)
    if op == ca.OP_DIV and reciprocals and k in reciprocals:
        number, first = reciprocals[k]
        product = f"w{out[0]} = w{ins[0]} * r{number};"
        return f"r{number} = {_constant(1.0)} / w{ins[1]}; {product}" if first else product
    if op == ca.OP_INPUT:  # a NULL input is zero, as in CasADi's generated code
        return (f"if (arg[{ins[0]}]) memcpy(&w{out[0]}, arg[{ins[0]}] + {LANES * ins[1]}, "
                f"sizeof(tc_lanes_t)); else w{out[0]} = {_constant(0.0)};")
    if op == ca.OP_OUTPUT:
        return (f"if (res[{out[0]}]) memcpy(res[{out[0]}] + {LANES * out[1]}, &w{ins[0]}, "
                "sizeof(tc_lanes_t));")
    if op == ca.OP_CONST:
        return f"w{out[0]} = {_constant(fun.instruction_constant(k))};"
    if op in _BINARY:
        return f"w{out[0]} = w{ins[0]} {_BINARY[op]} w{ins[1]};"
    if op == ca.OP_NEG:
        return f"w{out[0]} = -w{ins[0]};"
    if op == ca.OP_TWICE:
        return f"w{out[0]} = w{ins[0]} + w{ins[0]};"
    if op == ca.OP_SQ:
        return f"w{out[0]} = w{ins[0]} * w{ins[0]};"
    if op == ca.OP_INV:
        return f"w{out[0]} = {_constant(1.0)} / w{ins[0]};"
    if op == ca.OP_SQRT:
        return f"w{out[0]} = tc_lanes_sqrt(w{ins[0]});"
    if op in _LIBM:
        return f"w{out[0]} = tc_lanes_{_LIBM[op]}(w{ins[0]});"
    names = {getattr(ca, a): a for a in dir(ca) if a.startswith("OP_")}
    raise ValueError(f"lane code generation: operation {names.get(op, op)} of function "
                     f"{fun.name()!r} is not supported (supported: + - * / neg twice sq inv "
                     "sqrt sin cos atan)")


@dataclasses.dataclass(frozen=True)
class StagePipeline:
    """A function evaluated as ``first``, then ``middle`` ``repeats`` times, then ``last``.

    All three are SX Functions that take the pipeline's inputs after their first one:
    ``first(*inputs) -> z``, ``middle(z, *inputs) -> z``, ``last(z, *inputs) -> outputs``.
    Generated code then holds each body once (a loop calls ``middle``), as CasADi's code
    for the same composition in MX does.
    """

    first: ca.Function
    middle: ca.Function
    repeats: int
    last: ca.Function

    def composed(self, name: str) -> ca.Function:
        """The pipeline as one MX Function calling its SX functions in sequence: CasADi's
        generated code for it holds each body once, as the lane code does (the substep is
        called, not inlined once per substep: 2.60 against 2.85 us per stage for the fast
        RTI's stage at the simulation preset)."""
        inputs = [ca.MX.sym(self.first.name_in(i), self.first.sparsity_in(i))
                  for i in range(self.first.n_in())]
        z = self.first(*inputs)
        for _ in range(self.repeats):
            z = self.middle(z, *inputs)
        out = self.last(z, *inputs)
        return ca.Function(name, inputs, list(out) if isinstance(out, tuple) else [out])


def _body(fun: ca.Function, name: str, storage: str, mode: LaneMode) -> list[str]:
    if not fun.is_a("SXFunction"):
        fun = fun.expand()
    reciprocals = {} if mode.exact else _shared_denominators(fun)
    work = ", ".join(f"w{j}" for j in range(fun.sz_w()))
    slots = [f"    tc_lanes_t {work};"] if fun.sz_w() else []
    count = len({number for number, _ in reciprocals.values()})
    if count:
        slots.append(f"    tc_lanes_t {', '.join(f'r{j}' for j in range(count))};")
    return [f"{storage}TC_LANES_ATTR int {name}(const double **arg, double **res) {{", *slots,
            *(f"    {_statement(fun, k, reciprocals)}" for k in range(fun.n_instructions())),
            "    return 0;", "}"]


def _wrap(name: str, comment: str, code: list[str], mode: LaneMode) -> str:
    return "\n".join([
        f"/* {name}: {comment} on {LANES} lanes ({mode.name}), generated by "
        "traction_control.control.lane_codegen */",
        mode.header(),
        f"int {name}_supported(void) {{ return __builtin_cpu_supports(\"avx2\"); }}",
        *code,
        "#else",
        f"int {name}_supported(void) {{ return 0; }}",
        f"int {name}(const double **arg, double **res) {{ (void)arg; (void)res; return 1; }}",
        "#endif",
        "",
    ])


def lane_source(fun: ca.Function, name: str, mode: LaneMode = EXACT) -> str:
    """The C source of ``fun`` (an SX Function, or one that expands to SX) on four
    lanes, as described in the module's docstring.

    Raises:
        ValueError: if ``fun`` uses an operation this generator does not write.
    """
    return _wrap(name, fun.name(), _body(fun, name, "", mode), mode)


def lane_pipeline_source(pipe: StagePipeline, name: str, mode: LaneMode = EXACT) -> str:
    """The C source of ``pipe`` on four lanes: ``NAME(arg, res)`` with the pipeline's
    inputs and ``last``'s outputs, laid out as in :func:`lane_source`.

    Raises:
        ValueError: if a function uses an operation this generator does not write, or
            ``middle`` does not map z to a z of the same size.
    """
    nz = pipe.first.nnz_out(0)
    if pipe.middle.nnz_in(0) != nz or pipe.middle.nnz_out(0) != nz or pipe.last.nnz_in(0) != nz:
        raise ValueError(f"lane pipeline {name}: first, middle and last disagree on the size "
                         "of the carried vector")
    n_in = pipe.first.n_in()
    rest = ", ".join(f"arg[{i}]" for i in range(n_in))
    driver = [
        f"TC_LANES_ATTR int {name}(const double **arg, double **res) {{",
        f"    double z[2][{LANES * nz}];",
        "    double *zr[1] = {z[0]};",
        f"    {name}_first(arg, zr);",
        f"    for (int k = 0; k < {pipe.repeats}; ++k) {{",
        f"        const double *za[{n_in + 1}] = {{z[k % 2], {rest}}};",
        "        double *zn[1] = {z[(k + 1) % 2]};",
        f"        {name}_middle(za, zn);",
        "    }",
        f"    const double *la[{n_in + 1}] = {{z[{pipe.repeats % 2}], {rest}}};",
        f"    return {name}_last(la, res);",
        "}",
    ]
    code = [*_body(pipe.first, f"{name}_first", "static ", mode),
            *_body(pipe.middle, f"{name}_middle", "static ", mode),
            *_body(pipe.last, f"{name}_last", "static ", mode), *driver]
    return _wrap(name, f"{pipe.first.name()}, {pipe.middle.name()} x {pipe.repeats}, "
                 f"{pipe.last.name()}", code, mode)
