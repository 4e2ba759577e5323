"""Closed loop on the paper's scenario: the configurations rank as in Sec. 4."""

from __future__ import annotations

import copy

import pytest

from traction_control.analysis.metrics import compute_metrics
from traction_control.params import load_yaml
from traction_control.paths import config_dir
from traction_control.sim.experiment import run
from traction_control.sim.scenario import load_scenario, parse_scenario


@pytest.fixture(scope="module")
def step_mu(setup):
    sc = load_scenario("step-mu")
    return {c: compute_metrics(r.trace, r.solver_failures)
            for c in ("passive", "nmpc", "preview") for r in [run(setup, sc, c)]}


def test_configurations_rank_as_in_the_paper(step_mu) -> None:
    p, n, v = step_mu["passive"], step_mu["nmpc"], step_mu["preview"]
    assert p["peak_slip_fr"] > 0.7                                   # passive spins
    assert v["peak_slip_fr_low_mu"] < n["peak_slip_fr"] < p["peak_slip_fr"]
    assert n["peak_slip_fr"] > 2 * n["sigma_ref_fr_low_mu"]          # NMPC well above reference
    assert v["peak_slip_fr_low_mu"] < 0.05                           # preview holds the slip
    assert v["rmse_slip_fr"] < n["rmse_slip_fr"] < p["rmse_slip_fr"]
    # preview wins by keeping traction, not by giving it up
    assert v["mean_accel_low_mu_mps2"] >= n["mean_accel_low_mu_mps2"] > p["mean_accel_low_mu_mps2"]
    assert v["solver_failures"] == 0 and n["solver_failures"] == 0


def test_friction_step_at_about_10_kmh(step_mu) -> None:
    assert step_mu["passive"]["speed_at_step_kmh"] == pytest.approx(10.0, abs=1.0)
    assert step_mu["passive"]["distance_m"] > 5.0


def test_launch_on_dry_is_not_choked(setup) -> None:
    """Near standstill the controller limits slip speed, not ratio: on dry tarmac the
    launch with the controller equals the passive launch (speed within 0.2 %, torque never
    reduced by more than 1 N m)."""
    data = copy.deepcopy(load_yaml(config_dir() / "scenarios" / "step-mu.yaml"))
    data["duration_s"] = 0.8
    data["road"]["segments"] = [{"start_m": -10.0, "end_m": 100.0, "mu_left": 1.0, "mu_right": 1.0}]
    dry = parse_scenario(data, "dry-launch")
    passive = run(setup, dry, "passive").trace
    for configuration in ("nmpc", "preview"):
        tr = run(setup, dry, configuration).trace
        assert tr["speed_mps"][-1] == pytest.approx(passive["speed_mps"][-1], rel=0.002)
        assert min(tr["torque_mod_nm"] - tr["torque_driver_nm"]) > -1.0  # below 0.5 % of 212 N m
