"""The markdown report of the step-mu experiment: our numbers beside the paper's."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

PAPER_TEXT = {"passive": "0.85", "nmpc": "0.70", "preview": "< 0.05", "preview-nocomp": "-"}


def _f(value: Any, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}f}"


def checks(results: Mapping[str, Mapping[str, Any]]) -> list[tuple[str, bool, str]]:
    """The issue's acceptance statements for one preset: (statement, holds, numbers)."""
    out: list[tuple[str, bool, str]] = []
    p, n, v = (results.get(c) for c in ("passive", "nmpc", "preview"))
    if p:
        out.append(("passive peak front-right slip above 0.7", p["peak_slip_fr"] > 0.7,
                    f"{_f(p['peak_slip_fr'])}"))
    if p and n:
        ref = n.get("sigma_ref_fr_low_mu") or 0.0
        out.append(("NMPC peak below passive", n["peak_slip_fr"] < p["peak_slip_fr"],
                    f"{_f(n['peak_slip_fr'])} < {_f(p['peak_slip_fr'])}"))
        out.append(("NMPC peak well above the reference (more than twice)",
                    n["peak_slip_fr"] > 2.0 * ref, f"{_f(n['peak_slip_fr'])} vs ref {_f(ref)}"))
    if v:
        out.append(("Pre-NMPC peak below 0.05 over the whole run", v["peak_slip_fr"] < 0.05,
                    f"{_f(v['peak_slip_fr'])} at t = {_f(v['peak_slip_fr_time_s'], 3)} s on mu "
                    f"{_f(v['peak_slip_fr_mu'], 2)}"))
        out.append(("Pre-NMPC peak below 0.05 on low friction", v["peak_slip_fr_low_mu"] < 0.05,
                    f"{_f(v['peak_slip_fr_low_mu'])}"))
    if v and n:
        out.append(("Pre-NMPC keeps traction: mean acceleration on low mu at least NMPC's",
                    v["mean_accel_low_mu_mps2"] >= n["mean_accel_low_mu_mps2"],
                    f"{_f(v['mean_accel_low_mu_mps2'], 2)} >= "
                    f"{_f(n['mean_accel_low_mu_mps2'], 2)} m/s^2"))
    return out


def _explanations(results: Mapping[str, Mapping[str, Any]]) -> list[str]:
    lines: list[str] = []
    p, n, v = (results.get(c) for c in ("passive", "nmpc", "preview"))
    if v and v["peak_slip_fr"] >= 0.05 and v["peak_slip_fr_mu"] > 0.5:
        lines.append(
            f"- The Pre-NMPC's largest slip over the whole run ({_f(v['peak_slip_fr'])}) is not on "
            "the low-friction boards but on dry tarmac at t = "
            f"{_f(v['peak_slip_fr_time_s'], 2)} s, "
            "during the full-torque launch, where every configuration slips alike and the dry "
            "reference (about 0.11) is far away: this vehicle's 212 N m through 8.16:1 uses about "
            "80 % of the front tyres' dry grip. The paper gives its peak (< 0.05) but no slip "
            "figure for its prototype's launch. On low friction the Pre-NMPC stays at "
            f"{_f(v['peak_slip_fr_low_mu'])}.")
    if p:
        lines.append(
            "- Passive: the front-right wheel reaches "
            f"{_f(p['peak_wheel_speed_fr_low_mu_kmh'], 0)} "
            "km/h on low friction (paper: about 80 km/h). The motor's constant-power region "
            "(61 kW above about 2750 rpm) makes the driver's torque fall as the wheels spin up, "
            "as in the paper's Fig. 3; the paper does not give its prototype's motor, gear or "
            "inertias, so the level at which the spinning wheel settles is this vehicle's own.")
    if n and p:
        lines.append(
            f"- NMPC without preview reacts only when the wheels are on the boards; with tau = "
            "140 ms the delivered torque needs about tau ln(T0/T1) = 0.12 s to fall from 212 N m "
            f"to what mu = 0.3 carries (about 90 N m), and the wheel spins up meanwhile: peak "
            f"{_f(n['peak_slip_fr'])} against the paper's 0.70.")
    lines.append(
        "- The plant is not the controller's model: it has tyre relaxation and carcass damping, a "
        "load-dependent full Magic Formula (the model's simplified formula is a fit to it), "
        "lagged load transfer, the differential's inertia coupling, driveline losses, drag, "
        "rolling resistance and sensor noise; the controller also estimates speed and position "
        "from the rear wheels instead of knowing them.")
    return lines


def write_step_mu_report(path: Path, by_preset: Mapping[str, Mapping[str, Mapping[str, Any]]],
                         note: str = "") -> None:
    """Write the comparison report.

    Args:
        by_preset: metrics per preset, then per configuration.
        note: a sentence on how the runs were made (in-process or through the ROS graph).
    """
    lines = ["# Step-mu experiment: our numbers next to the paper's", ""]
    if note:
        lines += [note, ""]
    lines += ["The paper (Sec. 4.2, experiment, Table 1 'Exp.' settings) reports a peak "
              "front-right slip ratio of 0.85 (passive), 0.70 (NMPC) and < 0.05 (Pre-NMPC).", ""]
    for preset, results in by_preset.items():
        lines += [f"## Preset `{preset}`", "",
                  "| configuration | peak sigma_FR (run) | peak sigma_FR (low mu) | "
                  "RMSE sigma_FR | "
                  "mean accel. low mu [m/s^2] | distance [m] | solve median / max [ms] | "
                  "failures | paper peak |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for name, m in results.items():
            lines.append(
                f"| {name} | {_f(m['peak_slip_fr'])} | {_f(m['peak_slip_fr_low_mu'])} | "
                f"{_f(m['rmse_slip_fr'], 4)} | {_f(m['mean_accel_low_mu_mps2'], 2)} | "
                f"{_f(m['distance_m'], 2)} | {_f(m['solve_ms_median'], 2)} / "
                f"{_f(m['solve_ms_max'], 2)} | {m['solver_failures']} | "
                f"{PAPER_TEXT.get(name, '-')} |")
        lines += ["", "Checks:", ""]
        for statement, holds, numbers in checks(results):
            lines.append(f"- [{'x' if holds else ' '}] {statement}: {numbers}")
        lines += ["", "Where and why the numbers differ:", ""] + _explanations(results) + [""]
    path.write_text("\n".join(lines), encoding="utf-8")
