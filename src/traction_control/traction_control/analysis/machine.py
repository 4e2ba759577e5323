"""What machine a benchmark ran on: CPU, kernel, virtualisation and the idle settings that
set how fast a sleeping node wakes up.

Sessions of this project run on fresh virtual machines of one kind, and the graph's figures
move with the machine far more than with the code. ``bench.json`` therefore records, next to
the figures, what is known of the machine they were measured on.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

HALT_POLL = "sys/module/haltpoll/parameters/guest_halt_poll_ns"
CPUIDLE_DRIVER = "sys/devices/system/cpu/cpuidle/current_driver"


def _read(root: Path, relative: str) -> str | None:
    try:
        return (root / relative).read_text(encoding="ascii").strip()
    except (OSError, UnicodeDecodeError):
        return None


def _cpuinfo(root: Path) -> tuple[str | None, bool | None]:
    """The first CPU's model name and whether the CPU flags say "hypervisor" (a virtual
    machine); (None, None) where /proc/cpuinfo cannot be read."""
    text = _read(root, "proc/cpuinfo")
    if text is None:
        return None, None
    model, flags = None, None
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if key == "model name" and model is None:
            model = value.strip()
        elif key == "flags" and flags is None:
            flags = value.split()
    return model, (None if flags is None else "hypervisor" in flags)


def describe_machine(root: Path = Path("/")) -> dict[str, Any]:
    """The machine under ``root`` (the real one by default; a directory laid out like it in
    tests): ``cpu_model``, ``cpus`` (usable by this process), ``kernel``, ``virtual``
    (the CPU flags' ``hypervisor`` bit), ``cpuidle_driver`` and ``guest_halt_poll_ns``
    (how long an idle virtual CPU polls before it halts, 0: it halts at once [ns]). A value
    that cannot be read is None."""
    model, virtual = _cpuinfo(root)
    halt_poll = _read(root, HALT_POLL)
    try:
        cpus: int | None = len(os.sched_getaffinity(0))
    except OSError:
        cpus = os.cpu_count()
    return {"cpu_model": model, "cpus": cpus, "kernel": _read(root, "proc/sys/kernel/osrelease"),
            "virtual": virtual,
            "cpuidle_driver": _read(root, CPUIDLE_DRIVER),
            "guest_halt_poll_ns": int(halt_poll) if halt_poll and halt_poll.isdigit() else None}


def machine_line(machine: dict[str, Any]) -> str:
    """One line for the bench's table, e.g. 'machine: Intel(R) Xeon(R) Processor, 2 CPUs,
    Linux 6.18.44, virtual, cpuidle haltpoll, halt polling 0 ns'."""
    parts = [machine.get("cpu_model") or "CPU unknown",
             f"{machine.get('cpus') or '?'} CPUs", f"Linux {machine.get('kernel') or '?'}"]
    if machine.get("virtual") is not None:
        parts.append("virtual" if machine["virtual"] else "bare metal")
    if machine.get("cpuidle_driver"):
        parts.append(f"cpuidle {machine['cpuidle_driver']}")
    if machine.get("guest_halt_poll_ns") is not None:
        parts.append(f"halt polling {machine['guest_halt_poll_ns']} ns")
    return "machine: " + ", ".join(parts)
