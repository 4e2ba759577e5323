"""Fixtures of the cloud tests (helpers live in ``cloud_helpers``)."""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

import pytest

from cloud_helpers import InProcessService, ServiceProcess
from traction_control.cloud.service import ServiceSettings
from traction_control.cloud.signing import write_key_pair


@pytest.fixture
def cloud(tmp_path: Path) -> Iterator[InProcessService]:
    """Router + service in this process on a free loopback port, store in tmp_path."""
    svc = InProcessService(str(tmp_path / "friction.sqlite"),
                           ServiceSettings(service_id="svc-t", max_observation_age_s=600.0,
                                           max_clock_skew_s=30.0))
    yield svc
    svc.close()


@pytest.fixture
def signing_files(tmp_path: Path) -> tuple[Path, Path]:
    """(private, public) Ed25519 PEM files."""
    private, public = tmp_path / "map_signing.key", tmp_path / "map_signing.pub"
    write_key_pair(private, public)
    return private, public


@pytest.fixture
def processes() -> Iterator[list[ServiceProcess]]:
    """Processes appended here are stopped after the test."""
    started: list[ServiceProcess] = []
    yield started
    for proc in reversed(started):
        proc.stop()
