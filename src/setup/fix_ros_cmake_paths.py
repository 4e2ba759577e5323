"""Rewrite the wheel build machine's Python paths in the venv's exported CMake files.

The ROS 2 wheels on PyPI export CMake targets (``<prefix>/share/*/cmake/*.cmake``) whose
``INTERFACE_INCLUDE_DIRECTORIES`` name the wheel build machine's interpreter, e.g.
``/opt/python/cp311-cp311/include/python3.11`` and
``/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include``. CMake refuses
such targets ("Imported target ... includes non-existent path"), so no interface package
builds against the venv until those two paths name this interpreter's include directory and
the installed numpy's include directory.

Idempotent: a second run finds nothing left to rewrite. Run it with the venv's Python::

    .venv/bin/python src/setup/fix_ros_cmake_paths.py --prefix .venv
"""

from __future__ import annotations

import argparse
import re
import sys
import sysconfig
from pathlib import Path

# The two kinds of path the wheels carry (any CPython tag, any minor version).
_BUILD_ROOT = r"/opt/python/cp3\d+-cp3\d+t?"
_NUMPY_INCLUDE = re.compile(_BUILD_ROOT + r"/lib/python3\.\d+t?/site-packages/numpy/_core/include")
_PYTHON_INCLUDE = re.compile(_BUILD_ROOT + r"/include/python3\.\d+t?")
_ANY_BUILD_PATH = re.compile(_BUILD_ROOT + r"[^\s;\"']*")


class SetupError(Exception):
    """A set-up step cannot go on; the message says what is wrong and what to do."""


def python_include_dir() -> Path:
    """Return this interpreter's C header directory (the one holding ``Python.h``).

    Raises:
        SetupError: when the headers are not installed.
    """
    include = Path(sysconfig.get_paths()["include"])
    if not (include / "Python.h").is_file():
        raise SetupError(
            f"Python.h not found in {include}: the interpreter's development headers are "
            f"missing (on Debian: apt-get install python3-dev)"
        )
    return include


def numpy_include_dir() -> Path:
    """Return the installed numpy's C header directory.

    Raises:
        SetupError: when numpy is not importable from this interpreter.
    """
    try:
        import numpy  # noqa: PLC0415 - only needed here
    except ImportError as exc:
        raise SetupError(f"numpy is not importable from {sys.executable}: {exc}") from exc
    include = Path(numpy.get_include())
    if not (include / "numpy" / "arrayobject.h").is_file():
        raise SetupError(f"numpy headers missing: {include}/numpy/arrayobject.h not found")
    return include


def cmake_files(prefix: Path) -> list[Path]:
    """Return the exported CMake files of every package installed in ``prefix``."""
    files = set(prefix.glob("share/*/cmake/*.cmake"))
    files.update(prefix.glob("lib/cmake/**/*.cmake"))
    return sorted(files)


def fix_file(path: Path, *, python_include: Path, numpy_include: Path) -> bool:
    """Rewrite the build machine's paths in one file; return True when it changed."""
    text = path.read_text(encoding="utf-8")
    if "/opt/python/" not in text:
        return False
    new = _NUMPY_INCLUDE.sub(str(numpy_include), text)
    new = _PYTHON_INCLUDE.sub(str(python_include), new)
    if new == text:
        return False
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(new, encoding="utf-8")
    tmp.replace(path)
    return True


def main(argv: list[str] | None = None) -> int:
    """Fix every CMake file under the prefix; fail when a build-machine path is left."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--prefix", type=Path, default=Path(sys.prefix),
                        help="ROS prefix to fix (default: this interpreter's prefix)")
    args = parser.parse_args(argv)
    prefix: Path = args.prefix.resolve()
    try:
        files = cmake_files(prefix)
        if not files:
            raise SetupError(f"no CMake files under {prefix}/share/*/cmake: are the ROS wheels "
                             f"installed in this prefix?")
        python_include = python_include_dir()
        numpy_include = numpy_include_dir()
        changed = [f for f in files
                   if fix_file(f, python_include=python_include, numpy_include=numpy_include)]
        left = [(f, m.group(0)) for f in files
                for m in _ANY_BUILD_PATH.finditer(f.read_text(encoding="utf-8"))]
        if left:
            shown = "\n  ".join(f"{f}: {p}" for f, p in left[:10])
            raise SetupError(f"{len(left)} wheel build-machine path(s) this script does not know "
                             f"how to rewrite:\n  {shown}")
    except SetupError as exc:
        print(f"fix_ros_cmake_paths: error: {exc}", file=sys.stderr)
        return 1
    print(f"fix_ros_cmake_paths: {len(changed)} of {len(files)} CMake files rewritten "
          f"(Python headers: {python_include}; numpy headers: {numpy_include})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
