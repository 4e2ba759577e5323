"""Shared fixtures of the ROS tests: the venv prefix, the repository, isolated DDS settings.

These tests need the project venv made by ``make setup`` and run with its Python
(``.venv/bin/python -m pytest tests/ros``); they skip nothing.
"""

from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path
from typing import Iterator

import pytest

# The first use of any message type support imports rosidl_generator_py, which imports
# lark-parser 0.12 (the version the Jazzy wheels depend on), which imports the deprecated
# sre_parse/sre_constants modules. Import it once here so that the warnings do not land in
# (or, under -W error, fail) whichever test happens to come first.
with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    import rosidl_generator_py  # noqa: F401

from traction_control.graph.domains import DomainLease  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def repo() -> Path:
    """The repository root."""
    return REPO


@pytest.fixture(scope="session")
def prefix() -> Path:
    """The venv prefix the ROS wheels, traction_msgs and the ament layout are installed in."""
    assert sys.prefix != sys.base_prefix, (
        f"tests/ros must run with the project venv's Python (.venv/bin/python -m pytest), "
        f"not {sys.executable}"
    )
    return Path(sys.prefix)


@pytest.fixture(scope="session")
def venv_python(prefix: Path) -> Path:
    """The venv's Python, as the generated executables name it in their shebang."""
    return prefix / "bin" / "python"


@pytest.fixture
def ros_env() -> Iterator[dict[str, str]]:
    """Environment for ROS processes: loopback discovery only, a random domain of its own."""
    env = dict(os.environ)
    env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated in Jazzy; the range below replaces it
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_STATIC_PEERS"] = ""
    env["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
    env["PYTHONUNBUFFERED"] = "1"
    with DomainLease() as lease:
        env["ROS_DOMAIN_ID"] = str(lease.domain_id)
        yield env
