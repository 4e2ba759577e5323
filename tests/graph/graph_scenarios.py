"""Scenario files the graph tests write: variants of the shipped scenarios."""

from __future__ import annotations

from pathlib import Path

import yaml

from traction_control.paths import scenario_file


def delayed_step_mu(directory: Path) -> str:
    """step-mu with a 40 ms powertrain delay, so the predictor compensates a real delay (and
    joins the preview); returns the file's path."""
    data = yaml.safe_load(scenario_file("step-mu").read_text(encoding="utf-8"))
    data["powertrain"] = {"delay_s": 0.04}
    path = directory / "step-mu-delay40.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return str(path)


def gnss_step_mu(directory: Path) -> str:
    """step-mu with a GNSS receiver (0.5 m errors) on winding-road-gnss's polyline, so fixes
    and velocities from its bends cross the graph and correct S and V; returns the file's
    path."""
    data = yaml.safe_load(scenario_file("step-mu").read_text(encoding="utf-8"))
    data["gnss"] = {"horizontal_std_m": 0.5}
    winding = yaml.safe_load(scenario_file("winding-road-gnss").read_text(encoding="utf-8"))
    data["geometry"] = winding["geometry"]
    path = directory / "step-mu-gnss.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return str(path)
