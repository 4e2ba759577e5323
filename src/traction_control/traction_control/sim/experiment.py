"""Running experiments and writing their results: metrics.json, trace.csv, plots."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Callable

from traction_control.analysis.metrics import compute_metrics, json_ready
from traction_control.analysis.plots import plot_estimation, plot_runs
from traction_control.analysis.trace import Trace
from traction_control.control.nmpc import TractionController
from traction_control.control.settings import ControllerSettings, load_controller_settings
from traction_control.estimation.speed import EstimatorSettings, load_estimator_settings
from traction_control.params import VehicleParams, load_vehicle
from traction_control.sim.loop import RunResult, run_closed_loop
from traction_control.sim.scenario import Scenario
from traction_control.sim.sensors import SensorSettings, load_sensor_settings


@dataclasses.dataclass(frozen=True)
class Setup:
    """Everything loaded from ``config/`` that a run needs."""

    vehicle: VehicleParams
    controller: ControllerSettings
    sensors: SensorSettings
    estimator: EstimatorSettings

    @classmethod
    def load(cls, preset: str | None = None, solver: str | None = None) -> "Setup":
        """Load the configuration files (``preset``/``solver`` override controller.yaml)."""
        return cls(vehicle=load_vehicle(),
                   controller=load_controller_settings(preset=preset, solver=solver),
                   sensors=load_sensor_settings(), estimator=load_estimator_settings())


def run(setup: Setup, scenario: Scenario, configuration: str, *,
        controller: TractionController | None = None,
        progress: Callable[[float], None] | None = None, **options: Any) -> RunResult:
    """One closed-loop run of ``scenario`` in ``configuration`` (options as
    :func:`~traction_control.sim.loop.run_closed_loop`: ``arbiter``, ``on_step``)."""
    return run_closed_loop(setup.vehicle, setup.controller, scenario, configuration,
                           setup.sensors, setup.estimator, controller=controller,
                           progress=progress, **options)


def write_run(result: RunResult, out_dir: Path, *, extra: dict[str, Any] | None = None,
              title: str | None = None) -> dict[str, Any]:
    """Write ``metrics.json`` (with the GNSS counters under ``gnss`` for a run with a
    receiver), ``trace.csv``, ``fig3.png`` and ``estimation.png`` for one run into
    ``out_dir``."""
    if result.gnss is not None:
        extra = {**(extra or {}), "gnss": result.gnss}
    return write_results(result.trace, result.solver_failures, out_dir,
                         scenario=result.scenario.name, configuration=result.configuration,
                         extra=extra, title=title)


def write_results(trace: Trace, solver_failures: int, out_dir: Path, *, scenario: str,
                  configuration: str, extra: dict[str, Any] | None = None,
                  title: str | None = None) -> dict[str, Any]:
    """What :func:`write_run` writes, from a trace and labels (e.g. a trace read from a bag)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    metrics = compute_metrics(trace, solver_failures)
    metrics = {"scenario": scenario, "configuration": configuration, **(extra or {}), **metrics}
    with open(out_dir / "metrics.json", "w", encoding="utf-8") as stream:
        json.dump(json_ready(metrics), stream, indent=2)
    trace.write_csv(out_dir / "trace.csv")
    title = title or f"{scenario}: {configuration}"
    plot_runs({configuration: trace}, out_dir / "fig3.png", title)
    plot_estimation(trace, out_dir / "estimation.png", f"{title}: the estimator's errors")
    return metrics
