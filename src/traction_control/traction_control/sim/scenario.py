"""Experiments as YAML files in ``config/scenarios/``.

A scenario names the road's ground-truth friction per side, what the controller's
map says about it (by default the road itself; optionally shifted or scaled, or an
entirely different list of segments), the driver's pedal, the run length, the
initial speed, powertrain overrides (tau, delay), the noise seed, and whether the car has a
GNSS receiver (``gnss:``, a mapping of changes to sensors.yaml's receiver, may be empty)
and where the road lies (``geometry:``, as config/road.yaml: a polyline of WGS84 points or
a straight road's anchor and heading).
A malformed file is refused with a :class:`~traction_control.errors.ScenarioError` naming the field.
"""

from __future__ import annotations

import dataclasses
import math

from typing import Any

from traction_control.errors import ConfigError, FrictionMapError, ScenarioError
from traction_control.estimation.road_frame import RoadFrame, load_road_frame, parse_road_frame
from traction_control.friction.map import FrictionMap
from traction_control.params import Powertrain, VehicleParams, from_mapping, load_yaml
from traction_control.paths import scenario_file
from traction_control.sim.driver import DriverProfile
from traction_control.sim.sensors import GnssReceiver, SensorSettings

_KEYS = {"description", "duration_s", "initial_speed_mps", "seed", "driver", "road", "map",
         "powertrain", "gnss", "geometry"}
_POWERTRAIN_KEYS = {"time_constant_s", "delay_s"}
ROAD_DEFAULT_MU = 1.0
"""The road's friction outside its segments when the file gives no ``default_mu``: dry
tarmac (the shipped scenarios say so themselves)."""


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One experiment.

    Attributes:
        name: file stem.
        description: free text.
        duration_s: simulated time [s].
        initial_speed_mps: V at t = 0 [m/s].
        seed: sensor-noise seed.
        driver: pedal profile.
        road: ground-truth friction under the wheels.
        controller_map: the friction map the controller is given.
        powertrain: overrides of the vehicle's powertrain (``time_constant_s``, ``delay_s``).
        gnss: changes to the GNSS receiver of sensors.yaml, or None: no receiver (S is dead
            reckoning, as in the paper's experiments).
        geometry: where the road lies (``geometry:``, in road.yaml's form), or None: as
            config/road.yaml says.
    """

    name: str
    description: str
    duration_s: float
    initial_speed_mps: float
    seed: int
    driver: DriverProfile
    road: FrictionMap
    controller_map: FrictionMap
    powertrain: dict[str, float]
    gnss: dict[str, float] | None = None
    geometry: RoadFrame | None = dataclasses.field(default=None, compare=False)

    def road_frame(self) -> RoadFrame:
        """Where the road lies: the scenario's ``geometry`` or config/road.yaml."""
        return self.geometry if self.geometry is not None else load_road_frame()

    def sensors(self, base: SensorSettings) -> SensorSettings:
        """``base`` with this scenario's changes to the GNSS receiver."""
        return base.with_gnss(**self.gnss) if self.gnss else base

    def vehicle(self, base: VehicleParams) -> VehicleParams:
        """``base`` with this scenario's powertrain overrides."""
        return base.with_powertrain(**self.powertrain) if self.powertrain else base

    def with_powertrain(self, **changes: float) -> "Scenario":
        """A copy with more powertrain overrides (sweeps over tau and delay)."""
        return dataclasses.replace(self, powertrain=self.powertrain | changes)

    def friction_drop_m(self) -> float:
        """Distance of the first drop of friction on either side of the road [m] (NaN if none)."""
        previous = None
        for seg in self.road.segments:
            level = min(seg.mu_left, seg.mu_right)
            if previous is not None and level < previous - 1e-9:
                return seg.start_m
            previous = level
        return math.nan


def load_scenario(name_or_path: str) -> Scenario:
    """Load a scenario by name (``step-mu``) or path."""
    path = scenario_file(name_or_path)
    return parse_scenario(load_yaml(path), path.stem, where=path.name)


def parse_scenario(data: Any, name: str, where: str = "scenario") -> Scenario:
    """Validate a parsed scenario mapping.

    Raises:
        ScenarioError: naming the field and what was expected.
    """
    if not isinstance(data, dict):
        raise ScenarioError(f"{where}: expected a mapping at the top level")
    unknown = sorted(set(data) - _KEYS)
    if unknown:
        raise ScenarioError(f"{where}: unknown key(s) {unknown}; expected {sorted(_KEYS)}")
    for key in ("duration_s", "driver", "road"):
        if key not in data:
            raise ScenarioError(f"{where}: {key}: missing")
    duration = _number(data, "duration_s", 0.05, 600.0, where)
    v0 = _number(data, "initial_speed_mps", 0.0, 70.0, where, default=0.0)
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError(f"{where}: seed={seed!r}: expected a non-negative integer")
    try:
        driver = from_mapping(DriverProfile, data["driver"], f"{where}: driver")
    except ConfigError as exc:
        raise ScenarioError(str(exc)) from None
    road = _friction(data["road"], f"{where}: road", road=True)
    controller_map = _controller_map(data.get("map"), road, f"{where}: map")
    powertrain = _changes(data.get("powertrain") or {}, Powertrain, _POWERTRAIN_KEYS,
                          f"{where}: powertrain")
    gnss = data.get("gnss")
    if gnss is not None:
        gnss = _changes(gnss, GnssReceiver, {f.name for f in dataclasses.fields(GnssReceiver)},
                        f"{where}: gnss")
    try:
        geometry = (parse_road_frame(data["geometry"], f"{where}: geometry")
                    if "geometry" in data else None)
    except ConfigError as exc:
        raise ScenarioError(str(exc)) from None
    return Scenario(name=name, description=str(data.get("description", "")), duration_s=duration,
                    initial_speed_mps=v0, seed=seed, driver=driver, road=road,
                    controller_map=controller_map, powertrain=powertrain, gnss=gnss,
                    geometry=geometry)


def _changes(data: Any, cls: type, keys: set[str], where: str) -> dict[str, float]:
    """Changes to some fields of the parameter class ``cls``, each checked against its range."""
    if not isinstance(data, dict):
        raise ScenarioError(f"{where}: expected a mapping")
    bad = sorted(set(data) - keys)
    if bad:
        raise ScenarioError(f"{where}: unknown key(s) {bad}; expected {sorted(keys)}")
    ranges: dict[str, tuple[float, float]] = {f.name: f.metadata["range"]
                                              for f in dataclasses.fields(cls)}
    return {key: _number(data, key, *ranges[key], where) for key in data}


def _number(data: dict[str, Any], key: str, lo: float, hi: float, where: str,
            default: float | None = None) -> float:
    if key not in data:
        if default is None:
            raise ScenarioError(f"{where}: {key}: missing")
        return default
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not lo <= value <= hi:
        raise ScenarioError(f"{where}: {key}={value!r}: expected a number in [{lo}, {hi}]")
    return float(value)


def _friction(data: Any, where: str, road: bool = False) -> FrictionMap:
    """A map from its mapping. Outside its segments a controller's map may say nothing
    (``default_mu`` NaN, unknown, the default); the road must have a friction there, as the
    plant drives on it: :data:`ROAD_DEFAULT_MU` unless the file gives one."""
    if not isinstance(data, dict) or "segments" not in data:
        raise ScenarioError(f"{where}: expected a mapping with 'segments' (and 'default_mu')")
    bad = sorted(set(data) - {"segments", "default_mu"})
    if bad:
        raise ScenarioError(f"{where}: unknown key(s) {bad}; expected ['default_mu', 'segments']")
    default_mu = data.get("default_mu", ROAD_DEFAULT_MU if road else math.nan)
    if road and (isinstance(default_mu, bool) or not isinstance(default_mu, (int, float))
                 or not math.isfinite(default_mu)):
        raise ScenarioError(f"{where}: default_mu={default_mu!r}: the road's friction outside "
                            f"its segments must be a number (default {ROAD_DEFAULT_MU}, dry "
                            "tarmac)")
    try:
        return FrictionMap.from_dicts(data["segments"], default_mu=float(default_mu), where=where)
    except (FrictionMapError, TypeError, ValueError) as exc:
        raise ScenarioError(str(exc)) from None


def _controller_map(data: Any, road: FrictionMap, where: str) -> FrictionMap:
    if data is None:
        return road
    if not isinstance(data, dict):
        raise ScenarioError(f"{where}: expected a mapping")
    if "segments" in data:
        return _friction(data, where)
    bad = sorted(set(data) - {"offset_m", "mu_scale"})
    if bad:
        raise ScenarioError(f"{where}: unknown key(s) {bad}; expected 'segments' or "
                            "'offset_m'/'mu_scale'")
    offset = _number(data, "offset_m", -1000.0, 1000.0, where, default=0.0)
    scale = _number(data, "mu_scale", 0.0, 3.0, where, default=1.0)
    try:
        return FrictionMap([dataclasses.replace(
            s, start_m=s.start_m + offset, end_m=s.end_m + offset,
            mu_left=min(s.mu_left * scale, 1.5), mu_right=min(s.mu_right * scale, 1.5),
            source="map") for s in road.segments],
            default_mu=min(road.default_mu * scale, 1.5))
    except FrictionMapError as exc:
        raise ScenarioError(f"{where}: {exc}") from None


