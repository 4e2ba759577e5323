"""Shared fixtures of the graph tests: real node processes over Fast DDS on loopback.

Run with the project venv's Python (``.venv/bin/python -m pytest tests/graph``). Every graph
gets a random ROS_DOMAIN_ID of its own and loopback-only discovery (see
traction_control.graph.session), so these tests do not see other ROS graphs on the machine.
"""

from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path
from typing import Iterator

import pytest

# rosidl_generator_py imports lark 0.12, which imports the deprecated sre_* modules; import it
# once here so that the warning does not land in whichever test first converts a message.
with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    import rosidl_generator_py  # noqa: F401

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture(scope="session")
def repo() -> Path:
    """The repository root."""
    return REPO


@pytest.fixture(scope="session")
def venv_bin() -> Path:
    """The directory of the venv's executables (python, traction)."""
    assert sys.prefix != sys.base_prefix, (
        f"tests/graph must run with the project venv's Python, not {sys.executable}")
    return Path(sys.prefix) / "bin"


@pytest.fixture(scope="session")
def node_executables() -> Path:
    """Where the ament layout put the nodes' executables (lib/traction_control)."""
    return Path(sys.prefix) / "lib" / "traction_control"


@pytest.fixture
def isolated_env() -> Iterator[dict[str, str]]:
    """Environment for a single node process: its own domain, loopback discovery."""
    from traction_control.graph.domains import DomainLease
    from traction_control.graph.session import isolated_environment
    with DomainLease() as lease:
        yield isolated_environment(lease.domain_id)


@pytest.fixture
def domain_env(isolated_env: dict[str, str]) -> dict[str, str]:
    """Make this test process join the same isolated domain (for its own rclpy context)."""
    saved = {k: os.environ.get(k) for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS")}
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["ROS_STATIC_PEERS"] = ""
    yield isolated_env
    for key, value in saved.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value
