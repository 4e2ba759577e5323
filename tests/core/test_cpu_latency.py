"""The CPU wake-up latency request (Linux PM QoS): held while open, withdrawn on close, and
refused with a message naming the value or the device."""

from __future__ import annotations

import os
import struct
from pathlib import Path

import pytest

from traction_control.cpu_latency import (DEVICE, MAX_US, CpuLatencyError, CpuLatencyRequest,
                                          system_limit_us)

needs_device = pytest.mark.skipif(not os.access(DEVICE, os.W_OK),
                                  reason=f"{DEVICE} is not writable here (needs root)")


@needs_device
def test_the_limit_holds_while_the_request_is_open_and_the_smallest_request_wins() -> None:
    before = system_limit_us()
    assert before > 50  # nobody else holds a small limit now (else this test proves nothing)
    with CpuLatencyRequest(50) as loose:
        assert loose.held and system_limit_us() == 50
        with CpuLatencyRequest(0):
            assert system_limit_us() == 0
        assert system_limit_us() == 50
    assert not loose.held and system_limit_us() == before
    loose.close()  # idempotent
    assert system_limit_us() == before


@pytest.mark.parametrize("value", [-1, MAX_US + 1, 1.5, True, "0"])
def test_a_value_outside_the_range_is_refused_naming_it(value: object) -> None:
    with pytest.raises(CpuLatencyError, match=rf"cpu wake-up latency {value!r}: expected a "
                       rf"whole number of microseconds in \[0, {MAX_US}\]"):
        CpuLatencyRequest(value)  # type: ignore[arg-type]


def test_a_missing_device_is_refused_naming_it_and_the_reason(tmp_path: Path) -> None:
    missing = tmp_path / "no-such-device"
    with pytest.raises(CpuLatencyError, match=f"{missing}: No such file or directory"):
        CpuLatencyRequest(0, device=missing)
    with pytest.raises(CpuLatencyError, match=f"{missing}: No such file or directory"):
        system_limit_us(missing)


def test_the_request_is_a_native_32_bit_integer_in_microseconds(tmp_path: Path) -> None:
    stand_in = tmp_path / "device"  # a file takes the device's place to show the bytes written
    stand_in.write_bytes(b"")
    with CpuLatencyRequest(123, device=stand_in):
        pass
    assert stand_in.read_bytes() == struct.pack("=i", 123)
    assert system_limit_us(stand_in) == 123
    stand_in.write_bytes(b"\x01")
    with pytest.raises(CpuLatencyError, match="expected a 32-bit value, read 1 bytes"):
        system_limit_us(stand_in)
