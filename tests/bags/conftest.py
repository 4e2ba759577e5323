"""Shared fixtures of the bag tests: one recorded lockstep run of the real node graph.

The run (preview configuration, simulation preset, step-mu, 440 steps) goes through the five
node processes over Fast DDS on an isolated domain, with the run's recorder (``GraphSpec.record``,
as ``traction demo`` records) and a second recorder (``traction record``) that is killed with
SIGKILL half-way through. Run with the project venv's Python (``.venv/bin/python -m pytest
tests/bags``).
"""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import pytest

with warnings.catch_warnings():  # lark 0.12 (rosidl) imports the deprecated sre_* modules
    warnings.simplefilter("ignore", DeprecationWarning)
    import rosidl_generator_py  # noqa: F401

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests" / "graph"))  # the graph tests' helpers (graph_scenarios)
KILLED_CHUNK_BYTES = 16384  # [bytes] the killed recorder's chunks: many complete ones
KILLED_INFO = ("configuration=preview", "note=killed on purpose")  # traction record --info


@dataclasses.dataclass(frozen=True)
class RecordedRun:
    """What the recorded run left.

    Attributes:
        out: the run's directory (metrics.json, trace.csv, run.json as traction demo writes).
        bag: the run's bag (out/bag).
        killed: the bag of the recorder killed with SIGKILL.
        killed_at_step: plant steps done when it was killed, as the plant's last status
            before the kill said (its diagnostics period late, so at most the true count).
        killed_by_step: plant steps done by the plant's second status received after the
            kill (published after it, so at least the true count).
        killed_info: the run information the killed recorder was given (--info).
        steps: control steps of the run.
        metrics: the run's metrics.json.
        record_wall_s: wall time of the recorded run, start to finish [s].
    """

    out: Path
    bag: Path
    killed: Path
    killed_at_step: int
    killed_by_step: int
    killed_info: dict[str, str]
    steps: int
    metrics: dict[str, Any]
    record_wall_s: float


@pytest.fixture(scope="session")
def venv_bin() -> Path:
    """The venv's executables (python, traction)."""
    assert sys.prefix != sys.base_prefix, (
        f"tests/bags must run with the project venv's Python, not {sys.executable}")
    return Path(sys.prefix) / "bin"


def _wait_subscribed(session: Any, name: str, timeout_s: float) -> None:
    from traction_control.nodes.recorder import expected_publishers, unmatched
    deadline = time.monotonic() + timeout_s
    while True:
        values = session.monitor.status.get(name)
        if values is not None and not unmatched(values, expected_publishers()):
            return
        assert time.monotonic() < deadline, f"{name} not subscribed: {values}"
        session.spin_for(0.1)


@pytest.fixture(scope="session")
def recorded_run(tmp_path_factory: pytest.TempPathFactory, venv_bin: Path) -> RecordedRun:
    """A lockstep run recorded twice: to the end, and by a recorder killed half-way."""
    from traction_control.bags.cli import RECORD_NODE
    from traction_control.graph.session import GraphSession, GraphSpec, isolated_environment
    from traction_control.sim.experiment import Setup, write_run

    base = tmp_path_factory.mktemp("bags")
    out, killed = base / "preview", base / "killed"
    spec = GraphSpec("preview", mode="lockstep", record=True)
    with GraphSession(spec, out) as session:
        env = isolated_environment(session.domain_id, out / "fastdds.xml")
        log = open(base / "killed_recorder.log", "wb")
        recorder = subprocess.Popen(
            [str(venv_bin / "traction"), "record", "--out", str(killed), "--use-sim-time",
             "--chunk-bytes", str(KILLED_CHUNK_BYTES), "--info", *KILLED_INFO, "--quiet"],
            env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            session.wait_ready()
            _wait_subscribed(session, RECORD_NODE, 60.0)
            started = time.monotonic()
            session.start()
            session.wait_until(lambda s: s.step()[1] > 0 and s.step()[0] >= s.step()[1] // 2,
                               120.0, "half of the run")
            killed_at = session.step()[0]
            statuses = session.monitor.received.get("plant_simulator", 0)
            os.killpg(recorder.pid, signal.SIGKILL)
            # the second status received after the kill was published after it (the first
            # may have been on its way); a fixed wait of 0.6 s missed that under load
            session.wait_until(
                lambda s: s.monitor.received.get("plant_simulator", 0) >= statuses + 2, 30.0,
                "two plant statuses after the kill")
            killed_by = session.step()[0]
            recorder.wait(timeout=10)
            session.wait_finished()
            wall_s = time.monotonic() - started
            result = session.result()
        finally:
            if recorder.poll() is None:
                os.killpg(recorder.pid, signal.SIGKILL)
                recorder.wait(timeout=10)
            log.close()
    setup = Setup.load()
    metrics = write_run(result, out, extra={"preset": setup.controller.preset,
                                            "solver": setup.controller.solver.kind,
                                            "runner": "ros2 graph", "timing_mode": "lockstep"})
    return RecordedRun(out=out, bag=out / "bag", killed=killed, killed_at_step=killed_at,
                       killed_by_step=killed_by,
                       killed_info=dict(item.split("=", 1) for item in KILLED_INFO),
                       steps=len(result.trace), metrics=metrics, record_wall_s=wall_s)
