"""Where the stack finds its configuration files.

Order: the ``TRACTION_CONFIG_DIR`` environment variable; the repository's
top-level ``config/`` (source checkout or editable install); the ament share
directory ``<prefix>/share/traction_control/config`` of the install the package
was imported from (``<prefix>/lib/pythonX.Y/site-packages/traction_control``, as
colcon installs it); the one of the running Python's prefix (the venv install).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from traction_control.errors import ConfigError

PACKAGE = "traction_control"


def config_dir() -> Path:
    """Return the directory holding ``vehicle.yaml``, ``controller.yaml``, ...

    Raises:
        ConfigError: when no candidate directory holds ``vehicle.yaml``.
    """
    candidates: list[Path] = []
    env = os.environ.get("TRACTION_CONFIG_DIR")
    if env:
        candidates.append(Path(env))
    here = Path(__file__).resolve()
    # src/traction_control/traction_control/paths.py -> repository root is parents[3]
    if len(here.parents) > 3:
        candidates.append(here.parents[3] / "config")
    if len(here.parents) > 4 and here.parents[1].name in ("site-packages", "dist-packages"):
        candidates.append(here.parents[4] / "share" / PACKAGE / "config")
    candidates.append(Path(sys.prefix) / "share" / PACKAGE / "config")
    for path in candidates:
        if (path / "vehicle.yaml").is_file():
            return path
    tried = ", ".join(str(p) for p in candidates)
    raise ConfigError(f"no configuration directory with vehicle.yaml found (tried: {tried})")


def config_file(name: str) -> Path:
    """Return the path of a file inside :func:`config_dir` (need not exist)."""
    return config_dir() / name


def scenario_file(name_or_path: str) -> Path:
    """Resolve a scenario given by name (``step-mu``) or by path.

    Raises:
        ConfigError: when neither ``name_or_path`` nor ``config/scenarios/<name>.yaml`` exists.
    """
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") and path.is_file():
        return path
    candidate = config_dir() / "scenarios" / f"{name_or_path}.yaml"
    if candidate.is_file():
        return candidate
    known = sorted(p.stem for p in (config_dir() / "scenarios").glob("*.yaml"))
    raise ConfigError(f"scenario {name_or_path!r} not found: not a file and not one of {known}")
