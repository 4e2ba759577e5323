"""The demo: the step-mu experiment in every configuration and both presets, with report.

This in-process version runs the core directly; ``traction demo`` runs it through the
ROS 2 node graph once that is installed (see :mod:`traction_control.graph`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from tqdm import tqdm

from traction_control.analysis.plots import plot_runs
from traction_control.analysis.trace import Trace
from traction_control.analysis.report import write_step_mu_report
from traction_control.control.settings import CONFIGURATIONS, PRESETS
from traction_control.sim.experiment import Setup, run, write_run
from traction_control.sim.scenario import load_scenario


def run_demo(out_dir: Path, *, scenario_name: str = "step-mu", presets: tuple[str, ...] = PRESETS,
             configurations: tuple[str, ...] = CONFIGURATIONS,
             show_progress: bool = True) -> dict[str, dict[str, dict[str, Any]]]:
    """Run every configuration for every preset in process; write results and report.md."""
    scenario = load_scenario(scenario_name)
    results: dict[str, dict[str, dict[str, Any]]] = {}
    total = len(presets) * len(configurations)
    with tqdm(total=total, desc="demo", unit="run", disable=not show_progress) as bar:
        for preset in presets:
            setup = Setup.load(preset=preset)
            traces = {}
            results[preset] = {}
            for configuration in configurations:
                bar.set_postfix_str(f"{preset} {configuration}")
                result = run(setup, scenario, configuration)
                results[preset][configuration] = write_run(
                    result, out_dir / preset / configuration,
                    extra={"preset": preset, "solver": setup.controller.solver.kind})
                traces[configuration] = result.trace
                bar.update()
            shown: dict[str, Trace] = {c: traces[c] for c in ("passive", "nmpc", "preview")
                                       if c in traces}
            plot_runs(shown, out_dir / preset / "fig3_compare.png",
                      f"{scenario.name}, preset {preset}: passive, NMPC, Pre-NMPC")
    write_step_mu_report(out_dir / "report.md", results,
                         note="Runs made in one process (plant, sensors, estimator, preview, "
                         "predictor and NMPC called directly).")
    with open(out_dir / "summary.json", "w", encoding="utf-8") as stream:
        json.dump(results, stream, indent=2, default=lambda v: None)
    return results
