"""The sources, tests and setup scripts pass ruff with ``config/ruff.toml`` (pyflakes,
pycodestyle and bugbear, lines up to 100 characters); the package and the setup scripts pass
mypy with ``config/mypy.ini``."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / "config" / "ruff.toml"
MYPY_CONFIG = REPO / "config" / "mypy.ini"


def _ruff(*paths: Path | str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ruff", "check", "--config", str(CONFIG),
                           "--no-cache", *map(str, paths)],
                          cwd=REPO, capture_output=True, text=True, timeout=120)


def test_the_repository_passes_ruff() -> None:
    done = _ruff("src", "tests", "msgs")
    assert done.returncode == 0, done.stdout + done.stderr


def test_the_configuration_finds_what_it_is_meant_to(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("import os\n\nx = [1, 2]\ny = '" + "a" * 100 + "'\n"
                   "for i, j in zip(x, x):\n    pass\n", encoding="utf-8")
    done = _ruff(bad)
    assert done.returncode == 1, done.stdout + done.stderr
    for code in ("F401", "E501", "B905", "B007"):  # unused import, long line, zip, loop vars
        assert code in done.stdout, (code, done.stdout)


def _mypy(cache: Path, *paths: Path | str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mypy", "--config-file", str(MYPY_CONFIG),
                           "--cache-dir", str(cache), *map(str, paths)],
                          cwd=REPO, capture_output=True, text=True, timeout=300)


def test_the_package_and_the_setup_scripts_pass_mypy(tmp_path: Path) -> None:
    done = _mypy(tmp_path / "cache", "src/traction_control/traction_control", "src/setup")
    assert done.returncode == 0, done.stdout + done.stderr


def test_the_mypy_configuration_finds_what_it_is_meant_to(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("from typing import Optional\n\n\n"
                   "def f(x: int) -> str:\n    return x\n\n\n"
                   "def g(y: Optional[int]) -> int:\n    return y + 1\n\n\n"
                   "def h():\n    return len(3)\n\n\n"
                   "def k(x: list) -> None:\n    pass\n\n\n"
                   "z = 1  # type: ignore[assignment]\n", encoding="utf-8")
    done = _mypy(tmp_path / "cache", bad)
    assert done.returncode == 1, done.stdout + done.stderr
    # a wrong return type, None not handled, an unannotated function (refused, and its body
    # checked), a generic without its type argument, an unused ignore
    for code in ("[return-value]", "[operator]", "[no-untyped-def]", "[arg-type]", "[type-arg]",
                 "[unused-ignore]"):
        assert code in done.stdout, (code, done.stdout)
