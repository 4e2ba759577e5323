"""Fixtures of the V2X tests: real Zenoh sessions and a real cloud service on loopback, real
node processes over Fast DDS on an isolated ROS domain.

Run with the project venv's Python (``.venv/bin/python -m pytest tests/v2x``).
"""

from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path
from typing import Iterator

import pytest

with warnings.catch_warnings():  # rosidl's lark imports the deprecated sre_* modules
    warnings.simplefilter("ignore", DeprecationWarning)
    import rosidl_generator_py  # noqa: F401

sys.path.insert(0, str(Path(__file__).parent))

from v2x_helpers import CloudService, Probe  # noqa: E402

from traction_control.graph.dds import PROFILE_VARIABLES, write_profile  # noqa: E402
from traction_control.graph.domains import DomainLease  # noqa: E402
from traction_control.graph.processes import ProcessGroup  # noqa: E402
from traction_control.graph.session import isolated_environment  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def repo() -> Path:
    """The repository root."""
    return REPO


@pytest.fixture(scope="session")
def node_executables() -> Path:
    """Where the ament layout put the nodes' executables (lib/traction_control)."""
    assert sys.prefix != sys.base_prefix, "tests/v2x must run with the project venv's Python"
    return Path(sys.prefix) / "lib" / "traction_control"


@pytest.fixture
def domain_env(tmp_path: Path) -> Iterator[dict[str, str]]:
    """Environment of the node processes: a random domain of their own, loopback discovery,
    the graph's quick-discovery Fast DDS profile."""
    with DomainLease() as lease:
        yield isolated_environment(lease.domain_id, write_profile(tmp_path))


@pytest.fixture
def service(tmp_path: Path) -> Iterator[CloudService]:
    """A started cloud service process (empty store) on a free loopback port."""
    svc = CloudService(tmp_path / "cloud")
    svc.start()
    yield svc
    svc.stop()


@pytest.fixture
def group() -> Iterator[ProcessGroup]:
    """Node processes started in the test; every one is stopped afterwards."""
    with ProcessGroup() as processes:
        yield processes


@pytest.fixture
def probe(domain_env: dict[str, str]) -> Iterator[Probe]:
    """The test's own participant on the nodes' domain (loopback discovery, as theirs)."""
    keys = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS", *PROFILE_VARIABLES)
    saved = {k: os.environ.get(k) for k in keys}
    os.environ.update({k: domain_env[k] for k in keys})
    p = Probe(int(domain_env["ROS_DOMAIN_ID"]))
    yield p
    p.close()
    for key, value in saved.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value
