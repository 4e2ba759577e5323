"""The orchestrator ends every process it started: on Ctrl-C, and when a node fails."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path


def _node_pids(marker: str) -> list[int]:
    """Processes whose command line names ``marker`` (the run's output directory)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if marker in cmdline and "--ros-args" in cmdline:
            pids.append(int(entry.name))
    return pids


def _default_sigint() -> None:
    """Ctrl-C's default action in the demo, as in a terminal: a suite started in the
    background of a non-interactive shell (``make test &``) inherits SIGINT ignored, and
    Python then keeps it ignored (seen here: the demo ran to its end, exit status 0)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start_demo(venv_bin: Path, out: Path) -> subprocess.Popen:
    return subprocess.Popen([str(venv_bin / "traction"), "demo", "--out", str(out),
                             "--configurations", "nmpc", "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint)


def _wait_for_nodes(out: Path, count: int, timeout_s: float = 60.0) -> list[int]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        pids = _node_pids(str(out))
        log = out / "nmpc" / "logs" / "plant_simulator.log"
        if len(pids) >= count and log.is_file():
            return pids
        time.sleep(0.2)
    raise AssertionError(f"the demo did not start {count} nodes within {timeout_s} s")


def test_ctrl_c_ends_every_node_process(venv_bin: Path, tmp_path: Path) -> None:
    out = tmp_path / "demo"
    demo = _start_demo(venv_bin, out)
    try:
        assert len(_wait_for_nodes(out, 6)) == 6  # the five nodes and the run's recorder
        time.sleep(2.0)  # into start-up or the run
        demo.send_signal(signal.SIGINT)
        _, err = demo.communicate(timeout=30)
    finally:
        if demo.poll() is None:
            demo.kill()
    assert demo.returncode == 130 and "interrupted" in err, err
    assert _node_pids(str(out)) == []


def test_a_failing_node_ends_the_demo_with_its_reason_and_the_other_nodes(
        venv_bin: Path, tmp_path: Path) -> None:
    out = tmp_path / "demo"
    demo = _start_demo(venv_bin, out)
    try:
        _wait_for_nodes(out, 5)
        victim = next(pid for pid in _node_pids(str(out))
                      if "state_estimator" in Path(f"/proc/{pid}/cmdline").read_text())
        os.kill(victim, signal.SIGKILL)
        _, err = demo.communicate(timeout=60)
    finally:
        if demo.poll() is None:
            demo.kill()
    assert demo.returncode == 2, err
    assert "node state_estimator exited with status -9" in err
    assert _node_pids(str(out)) == []
