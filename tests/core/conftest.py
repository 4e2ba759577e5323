"""Shared fixtures of the core tests: configuration loaded once, controllers built once."""

from __future__ import annotations

import dataclasses

import pytest

from traction_control.control.nmpc import TractionController
from traction_control.sim.experiment import Setup


@pytest.fixture(scope="session")
def setup() -> Setup:
    """The repository's configuration, simulation preset, RTI."""
    return Setup.load(preset="simulation")


@pytest.fixture(scope="session")
def setup_without_abs(setup: Setup) -> Setup:
    """The same, the car's anti-lock brakes switched off (``brakes.antilock.enabled``)."""
    brakes = setup.vehicle.brakes
    vehicle = dataclasses.replace(setup.vehicle, brakes=dataclasses.replace(
        brakes, antilock=dataclasses.replace(brakes.antilock, enabled=False)))
    return dataclasses.replace(setup, vehicle=vehicle)


@pytest.fixture(scope="session")
def setup_experiment() -> Setup:
    """The repository's configuration, experiment preset (N = 10), RTI."""
    return Setup.load(preset="experiment")


@pytest.fixture(scope="session")
def preview_controller_exp(setup_experiment: Setup) -> TractionController:
    """A preview controller with the small horizon, for many fast steps."""
    return TractionController(setup_experiment.vehicle, setup_experiment.controller, "preview")
