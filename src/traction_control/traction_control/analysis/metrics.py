"""Metrics of a run, as the paper reports them (Sec. 4.2, Fig. 7) plus a few more.

The slip ratio (9) is ill-defined near standstill, so slip metrics are taken over
the samples where V >= ``MIN_SPEED_MPS``. RMSE is of the error sigma_ref - sigma
(eq. 17) against the reference at the true friction and load, the same yardstick
for every configuration (passive included).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from traction_control.analysis.trace import Trace

MIN_SPEED_MPS = 1.0


def friction_step_index(trace: Trace) -> int | None:
    """First sample at which mu under either front wheel has dropped, or None."""
    mu = np.minimum(trace["mu_fl"], trace["mu_fr"])
    drops = np.nonzero(mu < mu[0] - 1e-6)[0]
    return int(drops[0]) if drops.size else None


def _slip_metrics(trace: Trace, side: str, window: np.ndarray) -> tuple[float, float]:
    slip = trace[f"slip_{side}"][window]
    error = trace[f"sigma_ref_{side}"][window] - slip
    if slip.size == 0:
        return math.nan, math.nan
    return float(np.max(slip)), float(np.sqrt(np.mean(error**2)))


def compute_metrics(trace: Trace, solver_failures: int) -> dict[str, Any]:
    """The metrics of ``trace`` (JSON-ready; NaN where undefined)."""
    t = trace["time_s"]
    moving = trace["speed_mps"] >= MIN_SPEED_MPS
    step = friction_step_index(trace)
    after = np.zeros(len(trace), dtype=bool)
    if step is not None:
        after[step:] = True
    out: dict[str, Any] = {}
    for side in ("fr", "fl"):
        peak, rmse = _slip_metrics(trace, side, moving)
        out[f"peak_slip_{side}"], out[f"rmse_slip_{side}"] = peak, rmse
        peak_low, rmse_low = _slip_metrics(trace, side, moving & after)
        out[f"peak_slip_{side}_low_mu"], out[f"rmse_slip_{side}_low_mu"] = peak_low, rmse_low
    peak_index = int(np.argmax(np.where(moving, trace["slip_fr"], -np.inf)))
    out["peak_slip_fr_time_s"] = float(t[peak_index])
    out["peak_slip_fr_mu"] = float(trace["mu_fr"][peak_index])
    out["distance_m"] = float(trace["position_m"][-1])
    # the preview's S [m], over the steps that have an estimate (a graph run may lack some)
    position_error = trace["position_est_m"] - trace["position_m"]
    position_error = position_error[np.isfinite(position_error)]
    out["position_error_final_m"] = (float(position_error[-1]) if position_error.size
                                     else math.nan)
    out["position_error_max_m"] = (float(np.max(np.abs(position_error))) if position_error.size
                                   else math.nan)
    out["final_speed_mps"] = float(trace["speed_mps"][-1])
    if step is not None and t[-1] > t[step]:
        out["friction_step_time_s"] = float(t[step])
        out["speed_at_step_kmh"] = float(trace["speed_mps"][step] * 3.6)
        out["mean_accel_low_mu_mps2"] = float(
            (trace["speed_mps"][-1] - trace["speed_mps"][step]) / (t[-1] - t[step]))
        out["peak_wheel_speed_fr_low_mu_kmh"] = float(
            np.max(trace["wheel_speed_fr_mps"][step:]) * 3.6)
        out["sigma_ref_fr_low_mu"] = float(np.mean(trace["sigma_ref_fr"][step:]))
    else:
        out["friction_step_time_s"] = math.nan
        out["speed_at_step_kmh"] = math.nan
        out["mean_accel_low_mu_mps2"] = math.nan
        out["peak_wheel_speed_fr_low_mu_kmh"] = math.nan
        out["sigma_ref_fr_low_mu"] = math.nan
    solved = trace["solver_ok"] >= 0
    solve_ms = trace["solve_ms"][solved]
    out["solve_ms_median"] = float(np.median(solve_ms)) if solve_ms.size else 0.0
    out["solve_ms_max"] = float(np.max(solve_ms)) if solve_ms.size else 0.0
    out["solver_failures"] = int(solver_failures)
    out["steps"] = len(trace)
    return out


def json_ready(metrics: dict[str, Any]) -> dict[str, Any]:
    """NaN/inf -> None so the result is strict JSON."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in metrics.items()}
