"""What every node loads from ``config/``: settings, the scenario and the vehicle.

The same files and loaders as :meth:`traction_control.sim.experiment.Setup.load`, without
importing the experiment module (it pulls in matplotlib, half a second per node at start-up).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Mapping

from traction_control.control.settings import ControllerSettings, load_controller_settings
from traction_control.estimation.road_frame import RoadFrame, load_road_frame
from traction_control.estimation.speed import EstimatorSettings, load_estimator_settings
from traction_control.friction.map import FrictionMap
from traction_control.params import VehicleParams, load_vehicle
from traction_control.sim.scenario import Scenario, load_scenario
from traction_control.sim.sensors import SensorSettings, load_sensor_settings


@dataclasses.dataclass(frozen=True)
class StackContext:
    """The configuration files as one node of the stack sees them.

    Attributes:
        controller: controller.yaml with the selected preset and solver.
        sensors: sensors.yaml (the plant simulator's sensor models).
        estimator: estimator.yaml.
        scenario: the experiment, or None on a vehicle (no scenario).
        vehicle: vehicle.yaml with the scenario's powertrain overrides (tau, delay), the same
            for the plant and for the controller, as in the in-process loop.
        configuration: passive, nmpc, preview or preview-nocomp.
        road: where the road is (GNSS fixes to S and back): the ``road_file`` parameter's,
            the scenario's ``geometry``, or road.yaml.
    """

    controller: ControllerSettings
    sensors: SensorSettings
    estimator: EstimatorSettings
    scenario: Scenario | None
    vehicle: VehicleParams
    configuration: str
    road: RoadFrame

    @property
    def initial_speed_mps(self) -> float:
        """V at the first sample [m/s] (0 without a scenario)."""
        return self.scenario.initial_speed_mps if self.scenario else 0.0

    @property
    def controller_map(self) -> FrictionMap | None:
        """The friction map the scenario gives the controller, or None."""
        return self.scenario.controller_map if self.scenario else None


def load_context(params: Mapping[str, object]) -> StackContext:
    """Load the files named by the common parameters (scenario, preset, solver, configuration,
    road_file).

    Raises:
        ConfigError: a file is missing or malformed (the message names the field).
    """
    controller = load_controller_settings(preset=str(params["preset"]) or None,
                                          solver=str(params["solver"]) or None)
    name = str(params["scenario"])
    scenario = load_scenario(name) if name else None
    base = load_vehicle()
    return StackContext(controller=controller, sensors=load_sensor_settings(),
                        estimator=load_estimator_settings(), scenario=scenario,
                        vehicle=scenario.vehicle(base) if scenario else base,
                        configuration=str(params["configuration"]),
                        road=_road(str(params["road_file"]), scenario))


def _road(road_file: str, scenario: Scenario | None) -> RoadFrame:
    """The ``road_file`` parameter's road, else the scenario's, else config/road.yaml."""
    if road_file:
        return load_road_frame(Path(road_file))
    return scenario.road_frame() if scenario else load_road_frame()
