"""Child processes of the orchestrator: one per node, each in its own process group.

Every child gets a session (process group) of its own, so a signal to the group reaches the
node and anything it started, and a Ctrl-C in the terminal reaches only the orchestrator,
which then stops the children in order: SIGINT (rclpy shuts down cleanly), then SIGTERM, then
SIGKILL. On Linux a child also receives SIGTERM when the orchestrator dies
(``PR_SET_PDEATHSIG``), so no node outlives a killed orchestrator.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Sequence

from traction_control.errors import TractionError

PACKAGE = "traction_control"
_PR_SET_PDEATHSIG = 1


class GraphError(TractionError):
    """The node graph could not be started, stalled, or a node died."""


def node_command(executable: str, module: str) -> list[str]:
    """How to start a node: the ament executable ``<prefix>/lib/traction_control/<name>``
    (the package's prefix from the ament index, as ``ros2 run`` finds it, or this venv),
    else ``python -m <module>``."""
    prefixes = [Path(sys.prefix)]
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix
        try:
            prefixes.insert(0, Path(get_package_prefix(PACKAGE)))
        except (PackageNotFoundError, OSError):  # OSError: AMENT_PREFIX_PATH not set
            pass
    except ImportError:
        pass
    for prefix in prefixes:
        path = prefix / "lib" / PACKAGE / executable
        if path.is_file() and os.access(path, os.X_OK):
            return [str(path)]
    return [sys.executable, "-m", module]


def _die_with_parent() -> None:  # runs in the child between fork and exec
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass  # not Linux: the orchestrator's finally-block still stops the children


def process_cpu_s(pid: int) -> float | None:
    """User plus system CPU time of process ``pid`` and all its threads [s], from
    /proc/PID/stat (in clock ticks, 10 ms here); None where it cannot be read."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as stream:
            fields = stream.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # fields 14, 15
    except (OSError, IndexError, ValueError):
        return None


class NodeProcess:
    """One running node.

    Args:
        name: node name (also the log file's name).
        command: argv.
        env: environment.
        log_path: file receiving stdout and stderr.
    """

    def __init__(self, name: str, command: Sequence[str], env: dict[str, str],
                 log_path: Path) -> None:
        self.name = name
        self.log_path = log_path
        log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(log_path, "wb")
        self.popen = subprocess.Popen(list(command), env=env, stdout=self._log,
                                      stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                      start_new_session=True, preexec_fn=_die_with_parent)

    @property
    def pid(self) -> int:
        """Process id (also its process group id)."""
        return self.popen.pid

    def running(self) -> bool:
        """True while the process has not exited."""
        return self.popen.poll() is None

    def cpu_s(self) -> float | None:
        """CPU time the node's process has used so far, user and system, all its threads
        (those that ended included) [s]; None once it has exited or off Linux."""
        return process_cpu_s(self.popen.pid) if self.running() else None

    def signal(self, sig: int) -> None:
        """Send ``sig`` to the node's process group (ignored once it is gone)."""
        if self.running():
            try:
                os.killpg(self.popen.pid, sig)
            except ProcessLookupError:
                pass

    def log_tail(self, lines: int = 15) -> str:
        """The last lines of the node's output."""
        self._log.flush()
        try:
            text = self.log_path.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return ""
        return "\n".join(text.splitlines()[-lines:])

    def close(self) -> None:
        """Close the log file."""
        self._log.close()


class ProcessGroup:
    """The nodes of one run; a context manager that always stops every one of them."""

    def __init__(self) -> None:
        self.processes: dict[str, NodeProcess] = {}
        self.expected_exits: set[str] = set()

    def start(self, name: str, command: Sequence[str], env: dict[str, str],
              log_path: Path) -> NodeProcess:
        """Start one node."""
        process = NodeProcess(name, command, env, log_path)
        self.processes[name] = process
        return process

    def cpu_s(self) -> dict[str, float]:
        """:meth:`NodeProcess.cpu_s` of every node still running, by name [s]."""
        return {name: used for name, process in self.processes.items()
                if (used := process.cpu_s()) is not None}

    def check_alive(self) -> None:
        """Raise if a node has exited.

        Raises:
            GraphError: naming the node, its exit status and the end of its log.
        """
        for process in self.processes.values():
            code = process.popen.poll()
            if code is not None and process.name not in self.expected_exits:
                raise GraphError(f"node {process.name} exited with status {code}; last output "
                                 f"({process.log_path}):\n{process.log_tail()}")

    def kill(self, name: str, sig: int = signal.SIGKILL) -> NodeProcess:
        """Send ``sig`` to one node on purpose (its exit is then not an error)."""
        process = self.processes[name]
        self.expected_exits.add(name)
        process.signal(sig)
        return process

    def stop(self, grace_s: float = 5.0) -> dict[str, int]:
        """Stop every node: SIGINT, then SIGTERM, then SIGKILL; returns the exit statuses."""
        for sig, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, 2.0),
                            (signal.SIGKILL, 2.0)):
            alive = [p for p in self.processes.values() if p.running()]
            if not alive:
                break
            for process in alive:
                process.signal(sig)
            deadline = time.monotonic() + wait_s
            while time.monotonic() < deadline and any(p.running() for p in alive):
                time.sleep(0.02)
        codes = {}
        for process in self.processes.values():
            try:
                codes[process.name] = process.popen.wait(timeout=1.0)
            except subprocess.TimeoutExpired:
                codes[process.name] = -9
            process.close()
        return codes

    def __enter__(self) -> "ProcessGroup":
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
