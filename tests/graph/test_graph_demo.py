"""``traction demo``: the README's main command runs the graph and writes the results."""

from __future__ import annotations

import csv
import json
import subprocess
from pathlib import Path

import pytest


def test_demo_runs_the_graph_and_writes_results_and_report(venv_bin: Path, tmp_path: Path) -> None:
    out = tmp_path / "demo"
    process = subprocess.run([str(venv_bin / "traction"), "demo", "--out", str(out),
                              "--configurations", "passive", "--quiet"],
                             capture_output=True, text=True, timeout=300)
    assert process.returncode == 0, process.stderr
    for name in ("metrics.json", "trace.csv", "fig3.png", "estimation.png", "run.json",
                 "params.yaml", "diagnostics.json", "logs/plant_simulator.log"):
        assert (out / "passive" / name).is_file(), name
    metrics = json.loads((out / "passive" / "metrics.json").read_text(encoding="utf-8"))
    assert metrics["runner"] == "ros2 graph" and metrics["timing_mode"] == "lockstep"
    assert metrics["configuration"] == "passive" and metrics["steps"] > 400
    assert metrics["peak_slip_fr"] > 0.7  # passive spins up on the low-friction boards
    assert metrics["realtime_factor"] > 0.0
    # every step's chain timed: its sample out to its command in
    timing = list(csv.DictReader((out / "passive" / "timing.csv").open(encoding="utf-8")))
    assert len(timing) == metrics["steps"] and all(r["on_time"] == "1" for r in timing)
    chain = sorted(float(r["latency_ms"]) for r in timing)
    assert 0.0 < chain[0] and chain[-1] == pytest.approx(metrics["latency_ms_max"], abs=1e-3)
    assert metrics["latency_ms_p50"] <= metrics["latency_ms_p99"] <= metrics["latency_ms_max"]
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "ROS 2 node graph" in report and "## Timing of the graph (lockstep)" in report
    assert f"| {metrics['latency_ms_p50']:.2f} / {metrics['latency_ms_p99']:.2f} / " in report
    assert (out / "fig3_compare.png").stat().st_size > 10_000


def test_demo_refuses_an_unknown_mode(venv_bin: Path, tmp_path: Path) -> None:
    process = subprocess.run([str(venv_bin / "traction"), "demo", "--out", str(tmp_path),
                              "--mode", "fastest"], capture_output=True, text=True, timeout=60)
    assert process.returncode == 2 and "--mode" in process.stderr


def test_demo_refuses_a_cpu_wakeup_latency_out_of_range(venv_bin: Path, tmp_path: Path) -> None:
    for args in (["--cpu-wakeup-latency-us", "-2"],
                 ["--cpu-wakeup-latency-us", "0", "--inprocess"]):
        process = subprocess.run([str(venv_bin / "traction"), "demo", "--out", str(tmp_path),
                                  *args], capture_output=True, text=True, timeout=60)
        assert process.returncode == 2, process.stderr
        assert "--cpu-wakeup-latency-us" in process.stderr and "1000000 us" in process.stderr
        assert not any(tmp_path.iterdir())  # refused before anything ran
