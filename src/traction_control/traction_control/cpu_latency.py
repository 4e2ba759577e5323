"""A CPU wake-up latency limit for the process's lifetime (Linux PM QoS).

A process that writes a 32-bit limit in microseconds to ``/dev/cpu_dma_latency`` and keeps
the file open asks the kernel not to enter CPU idle states that take longer than that to
leave; closing the file withdraws the request (the kernel honours the smallest open
request). It is the usual real-time setting of a control computer (cyclictest and tuned's
latency-performance profile use it), and needs root or write access to the device.

Why the stack offers it, measured on this project's 2-core virtual machine: a publish of an
empty VehicleState takes about 5 us when the process has been busy, but 84 us right after a
1 ms sleep, because the idle virtual CPU halts and its wake-up is slow (the guest's halt
polling is off, ``haltpoll.guest_halt_poll_ns=0``). Every node of the graph sleeps between
messages and so pays this on every message. With a 0 us limit the idle CPU polls instead
of halting: the same publish after a sleep takes 9 us. The price is a CPU that never sleeps
while the limit is held.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

from traction_control.errors import TractionError

DEVICE = Path("/dev/cpu_dma_latency")
MAX_US = 1_000_000  # [us] limits beyond a second ask for nothing a controller needs
LOW_LATENCY_US = 0  # [us] the limit ``traction bench`` measures the graph with, too
_FORMAT = "=i"      # the kernel reads a native 32-bit signed integer


class CpuLatencyError(TractionError):
    """The wake-up latency limit could not be requested (value out of range, no device,
    no permission)."""


class CpuLatencyRequest:
    """Hold ``max_us`` as the CPU wake-up latency limit until :meth:`close`.

    Args:
        max_us: the longest acceptable wake-up latency [us], 0 to ``MAX_US``; 0 keeps idle
            CPUs polling.
        device: the PM QoS device.

    Raises:
        CpuLatencyError: naming the value or the device and the reason.
    """

    def __init__(self, max_us: int, device: Path = DEVICE) -> None:
        self._fd: int | None = None
        if isinstance(max_us, bool) or not isinstance(max_us, int) or not 0 <= max_us <= MAX_US:
            raise CpuLatencyError(f"cpu wake-up latency {max_us!r}: expected a whole number of "
                                  f"microseconds in [0, {MAX_US}]")
        self.max_us = max_us
        self.device = Path(device)
        try:
            self._fd = os.open(self.device, os.O_WRONLY)
        except OSError as exc:
            raise CpuLatencyError(f"cannot request a CPU wake-up latency of {max_us} us: "
                                  f"{self.device}: {exc.strerror} (needs root or write access "
                                  "to the device)") from None
        try:
            os.write(self._fd, struct.pack(_FORMAT, max_us))
        except OSError as exc:
            self.close()
            raise CpuLatencyError(f"cannot request a CPU wake-up latency of {max_us} us: "
                                  f"writing {self.device}: {exc.strerror}") from None

    @property
    def held(self) -> bool:
        """True while the request is in force."""
        return self._fd is not None

    def close(self) -> None:
        """Withdraw the request (idempotent)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> "CpuLatencyRequest":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        self.close()


def held_report(max_us: int) -> str:
    """How a node reports a held request on /diagnostics (``cpu_wakeup_latency``)."""
    return f"held at {max_us} us"


def system_limit_us(device: Path = DEVICE) -> int:
    """The limit in force now, over every process's request [us] (the kernel's default,
    2 000 000 000, when nobody asks for one).

    Raises:
        CpuLatencyError: the device cannot be read.
    """
    try:
        with open(device, "rb") as stream:
            data = stream.read(struct.calcsize(_FORMAT))
    except OSError as exc:
        raise CpuLatencyError(f"{device}: {exc.strerror}") from None
    if len(data) != struct.calcsize(_FORMAT):
        raise CpuLatencyError(f"{device}: expected a 32-bit value, read {len(data)} bytes")
    return int(struct.unpack(_FORMAT, data)[0])
