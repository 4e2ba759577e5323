"""What ``bench.json`` records of the machine it was measured on."""

from __future__ import annotations

import os
import platform
from pathlib import Path

from traction_control.analysis.machine import describe_machine, machine_line

CPUINFO = """processor\t: 0
model name\t: Example CPU @ 2.0GHz
flags\t\t: fpu sse2 hypervisor avx2

processor\t: 1
model name\t: Example CPU @ 2.0GHz
flags\t\t: fpu sse2 hypervisor avx2
"""


def _fake_root(tmp_path: Path, cpuinfo: str, halt_poll: str | None) -> Path:
    (tmp_path / "proc/sys/kernel").mkdir(parents=True)
    (tmp_path / "proc/cpuinfo").write_text(cpuinfo, encoding="ascii")
    (tmp_path / "proc/sys/kernel/osrelease").write_text("6.1.0-test\n", encoding="ascii")
    (tmp_path / "sys/devices/system/cpu/cpuidle").mkdir(parents=True)
    (tmp_path / "sys/devices/system/cpu/cpuidle/current_driver").write_text(
        "haltpoll\n", encoding="ascii")
    if halt_poll is not None:
        (tmp_path / "sys/module/haltpoll/parameters").mkdir(parents=True)
        (tmp_path / "sys/module/haltpoll/parameters/guest_halt_poll_ns").write_text(
            halt_poll, encoding="ascii")
    return tmp_path


def test_a_virtual_machine_with_halt_polling_is_described(tmp_path: Path) -> None:
    machine = describe_machine(_fake_root(tmp_path, CPUINFO, "200000\n"))
    assert machine["cpu_model"] == "Example CPU @ 2.0GHz"
    assert machine["virtual"] is True
    assert machine["kernel"] == "6.1.0-test"
    assert machine["cpuidle_driver"] == "haltpoll"
    assert machine["guest_halt_poll_ns"] == 200000
    assert machine["cpus"] == len(os.sched_getaffinity(0))  # this process's, not the root's
    assert machine_line(machine) == (
        f"machine: Example CPU @ 2.0GHz, {machine['cpus']} CPUs, Linux 6.1.0-test, virtual, "
        "cpuidle haltpoll, halt polling 200000 ns")


def test_what_cannot_be_read_is_none_and_left_out_of_the_line(tmp_path: Path) -> None:
    bare = CPUINFO.replace(" hypervisor", "")
    machine = describe_machine(_fake_root(tmp_path, bare, None))
    assert machine["virtual"] is False
    assert machine["guest_halt_poll_ns"] is None
    assert "halt polling" not in machine_line(machine)
    assert ", bare metal," in machine_line(machine)
    empty = describe_machine(tmp_path / "nothing-here")
    assert {k: empty[k] for k in ("cpu_model", "kernel", "virtual", "cpuidle_driver",
                                  "guest_halt_poll_ns")} == dict.fromkeys(
        ("cpu_model", "kernel", "virtual", "cpuidle_driver", "guest_halt_poll_ns"))
    assert machine_line(empty).startswith("machine: CPU unknown, ")


def test_this_machine_is_described_as_the_system_reports_it() -> None:
    machine = describe_machine()
    assert machine["kernel"] == platform.release()
    assert machine["cpus"] == len(os.sched_getaffinity(0))
    assert machine["cpu_model"]  # Linux with /proc: the model is there

