"""Two real processes exchange traction_msgs over Fast DDS on loopback."""

from __future__ import annotations

import json
import queue
import signal
import subprocess
import threading
import time
from pathlib import Path

from ros_msg_tools import message_class, sample_data

PEER = Path(__file__).with_name("dds_peer.py")
TIMEOUT = 25.0  # [s] for both sides to receive; discovery on loopback takes about 1 s


def _read_lines(stream, name: str, lines: queue.Queue) -> None:
    for line in stream:
        lines.put((name, line.rstrip("\n")))


def test_two_processes_exchange_torque_command_and_wheel_speeds(
        venv_python: Path, ros_env: dict[str, str]) -> None:
    torque_type, wheels_type = "traction_msgs/TorqueCommand", "traction_msgs/WheelSpeeds"
    torque = sample_data(message_class(torque_type), seed=3)
    torque.update(torque_mod=87.5, torque_driver=120.0, mode=2, solver_status=0)
    wheels = sample_data(message_class(wheels_type), seed=4)
    wheels.update(omega_fl=101.25, omega_fr=99.5, omega_rl=95.0, omega_rr=95.125)
    topics = {"cmd": "/test/powertrain/torque_command", "wheels": "/test/vehicle/wheel_speeds"}
    commands = {
        "a": ["--publish", torque_type, topics["cmd"], json.dumps(torque),
              "--expect", wheels_type, topics["wheels"]],
        "b": ["--publish", wheels_type, topics["wheels"], json.dumps(wheels),
              "--expect", torque_type, topics["cmd"]],
    }
    lines: queue.Queue = queue.Queue()
    processes = {}
    try:
        for name, arguments in commands.items():
            processes[name] = subprocess.Popen(
                [str(venv_python), str(PEER), "--name", name, "--timeout", str(TIMEOUT),
                 *arguments],
                env=ros_env, cwd=PEER.parent, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                text=True)
            threading.Thread(target=_read_lines, args=(processes[name].stdout, name, lines),
                             daemon=True).start()
        received: dict[str, dict] = {}
        deadline = time.monotonic() + TIMEOUT
        while len(received) < 2 and time.monotonic() < deadline:
            try:
                name, line = lines.get(timeout=0.2)
            except queue.Empty:
                if any(p.poll() is not None for p in processes.values()):
                    break  # a peer died: report below
                continue
            if line.startswith("RECEIVED "):
                received[name] = json.loads(line[len("RECEIVED "):])
    finally:
        for process in processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        errors = {}
        for name, process in processes.items():
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
            errors[name] = process.stderr.read()
    missing = sorted(set(commands) - set(received))
    assert not missing, (f"peer(s) {missing} received nothing within {TIMEOUT} s on domain "
                         f"{ros_env['ROS_DOMAIN_ID']}; stderr: {errors}")
    assert received["a"] == wheels
    assert received["b"] == torque
    assert received["b"]["torque_mod"] == 87.5 and received["b"]["mode"] == 2
    assert received["a"]["omega_rr"] == 95.125
    assert received["b"]["sequence"] == torque["sequence"] > 2**63  # full uint64 width
