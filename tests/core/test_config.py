"""Configuration files are range-checked and errors name the field."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from traction_control.control.settings import load_controller_settings
from traction_control.errors import ConfigError
from traction_control.params import load_vehicle
from traction_control.paths import config_dir


def _edited(tmp_path: Path, name: str, old: str, new: str) -> Path:
    target = tmp_path / name
    shutil.copy(config_dir() / name, target)
    text = target.read_text()
    assert old in text
    target.write_text(text.replace(old, new, 1))
    return target


def test_vehicle_file_loads_with_units() -> None:
    v = load_vehicle()
    assert v.powertrain.time_constant_s == 0.14  # the paper's tau
    assert v.powertrain.envelope_nm(0.0) == v.powertrain.motor_max_torque_nm
    assert v.powertrain.envelope_nm(600.0) == pytest.approx(v.powertrain.motor_max_power_w / 600.0)


def test_out_of_range_vehicle_value_is_named(tmp_path: Path) -> None:
    path = _edited(tmp_path, "vehicle.yaml", "mass_kg: 1310", "mass_kg: -3")
    with pytest.raises(ConfigError,
                       match=r"vehicle.yaml: body.mass_kg=-3 outside \[100.0, 5000.0\]"):
        load_vehicle(path)


def test_unknown_vehicle_key_is_named(tmp_path: Path) -> None:
    path = _edited(tmp_path, "vehicle.yaml", "mass_kg: 1310", "mass_kg: 1310\n  colour: 3")
    with pytest.raises(ConfigError, match=r"body: unknown key\(s\) \['colour'\]"):
        load_vehicle(path)


def test_presets_are_table_1() -> None:
    exp = load_controller_settings(preset="experiment").horizon
    sim = load_controller_settings(preset="simulation").horizon
    assert (exp.horizon_steps, exp.step_s, exp.integration_step_s) == (10, 0.025, 0.001)
    assert (sim.horizon_steps, sim.step_s, sim.integration_step_s) == (50, 0.005, 0.001)
    assert exp.horizon_s == pytest.approx(0.25) and sim.horizon_s == pytest.approx(0.25)


def test_bad_controller_value_is_named(tmp_path: Path) -> None:
    path = _edited(tmp_path, "controller.yaml", "fraction_of_peak: 0.85", "fraction_of_peak: 3")
    with pytest.raises(ConfigError, match=r"reference_slip.fraction_of_peak=3 outside"):
        load_controller_settings(path)
    path = _edited(tmp_path, "controller.yaml", "kind: fast", "kind: magic")
    with pytest.raises(ConfigError, match="solver.kind='magic'"):
        load_controller_settings(path)
    path = _edited(tmp_path, "controller.yaml", "stage_lanes: fast", "stage_lanes: turbo")
    with pytest.raises(ConfigError, match=r"solver.stage_lanes='turbo': expected one of \('fast', "
                       r"'exact', 'off'\)"):
        load_controller_settings(path)
