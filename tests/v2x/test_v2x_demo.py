"""``traction demo --v2x``: the step-mu experiment with the map from a real cloud service.

The graph (lockstep) has no file map: the map comes from a seeded cloud service process
through v2x_bridge. The preview run is then the file-map preview run, step for step, and
reduces the torque before the low-friction patch (1.0 m); nmpc reduces it only on the patch.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from traction_control.analysis.trace import Trace
from traction_control.sim.experiment import Setup, run
from traction_control.sim.scenario import load_scenario

PATCH_M = 1.0


def test_demo_v2x_previews_the_cloud_map_as_the_file_map(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    traction = Path(sys.prefix) / "bin" / "traction"
    process = subprocess.run([str(traction), "demo", "--v2x", "--configurations", "nmpc",
                              "preview", "--no-record", "--quiet", "--out", str(out)],
                             capture_output=True, text=True, timeout=300)
    assert process.returncode == 0, process.stderr
    metrics = {c: json.loads((out / c / "metrics.json").read_text(encoding="utf-8"))
               for c in ("nmpc", "preview")}
    preview = metrics["preview"]
    assert preview["v2x_seeded"] == 5 and preview["v2x_map_segments"] == 2
    assert preview["steps_preview"] == preview["steps"] > 400  # never map-fallback
    assert preview.get("steps_map-fallback", 0) == 0 and preview["v2x_maps_rejected"] == 0
    assert preview["first_reduction_m"] < PATCH_M <= metrics["nmpc"]["first_reduction_m"]
    assert preview["v2x_uploaded"] == preview["v2x_accepted"] > 10
    assert preview["v2x_map_segments_after"] > 2 and preview["v2x_mu_fr_at_mid_after"] < 0.35

    reference = run(Setup.load(), load_scenario("step-mu"), "preview").trace
    graph = Trace.read_csv(out / "preview" / "trace.csv")
    for column in reference.arrays():
        if column != "solve_ms":
            np.testing.assert_allclose(graph[column], reference[column], rtol=1e-9, atol=1e-12,
                                       err_msg=column)
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "## Friction map from the cloud (`--v2x`)" in report
    # preview: the file-map run's numbers; every configuration: the in-process loop's with
    # the core arbiter fed the same map (nmpc differs from the file map where the on-board
    # estimate contradicts the map: mu now then comes from the wheels)
    assert "preview gave the file-map run's numbers to 6 significant digits" in report
    assert "nmpc, preview gave the numbers of the in-process loop with the core" in report
    diagnostics = json.loads((out / "preview" / "diagnostics.json").read_text(encoding="utf-8"))
    assert diagnostics["v2x_bridge"]["link"] == "up"
    assert diagnostics["friction_map_server"]["preview"] == "allowed"
    assert (out / "preview" / "logs" / "v2x_bridge.log").is_file()
    assert (out / "preview" / "cloud" / "service.log").is_file()
    print(f"\npreview torque first reduced at {preview['first_reduction_m']:.3f} m, nmpc at "
          f"{metrics['nmpc']['first_reduction_m']:.3f} m; peak slip FR on low mu "
          f"{preview['peak_slip_fr_low_mu']:.4f}; uploaded {preview['v2x_uploaded']}; "
          f"wall {preview['wall_time_s']:.1f} s")


def test_demo_v2x_needs_the_graph(tmp_path: Path) -> None:
    traction = Path(sys.prefix) / "bin" / "traction"
    process = subprocess.run([str(traction), "demo", "--v2x", "--inprocess", "--out",
                              str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert process.returncode == 2 and "--v2x" in process.stderr and "--inprocess" in process.stderr
