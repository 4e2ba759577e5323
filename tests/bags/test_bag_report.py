"""``traction report BAG``: the recording run's metrics and trace from the bag alone."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

from traction_control.nodes.plant_simulator import LOCKSTEP_TIMING_KEYS

# The one label a report from a bag gives differently: who computed the metrics.
NOT_IN_BAG = {"runner"}


def test_report_gives_the_run_metrics_and_trace_exactly(recorded_run, venv_bin: Path,
                                                        tmp_path: Path) -> None:
    started = time.monotonic()
    done = subprocess.run([str(venv_bin / "traction"), "report", str(recorded_run.bag),
                           "--out", str(tmp_path)], capture_output=True, text=True,
                          timeout=120)
    report_s = time.monotonic() - started
    assert done.returncode == 0, done.stderr
    assert "peak_slip_fr" in done.stdout
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    expected = json.loads((recorded_run.out / "metrics.json").read_text())
    for key, value in expected.items():
        if key not in NOT_IN_BAG:
            assert metrics[key] == value, key
    assert metrics["runner"] == "bag" and metrics["steps"] == recorded_run.steps == 440
    assert (tmp_path / "trace.csv").read_bytes() == (recorded_run.out / "trace.csv").read_bytes()
    assert (tmp_path / "fig3.png").stat().st_size > 10_000
    assert (tmp_path / "estimation.png").stat().st_size > 10_000
    assert "(complete)" in (tmp_path / "report.md").read_text()
    assert report_s < 30.0


def test_traction_demo_records_a_bag_per_configuration_next_to_its_report(
        venv_bin: Path, tmp_path: Path) -> None:
    done = subprocess.run([str(venv_bin / "traction"), "demo", "--configurations", "passive",
                           "--preset", "experiment", "--out", str(tmp_path), "--quiet"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "report.md").is_file()
    bag = tmp_path / "passive" / "bag"
    assert (bag / "metadata.yaml").is_file() and (bag / "bag.mcap").is_file()
    report = subprocess.run([str(venv_bin / "traction"), "report", str(bag), "--out",
                             str(tmp_path / "from-bag"), "--quiet"], capture_output=True,
                            text=True, timeout=120)
    assert report.returncode == 0, report.stderr
    metrics = json.loads((tmp_path / "from-bag" / "metrics.json").read_text())
    expected = json.loads((tmp_path / "passive" / "metrics.json").read_text())
    # the plant's wall clock (the run's speed, each step's chain) and the node processes'
    # CPU time: not in a bag
    timing = {"realtime_factor", "wall_time_s", "node_cpu_s", *LOCKSTEP_TIMING_KEYS}
    assert set(expected) - set(metrics) == timing
    for key in set(expected) - timing - NOT_IN_BAG:
        assert metrics[key] == expected[key], key
    assert metrics["configuration"] == "passive" and metrics["preset"] == "experiment"
