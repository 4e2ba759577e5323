"""Scenario files: the shipped ones load, malformed ones are refused naming the field."""

from __future__ import annotations

import copy
import math

import pytest

from traction_control.errors import ConfigError, ScenarioError
from traction_control.params import load_yaml
from traction_control.paths import config_dir
from traction_control.sim.scenario import load_scenario, parse_scenario

SHIPPED = sorted(p.stem for p in (config_dir() / "scenarios").glob("*.yaml"))


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenarios_load(name: str) -> None:
    sc = load_scenario(name)
    assert sc.duration_s > 0 and sc.road.segments


def test_step_mu_is_the_papers_experiment() -> None:
    sc = load_scenario("step-mu")
    assert sc.friction_drop_m() == 1.0
    assert sc.road.sample(0.5)[:, 0].tolist() == [1.0, 1.0]
    assert sc.road.sample(1.5)[:, 0].tolist() == [0.3, 0.3]
    assert sc.driver.pedal == 1.0 and sc.initial_speed_mps == 0.0
    assert sc.controller_map is sc.road


def test_split_and_rise_back() -> None:
    assert load_scenario("split-mu").road.sample(2.0)[:, 0].tolist() == [0.3, 1.0]
    back = load_scenario("patch-and-back")
    assert back.road.sample(4.0)[:, 0].tolist() == [1.0, 1.0]


@pytest.fixture()
def base() -> dict:
    return load_yaml(config_dir() / "scenarios" / "step-mu.yaml")


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.pop("road"), "road: missing"),
    (lambda d: d.update(duration_s=-1), r"duration_s=-1: expected a number in \[0.05, 600.0\]"),
    (lambda d: d.update(duration_s="long"), "duration_s='long'"),
    (lambda d: d.update(speed=3), r"unknown key\(s\) \['speed'\]"),
    (lambda d: d["road"]["segments"][1].update(mu_left=2.5), "segment 1: mu_left=2.5 outside"),
    (lambda d: d["road"]["segments"][1].pop("end_m"), r"segment 1: missing \['end_m'\]"),
    (lambda d: d["driver"].update(pedal=1.5), r"driver.pedal=1.5 outside \[0.0, 1.0\]"),
    (lambda d: d.update(powertrain={"delay_s": 2.0}), r"powertrain: delay_s=2.0"),
    (lambda d: d.update(powertrain={"gear": 2.0}), r"powertrain: unknown key"),
    (lambda d: d.update(map={"offset": 1.0}), r"map: unknown key"),
    (lambda d: d.update(seed=-4), "seed=-4"),
    (lambda d: d["road"].update(default_mu=float("nan")),
     r"road: default_mu=nan: the road's friction outside its segments must be a number"),
    (lambda d: d["road"].update(default_mu="dry"), r"road: default_mu='dry'"),
])
def test_malformed_scenarios_name_the_field(base: dict, edit, message: str) -> None:
    data = copy.deepcopy(base)
    edit(data)
    with pytest.raises(ScenarioError, match=message):
        parse_scenario(data, "edited", where="edited.yaml")


def test_map_can_differ_from_the_road(base: dict) -> None:
    data = copy.deepcopy(base)
    data["map"] = {"offset_m": 0.5, "mu_scale": 0.8}
    sc = parse_scenario(data, "shifted")
    assert sc.friction_drop_m() == 1.0
    assert sc.controller_map.segments[1].start_m == 1.5
    assert sc.controller_map.segments[1].mu_left == pytest.approx(0.24)
    assert not math.isnan(sc.controller_map.default_mu)


def test_a_road_without_default_mu_is_dry_tarmac_outside_its_segments(base: dict) -> None:
    """The plant drives on the road, so its friction must be known everywhere: 1.0 unless
    the file says otherwise. A controller's own map may stay unknown there (NaN)."""
    data = copy.deepcopy(base)
    data["road"].pop("default_mu")
    data["map"] = {"segments": data["road"]["segments"]}
    sc = parse_scenario(data, "no-default")
    assert sc.road.default_mu == 1.0 and sc.road.sample(-5.0)[:, 0].tolist() == [1.0, 1.0]
    assert math.isnan(sc.controller_map.default_mu)


def test_the_plant_refuses_a_road_of_unknown_friction() -> None:
    from traction_control.friction.map import FrictionMap
    from traction_control.model.plant import Plant
    from traction_control.params import load_vehicle
    road = FrictionMap.from_dicts([{"start_m": 0.0, "end_m": 10.0, "mu_left": 0.5,
                                    "mu_right": 0.5}])
    with pytest.raises(ConfigError, match="plant: the road's default_mu is NaN"):
        Plant(load_vehicle(), road, use_codegen=False)


def test_unknown_scenario_name_lists_the_known_ones() -> None:
    with pytest.raises(ConfigError, match="step-mu"):
        load_scenario("no-such-scenario")
