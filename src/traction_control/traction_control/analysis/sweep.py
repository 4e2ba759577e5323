"""Sensitivity sweeps of Sec. 5: Fig. 5 (tau), Fig. 6 (delay) and Fig. 7 (all combinations).

Every case is one closed-loop run of the step-mu scenario with tau changed in both the
plant and the internal model (as in the paper, Sec. 5.2) and the pure delay in the
plant; ``preview`` compensates the delay, ``preview-nocomp`` and ``nmpc`` do not.
Cases run in parallel processes, one per core; each process builds one controller
per (tau, configuration) and reuses it.
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from tqdm import tqdm

from traction_control.analysis.metrics import compute_metrics
from traction_control.analysis.plots import plot_family, plot_summary
from traction_control.analysis.trace import Trace
from traction_control.control.nmpc import TractionController
from traction_control.sim.experiment import Setup, run
from traction_control.sim.scenario import load_scenario

TAUS_S = (0.02, 0.06, 0.10, 0.14)
DELAYS_S = (0.0, 0.02, 0.04, 0.06)
CONTROLLERS = ("nmpc", "preview-nocomp", "preview")
CSV_COLUMNS = ("controller", "tau_s", "delay_s", "peak_slip_fr", "rmse_slip_fr", "distance_m",
               "peak_slip_fr_low_mu", "mean_accel_low_mu_mps2", "solver_failures")


@dataclasses.dataclass(frozen=True)
class Case:
    """One sweep case."""

    controller: str
    tau_s: float
    delay_s: float


def cases(taus: tuple[float, ...] = TAUS_S, delays: tuple[float, ...] = DELAYS_S,
          controllers: tuple[str, ...] = CONTROLLERS) -> list[Case]:
    """Every combination (Fig. 7); Fig. 5 and 6 are subsets of it."""
    return [Case(c, t, d) for c in controllers for t in taus for d in delays]


_CONTROLLERS: dict[tuple[str, float, str, str], TractionController] = {}


def run_case(case: Case, scenario_name: str, preset: str | None,
             solver: str | None) -> tuple[Case, dict[str, Any], Trace]:
    """Run one case (in a worker process); returns its metrics and trace."""
    setup = Setup.load(preset=preset, solver=solver)
    scenario = load_scenario(scenario_name).with_powertrain(time_constant_s=case.tau_s,
                                                            delay_s=case.delay_s)
    vehicle = scenario.vehicle(setup.vehicle)
    key = (case.controller, case.tau_s, setup.controller.preset, setup.controller.solver.kind)
    if key not in _CONTROLLERS:
        _CONTROLLERS[key] = TractionController(vehicle, setup.controller, case.controller)
    result = run(setup, scenario, case.controller, controller=_CONTROLLERS[key])
    return case, compute_metrics(result.trace, result.solver_failures), result.trace


def run_sweep(out_dir: Path, *, scenario_name: str = "step-mu", preset: str | None = None,
              solver: str | None = None, workers: int | None = None,
              case_list: list[Case] | None = None,
              show_progress: bool = True) -> list[dict[str, Any]]:
    """Run the cases, write ``sweep.csv`` and the Fig. 5/6/7 plots into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    todo = case_list or cases()
    workers = workers or os.cpu_count() or 1
    rows: list[dict[str, Any]] = []
    traces: dict[Case, Trace] = {}
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(run_case, c, scenario_name, preset, solver) for c in todo]
        for future in tqdm(as_completed(futures), total=len(futures), desc="sweep",
                           unit="case", disable=not show_progress):
            case, metrics, trace = future.result()
            traces[case] = trace
            rows.append({"controller": case.controller, "tau_s": case.tau_s,
                         "delay_s": case.delay_s,
                         **{k: metrics[k] for k in CSV_COLUMNS[3:]}})
    rows.sort(key=lambda r: (CONTROLLERS.index(r["controller"]) if r["controller"] in CONTROLLERS
                             else 99, r["tau_s"], r["delay_s"]))
    with open(out_dir / "sweep.csv", "w", newline="", encoding="utf-8") as stream:
        writer = csv.DictWriter(stream, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    _figures(out_dir, traces, rows)
    write_sweep_report(out_dir / "report.md", rows)
    return rows


def _value(rows: list[dict[str, Any]], controller: str, tau: float, delay: float,
           key: str) -> float:
    for r in rows:
        if r["controller"] == controller and abs(r["tau_s"] - tau) < 1e-9 \
                and abs(r["delay_s"] - delay) < 1e-9:
            return float(r[key])
    return float("nan")


def trend_checks(rows: list[dict[str, Any]]) -> list[tuple[str, bool, str]]:
    """The paper's Sec. 5 trends, each with whether it holds here and the numbers."""
    taus = sorted({r["tau_s"] for r in rows})
    delays = sorted({r["delay_s"] for r in rows})
    out = []
    tau_max, d_max = max(taus), max(delays)
    nmpc_tau = [_value(rows, "nmpc", t, 0.0, "peak_slip_fr") for t in taus]
    out.append(("NMPC: peak slip grows with tau (no delay, Fig. 5)",
                all(b > a for a, b in itertools.pairwise(nmpc_tau)),
                " -> ".join(f"{v:.3f}" for v in nmpc_tau)))
    nmpc_d = [_value(rows, "nmpc", tau_max, d, "rmse_slip_fr") for d in delays]
    out.append((f"NMPC: RMSE grows with delay (tau = {tau_max * 1e3:.0f} ms, Fig. 7)",
                all(b > a for a, b in itertools.pairwise(nmpc_d)),
                " -> ".join(f"{v:.4f}" for v in nmpc_d)))
    comp = [_value(rows, "preview", tau_max, d, "rmse_slip_fr") for d in delays]
    spread = (max(comp) - min(comp)) / min(comp)
    out.append((f"Pre-NMPC with compensation: RMSE within 25 % from 0 to {d_max * 1e3:.0f} ms "
                "(Fig. 6)", spread <= 0.25,
                " / ".join(f"{v:.4f}" for v in comp) + f" (spread {100 * spread:.1f} %)"))
    nocomp = [_value(rows, "preview-nocomp", tau_max, d, "rmse_slip_fr") for d in delays]
    out.append(("Pre-NMPC without compensation: RMSE grows with delay (Fig. 6)",
                all(b >= a for a, b in itertools.pairwise(nocomp))
                and nocomp[-1] > 1.25 * nocomp[0],
                " -> ".join(f"{v:.4f}" for v in nocomp)))
    better = all(_value(rows, "preview", t, d, "rmse_slip_fr")
                 <= _value(rows, "nmpc", t, d, "rmse_slip_fr") for t in taus for d in delays)
    out.append(("Pre-NMPC (with compensation) at least as good as NMPC in every case (Fig. 7)",
                better, f"{len(taus) * len(delays)} cases"))
    return out


def write_sweep_report(path: Path, rows: list[dict[str, Any]]) -> None:
    """Markdown: the trend checks and the table of every case."""
    lines = ["# Sensitivity to the powertrain's tau and pure delay (the paper's Sec. 5)", "",
             "Step-mu scenario; tau changed in both the plant and the internal model (Sec. 5.2), "
             "the delay in the plant; `preview` compensates it (eq. 21), `preview-nocomp` and "
             "`nmpc` do not. Figures: fig5_nmpc.png, fig5_preview.png, fig6.png, fig7.png.", "",
             "The paper's trends, checked on these numbers:", ""]
    for statement, holds, numbers in trend_checks(rows):
        lines.append(f"- [{'x' if holds else ' '}] {statement}: {numbers}")
    lines += ["", "| controller | tau [ms] | delay [ms] | peak sigma_FR | RMSE sigma_FR | "
              "peak on low mu | mean accel. low mu [m/s^2] | distance [m] | failures |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['controller']} | {r['tau_s'] * 1e3:.0f} | {r['delay_s'] * 1e3:.0f} | "
                     f"{r['peak_slip_fr']:.4f} | {r['rmse_slip_fr']:.4f} | "
                     f"{r['peak_slip_fr_low_mu']:.4f} | {r['mean_accel_low_mu_mps2']:.2f} | "
                     f"{r['distance_m']:.2f} | {r['solver_failures']} |")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _figures(out_dir: Path, traces: dict[Case, Trace], rows: list[dict[str, Any]]) -> None:
    for ctrl, name in (("nmpc", "fig5_nmpc.png"), ("preview", "fig5_preview.png")):
        fam = [(f"tau = {c.tau_s * 1e3:.0f} ms", tr) for c, tr in sorted(traces.items(),
               key=lambda kv: kv[0].tau_s) if c.controller == ctrl and c.delay_s == 0.0]
        if fam:
            plot_family(fam, out_dir / name, f"Fig. 5: {ctrl}, no delay, varying tau")
    fam6, styles = [], []
    for ctrl, style in (("preview", "-"), ("preview-nocomp", "--")):
        for c, tr in sorted(traces.items(), key=lambda kv: kv[0].delay_s):
            if c.controller == ctrl and abs(c.tau_s - 0.14) < 1e-9:
                comp = "w" if ctrl == "preview" else "w/o"
                fam6.append((f"{comp} comp, delay {c.delay_s * 1e3:.0f} ms", tr))
                styles.append(style)
    if fam6:
        plot_family(fam6, out_dir / "fig6.png", "Fig. 6: Pre-NMPC, tau = 140 ms, varying delay",
                    styles)
    plot_summary(rows, out_dir / "fig7.png")
