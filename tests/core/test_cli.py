"""The ``traction`` command: help everywhere, results written, bad input refused with exit 2."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

COMMANDS = [[], ["sim"], ["sweep"], ["demo"], ["bench"], ["fleet"], ["cloud"], ["cloud", "serve"],
            ["timeline"], ["record"], ["replay"], ["report"], ["road"]]


def _traction(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "traction_control.cli", *args],
                          capture_output=True, text=True, timeout=300, **kw)


@pytest.mark.parametrize("command", COMMANDS, ids=lambda c: " ".join(c) or "traction")
def test_help(command) -> None:
    proc = _traction(*command, "--help")
    assert proc.returncode == 0 and "usage:" in proc.stdout


def test_sim_writes_metrics_trace_and_plot(tmp_path) -> None:
    proc = _traction("sim", "--scenario", "step-mu", "--controller", "preview", "--preset",
                     "experiment", "--out", str(tmp_path), "--quiet")
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    for key in ("peak_slip_fr", "rmse_slip_fr", "peak_slip_fl", "rmse_slip_fl", "distance_m",
                "final_speed_mps", "mean_accel_low_mu_mps2", "solve_ms_median", "solve_ms_max",
                "solver_failures"):
        assert key in metrics
    assert metrics["configuration"] == "preview" and metrics["preset"] == "experiment"
    header = (tmp_path / "trace.csv").read_text().splitlines()[0].split(",")
    for column in ("torque_driver_nm", "torque_mod_nm", "torque_actual_nm", "speed_mps",
                   "wheel_speed_fr_mps", "slip_fr", "sigma_ref_fr", "mu_fl", "mu_fr", "position_m"):
        assert column in header
    assert (tmp_path / "fig3.png").stat().st_size > 10_000
    assert (tmp_path / "estimation.png").stat().st_size > 10_000


def test_malformed_scenario_exits_2_naming_the_field(tmp_path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("duration_s: 1.0\ndriver: {pedal: 2.0}\nroad: {segments: []}\n")
    proc = _traction("sim", "--scenario", str(bad), "--out", str(tmp_path / "o"), "--quiet")
    assert proc.returncode == 2
    assert "driver.pedal=2.0 outside [0.0, 1.0]" in proc.stderr


def test_unknown_controller_is_refused() -> None:
    proc = _traction("sim", "--controller", "turbo", "--out", "x")
    assert proc.returncode == 2 and "invalid choice" in proc.stderr


@pytest.mark.parametrize("args,message", [
    (["bench", "--out", "x", "--steps", "-3"],
     "argument --steps: '-3' must be a whole number >= 1"),
    (["bench", "--out", "x", "--realtime-s", "0"],
     "argument --realtime-s: '0' must be a finite number > 0"),
    (["sweep", "--out", "x", "--workers", "0"],
     "argument --workers: '0' must be a whole number >= 1"),
    (["fleet", "--out", "x", "--vehicles", "two"],
     "argument --vehicles: 'two' is not a whole number"),
    (["replay", "bag", "--start", "-1"], "argument --start: '-1' must be a finite number >= 0"),
    (["replay", "bag", "--rate", "inf"], "argument --rate: 'inf' must be a finite number > 0"),
    (["record", "--out", "x", "--chunk-bytes", "0"],
     "argument --chunk-bytes: '0' must be a whole number >= 1"),
    (["cloud", "certs", "--days", "0"], "argument --days: '0' must be a whole number >= 1"),
], ids=lambda a: " ".join(a) if isinstance(a, list) else "")
def test_an_out_of_range_number_is_refused_before_any_work(args, message, tmp_path) -> None:
    """Exit 2 with the option and the expected range named; nothing written."""
    proc = _traction(*args, cwd=tmp_path)
    assert proc.returncode == 2 and message in proc.stderr, proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_an_output_directory_that_cannot_be_made_exits_1_with_the_reason(tmp_path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    proc = _traction("sim", "--scenario", "step-mu", "--preset", "experiment", "--out",
                     str(blocker / "out"))
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.startswith("traction sim: error: ") and "a-file/out" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert "%|" not in proc.stderr  # before the run: its progress bar never started
