"""C code generation of CasADi functions, compiled once and cached by a hash.

The generated C source is a deterministic image of the formulation (model, horizon,
weights, integrator), so its SHA-256 (with the compiler command and the CasADi
version) names the shared library in the cache. A changed formulation produces a
different source and is compiled anew; an unchanged one loads in milliseconds.
Parallel processes (sweeps, tests) serialise the compile with a file lock and
publish the library atomically.

Without a C compiler the functions run in CasADi's virtual machine, slower but
identical in value; :func:`compile_functions` says so once on stderr.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any, Sequence

import casadi as ca

from traction_control.control.native_function import NativeFunction
from traction_control.errors import SolverError

COMPILER_FLAGS = ("-O1", "-fPIC", "-shared")
_warned_no_compiler = False


def cache_dir() -> Path:
    """``$TRACTION_CACHE_DIR`` or ``~/.cache/traction_control/codegen``."""
    env = os.environ.get("TRACTION_CACHE_DIR")
    base = Path(env) if env else Path.home() / ".cache" / "traction_control"
    return base / "codegen"


def compiler() -> str | None:
    """The C compiler to use (``$CC`` or gcc/cc on the PATH), or None."""
    for candidate in (os.environ.get("CC"), "gcc", "cc"):
        if candidate and shutil.which(candidate):
            return candidate
    return None


def generate_source(functions: Sequence[ca.Function], name: str) -> str:
    """The C source of ``functions`` as one translation unit."""
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for fun in functions:
            gen.add(fun)
        gen.generate(tmp + os.sep)
        return (Path(tmp) / f"{name}.c").read_text(encoding="utf-8")


def nlp_dependencies_source(solver: ca.Function, name: str) -> str:
    """The C source of an NLP solver's functions (objective, constraints, derivatives)."""
    with tempfile.TemporaryDirectory() as tmp:
        here = os.getcwd()
        os.chdir(tmp)
        try:
            solver.generate_dependencies(f"{name}.c", {"with_header": False})
            return (Path(tmp) / f"{name}.c").read_text(encoding="utf-8")
        finally:
            os.chdir(here)


def library_key(source: str, cc: str, flags: Sequence[str] = ()) -> str:
    """Hash of what determines the binary: source, compiler, flags, CasADi version."""
    digest = hashlib.sha256()
    for part in (source, cc, " ".join(COMPILER_FLAGS), " ".join(flags),
                 ca.CasadiMeta.version()):
        digest.update(part.encode("utf-8"))
        digest.update(b"\0")
    return digest.hexdigest()[:24]


def compile_functions(functions: Sequence[ca.Function], name: str, *, use_codegen: bool = True,
                      native: bool = False) -> tuple[dict[str, Any], str]:
    """Compiled versions of ``functions`` (by their names), and where they came from.

    Args:
        native: call the compiled code directly (:class:`~traction_control.control.
            native_function.NativeFunction`: NumPy in and out, dense inputs and outputs,
            no symbolic use) instead of through ``ca.external``.

    Returns:
        (functions by name, origin) with origin ``"compiled:<path>"``, ``"cache:<path>"``
        or ``"vm"`` (CasADi virtual machine: codegen off or no compiler).

    Raises:
        SolverError: when the compiler runs but fails (its output is in the message).
    """
    global _warned_no_compiler
    by_name = {f.name(): f for f in functions}
    cc = compiler() if use_codegen else None
    if cc is None:
        if use_codegen and not _warned_no_compiler:
            print("traction_control: no C compiler found ($CC, gcc, cc); the NMPC runs in "
                  "CasADi's virtual machine (same results, slower). Install gcc for speed.",
                  file=sys.stderr)
            _warned_no_compiler = True
        return by_name, "vm"
    library, origin = compiled_library(generate_source(functions, name), name, cc)
    if native:
        return {n: NativeFunction(library, f) for n, f in by_name.items()}, origin
    return {n: ca.external(n, str(library)) for n in by_name}, origin


def compiled_library(source: str | dict[str, str], name: str, cc: str,
                     flags: Sequence[str] = ()) -> tuple[Path, str]:
    """The cached shared library built from ``source``, compiling it if needed.

    Args:
        source: one C source, or several by file name (compiled together).
        flags: extra compiler and linker flags (include paths, libraries).

    Returns:
        (path, origin) with origin ``compiled:<path>`` or ``cache:<path>``.
    """
    sources = {f"{name}.c": source} if isinstance(source, str) else dict(source)
    key = library_key("\0".join(f"{k}\0{v}" for k, v in sorted(sources.items())), cc, flags)
    directory = cache_dir()
    directory.mkdir(parents=True, exist_ok=True)
    library = directory / f"{name}_{key}.so"
    origin = f"cache:{library}"
    if not library.exists():
        with open(directory / f".{name}_{key}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if not library.exists():
                _compile(sources, library, cc, flags)
                origin = f"compiled:{library}"
    return library, origin


def _compile(sources: dict[str, str], library: Path, cc: str, flags: Sequence[str]) -> None:
    with tempfile.TemporaryDirectory(dir=library.parent) as tmp:
        paths = []
        for file_name, text in sources.items():
            path = Path(tmp) / file_name
            path.write_text(text, encoding="utf-8")
            paths.append(str(path))
        out = Path(tmp) / library.name
        proc = subprocess.run([cc, *COMPILER_FLAGS, *paths, "-o", str(out), *flags],
                              capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise SolverError(f"compiling the NMPC functions with {cc} failed "
                              f"(exit {proc.returncode}):\n{proc.stderr[-2000:]}")
        os.replace(out, library)
