"""Fleet learning with a real cloud service process: later vehicles get the patch ahead."""

from __future__ import annotations

import dataclasses
import json

import pytest

from traction_control.cloud.fleet import run_fleet
from traction_control.sim.experiment import Setup


@pytest.mark.parametrize("preparation", ["rollout", "shift"])
def test_the_fleet_learns_the_wet_boards(tmp_path, preparation) -> None:
    """With either preparation of the fast RTI (the split's first vehicle, spinning with
    no map, once spoilt the map the others got: see README, Solvers)."""
    setup = Setup.load()
    solver = dataclasses.replace(setup.controller.solver, preparation=preparation)
    setup = dataclasses.replace(setup, controller=setup.controller.replace(solver=solver))
    rows = run_fleet(tmp_path, vehicles=3, show_progress=False, setup=setup)
    first, second, third = rows
    assert first["map_segments"] == 0 and first["uploaded"] > 10
    assert first["accepted"] == first["uploaded"]           # the service took them all
    assert first["peak_slip_fr_low_mu"] > 0.5                # no map: it spins like the NMPC
    assert second["map_segments"] > 0
    assert third["peak_slip_fr_low_mu"] < 0.08               # patch ahead: like preview
    assert third["mean_accel_low_mu_mps2"] > first["mean_accel_low_mu_mps2"] + 0.5
    saved = json.loads((tmp_path / "fleet.json").read_text())
    assert [r["vehicle"] for r in saved] == ["veh-1", "veh-2", "veh-3"]
    assert (tmp_path / "fleet_peak_slip.png").stat().st_size > 5000
    assert (tmp_path / "veh-3" / "metrics.json").exists()
