"""Build and install a rosidl interface package with plain CMake into the venv prefix.

The ROS 2 wheels make the venv a ROS prefix, so an ament_cmake package configures against
it (``CMAKE_PREFIX_PATH=<venv>``) and installs into it (``CMAKE_INSTALL_PREFIX=<venv>``):
the message libraries land in ``<venv>/lib``, the Python classes in site-packages and the
package in the ament index. Needs cmake and a C/C++ compiler on PATH, and the CMake path fix
(``fix_ros_cmake_paths.py``) done first.

Each step's output goes to ``<build>/<step>.log``; a failing step prints its last lines.

Usage: ``.venv/bin/python src/setup/build_msgs.py --source msgs/traction_msgs
--build build/traction_msgs --prefix .venv``
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

TAIL_LINES = 40


class SetupError(Exception):
    """A set-up step cannot go on; the message says what is wrong and what to do."""


def require_tools() -> None:
    """Fail early, with the fix, when cmake or a compiler is missing."""
    missing = [tool for tool in ("cmake", "cc", "c++") if shutil.which(tool) is None]
    if missing:
        raise SetupError(f"{', '.join(missing)} not found on PATH: building the interface "
                         f"package needs cmake and a C/C++ compiler "
                         f"(on Debian: apt-get install cmake build-essential)")


def build_env(prefix: Path) -> dict[str, str]:
    """Return the environment for cmake: the venv prefix and nothing from another ROS."""
    env = dict(os.environ)
    env["CMAKE_PREFIX_PATH"] = str(prefix)
    env["AMENT_PREFIX_PATH"] = str(prefix)
    # Let the venv's Python bootstrap its own LD_LIBRARY_PATH (ros_wheels_bootstrapper).
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    return env


def run_step(step: str, command: list[str], *, log: Path, env: dict[str, str],
             package: str) -> None:
    """Run one step with its output in ``log``.

    Raises:
        SetupError: when the step exits non-zero; the message has the log's last lines.
    """
    print(f"build_msgs: {package}: {step} (log: {log})", flush=True)
    with log.open("w", encoding="utf-8") as out:
        out.write("$ " + " ".join(command) + "\n")
        out.flush()
        completed = subprocess.run(command, stdout=out, stderr=subprocess.STDOUT, env=env,
                                   check=False)
    if completed.returncode != 0:
        lines = log.read_text(encoding="utf-8", errors="replace").splitlines()
        tail = "\n".join(lines[-TAIL_LINES:])
        raise SetupError(f"{package}: cmake {step} failed (exit {completed.returncode}); "
                         f"last {min(TAIL_LINES, len(lines))} lines of {log}:\n{tail}")


def check_import(package: str, python: Path, env: dict[str, str]) -> None:
    """Import the installed message classes with the venv's Python.

    Raises:
        SetupError: when the import fails.
    """
    code = f"import {package}.msg, rclpy.serialization"
    completed = subprocess.run([str(python), "-c", code], env=env, capture_output=True,
                               text=True, check=False)
    if completed.returncode != 0:
        raise SetupError(f"{package} built and installed, but `{python} -c \"{code}\"` "
                         f"failed:\n{completed.stderr.strip()}")


def build(source: Path, build_dir: Path, prefix: Path) -> None:
    """Configure, build, install and check one interface package."""
    require_tools()
    for required in ("CMakeLists.txt", "package.xml"):
        if not (source / required).is_file():
            raise SetupError(f"{source}/{required} not found")
    try:
        package = ET.parse(source / "package.xml").getroot().findtext("name", "").strip()
    except ET.ParseError as exc:
        raise SetupError(f"{source}/package.xml: {exc}") from exc
    if not package:
        raise SetupError(f"{source}/package.xml has no <name>")
    python = prefix / "bin" / "python"
    if not python.exists():
        raise SetupError(f"{python} not found: is {prefix} the project venv?")
    build_dir.mkdir(parents=True, exist_ok=True)
    env = build_env(prefix)
    run_step("configure", [
        "cmake", "-S", str(source), "-B", str(build_dir),
        f"-DCMAKE_INSTALL_PREFIX={prefix}",
        f"-DCMAKE_PREFIX_PATH={prefix}",
        f"-DPython3_EXECUTABLE={python}",
        "-DCMAKE_BUILD_TYPE=Release",
        "-DBUILD_TESTING=OFF",
    ], log=build_dir / "configure.log", env=env, package=package)
    run_step("build", ["cmake", "--build", str(build_dir), "--parallel", str(os.cpu_count() or 1)],
             log=build_dir / "build.log", env=env, package=package)
    run_step("install", ["cmake", "--install", str(build_dir)],
             log=build_dir / "install.log", env=env, package=package)
    check_import(package, python, env)
    print(f"build_msgs: {package}: installed into {prefix}")


def main(argv: list[str] | None = None) -> int:
    """Build the package given on the command line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", type=Path, required=True, help="package source directory")
    parser.add_argument("--build", type=Path, required=True, help="CMake build directory")
    parser.add_argument("--prefix", type=Path, default=Path(sys.prefix),
                        help="ROS prefix to build against and install into (the venv)")
    args = parser.parse_args(argv)
    try:
        build(args.source.resolve(), args.build.resolve(), Path(os.path.abspath(args.prefix)))
    except SetupError as exc:
        print(f"build_msgs: error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
