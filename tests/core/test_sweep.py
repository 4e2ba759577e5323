"""The sweep on a subset of Fig. 6: compensation keeps RMSE flat, its absence does not."""

from __future__ import annotations

import csv

from traction_control.analysis.sweep import Case, run_sweep


def test_delay_compensation_trend(tmp_path) -> None:
    cases = [Case(c, 0.14, d) for c in ("preview", "preview-nocomp") for d in (0.0, 0.06)]
    rows = run_sweep(tmp_path, case_list=cases, workers=2, show_progress=False)
    rmse = {(r["controller"], r["delay_s"]): r["rmse_slip_fr"] for r in rows}
    assert abs(rmse[("preview", 0.06)] - rmse[("preview", 0.0)]) <= 0.25 * rmse[("preview", 0.0)]
    assert rmse[("preview-nocomp", 0.06)] > 1.25 * rmse[("preview-nocomp", 0.0)]
    with open(tmp_path / "sweep.csv", newline="") as stream:
        table = list(csv.DictReader(stream))
    assert len(table) == 4
    assert {"controller", "tau_s", "delay_s", "peak_slip_fr", "rmse_slip_fr",
            "distance_m"} <= set(table[0])
    for name in ("fig6.png", "fig7.png", "report.md"):
        assert (tmp_path / name).stat().st_size > 1000
    assert "[x] Pre-NMPC with compensation" in (tmp_path / "report.md").read_text()
