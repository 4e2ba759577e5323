"""What every node loads from ``config/``: the setup, the scenario and the vehicle."""

from __future__ import annotations

import dataclasses
from typing import Mapping

from traction_control.friction.map import FrictionMap
from traction_control.params import VehicleParams
from traction_control.sim.experiment import Setup
from traction_control.sim.scenario import Scenario, load_scenario


@dataclasses.dataclass(frozen=True)
class StackContext:
    """The configuration files as one node of the stack sees them.

    Attributes:
        setup: vehicle, controller, sensor and estimator settings.
        scenario: the experiment, or None on a vehicle (no scenario).
        vehicle: the vehicle with the scenario's powertrain overrides (tau, delay), the same
            for the plant and for the controller, as in the in-process loop.
        configuration: passive, nmpc, preview or preview-nocomp.
    """

    setup: Setup
    scenario: Scenario | None
    vehicle: VehicleParams
    configuration: str

    @property
    def initial_speed_mps(self) -> float:
        """V at the first sample [m/s] (0 without a scenario)."""
        return self.scenario.initial_speed_mps if self.scenario else 0.0

    @property
    def controller_map(self) -> FrictionMap | None:
        """The friction map the scenario gives the controller, or None."""
        return self.scenario.controller_map if self.scenario else None


def load_context(params: Mapping[str, object]) -> StackContext:
    """Load the files named by the common parameters (scenario, preset, solver, configuration).

    Raises:
        ConfigError: a file is missing or malformed (the message names the field).
    """
    setup = Setup.load(preset=str(params["preset"]) or None, solver=str(params["solver"]) or None)
    name = str(params["scenario"])
    scenario = load_scenario(name) if name else None
    vehicle = scenario.vehicle(setup.vehicle) if scenario else setup.vehicle
    return StackContext(setup=setup, scenario=scenario, vehicle=vehicle,
                        configuration=str(params["configuration"]))
