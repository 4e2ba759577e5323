"""nodes/wire.py: the control messages' CDR read and written in Python agrees with rclpy's
own serializer, for every type the nodes send and receive that way, and bad bytes are a
WireError naming the type, never another exception."""

from __future__ import annotations

import array
import math
import struct

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu
from std_msgs.msg import Empty
from traction_msgs.msg import (DriverRequest, FrictionMap, FrictionPreview, PowertrainState,
                               PredictedState, TorqueCommand, VehicleState, WheelSpeeds)

from traction_control.nodes.wire import Codec, WireError, codec_for, new

CONTROL_TYPES = (Clock, WheelSpeeds, Imu, PowertrainState, DriverRequest, VehicleState,
                 FrictionPreview, PredictedState, TorqueCommand)
CHARACTERS = "ab_:µäö€𝜇"  # of 1 to 4 bytes in UTF-8


def fill(msg, rng: np.random.Generator):
    """Random values in every field of ``msg`` (recursively); strings and sequences of
    varying length, so that the fields after them start at every alignment."""
    for name, kind in msg.get_fields_and_field_types().items():
        value = getattr(msg, name)
        if hasattr(value, "get_fields_and_field_types"):
            fill(value, rng)
        elif kind == "double":
            setattr(msg, name, float(rng.normal(0.0, 1e3)))
        elif kind == "float":
            setattr(msg, name, float(np.float32(rng.normal())))
        elif kind in ("uint64", "uint32", "uint8", "int32"):
            bits = {"uint64": 64, "uint32": 32, "uint8": 8, "int32": 31}[kind]
            setattr(msg, name, int(rng.integers(0, 2**bits - 1, dtype=np.uint64)))
        elif kind == "string":  # 0 to 12 characters: every alignment after it
            setattr(msg, name, "".join(rng.choice(list(CHARACTERS), int(rng.integers(0, 13)))))
        elif kind == "sequence<double>":
            setattr(msg, name, array.array("d", rng.normal(size=int(rng.integers(0, 60)))))
        elif kind.startswith("double["):
            value[:] = rng.normal(size=value.size)
        else:
            raise AssertionError(f"no filler for {name}: {kind}")
    return msg


@pytest.mark.parametrize("msg_type", CONTROL_TYPES, ids=lambda t: t.__name__)
def test_the_codec_reads_and_writes_what_rclpy_does(msg_type) -> None:
    """40 random messages per type: rclpy reads the codec's bytes back as the message, and
    the codec reads rclpy's bytes as it, with the field types the generated class keeps
    (numbers, str, array.array, numpy arrays, nested messages)."""
    codec = codec_for(msg_type)
    rng = np.random.default_rng(7)
    for _ in range(40):
        msg = fill(msg_type(), rng)
        assert deserialize_message(codec.encode(msg), msg_type) == msg
        back = codec.decode(serialize_message(msg))
        assert type(back) is msg_type and back == msg
        for name in msg.get_fields_and_field_types():
            assert type(getattr(back, name)) is type(getattr(msg, name)), name


def bits(value: float) -> bytes:
    return struct.pack("<d", value)


def test_nan_and_infinities_cross_bit_for_bit() -> None:
    """A node must see the non-finite values it refuses, exactly as sent (a NaN's payload
    too)."""
    payload_nan = struct.unpack("<d", bytes.fromhex("2301000000f0ff7f"))[0]
    values = {"speed": math.nan, "position": math.inf, "acceleration": -math.inf,
              "fz_fl": -0.0, "fz_fr": payload_nan}
    msg = VehicleState(**values)
    for back in (codec_for(VehicleState).decode(serialize_message(msg)),
                 deserialize_message(codec_for(VehicleState).encode(msg), VehicleState)):
        for name, value in values.items():
            assert bits(getattr(back, name)) == bits(value), name


def test_strings_are_c_strings_as_rclpy_has_them() -> None:
    """An embedded NUL ends the string, and invalid UTF-8 is replaced, as rclpy reads
    them; a fixed array of the wrong length is refused, not written shifted."""
    msg = FrictionPreview(reason="stale\x00map")
    assert deserialize_message(codec_for(FrictionPreview).encode(msg), FrictionPreview).reason \
        == deserialize_message(serialize_message(msg), FrictionPreview).reason == "stale"
    data = bytearray(serialize_message(FrictionPreview(reason="mu")))
    data[data.rindex(b"mu")] = 0xFF
    assert codec_for(FrictionPreview).decode(bytes(data)).reason \
        == deserialize_message(bytes(data), FrictionPreview).reason
    imu = Imu()
    imu._orientation_covariance = np.zeros(10)  # past the setter's check
    with pytest.raises(ValueError, match="Imu.orientation_covariance: 10 elements"):
        codec_for(Imu).encode(imu)


@pytest.mark.parametrize("msg_type", (VehicleState, FrictionPreview, TorqueCommand, Imu),
                         ids=lambda t: t.__name__)
def test_bytes_that_are_not_the_message_are_a_wire_error(msg_type) -> None:
    """Every truncation of a message, a big-endian header and random bytes: a WireError
    that names the type (the subscription then counts the message rejected)."""
    codec = codec_for(msg_type)
    data = serialize_message(fill(msg_type(), np.random.default_rng(3)))
    payload_end = len(codec.encode(codec.decode(data)))
    for cut in range(payload_end):
        with pytest.raises(WireError, match=msg_type.__name__):
            codec.decode(data[:cut])
    with pytest.raises(WireError, match="is not little-endian CDR"):
        codec.decode(b"\x00\x00" + data[2:])
    rng = np.random.default_rng(5)
    for _ in range(200):
        garbage = b"\x00\x01\x00\x00" + rng.integers(0, 256, int(rng.integers(0, 400)),
                                                     dtype=np.uint8).tobytes()
        try:
            codec.decode(garbage)
        except WireError as exc:
            assert msg_type.__name__ in str(exc)


def test_a_type_it_cannot_read_is_refused_when_built() -> None:
    with pytest.raises(TypeError, match="FrictionMap.segments: UnboundedSequence fields"):
        Codec(FrictionMap)
    with pytest.raises(TypeError, match="Empty: a message without fields"):
        Codec(Empty)


@pytest.mark.parametrize("msg_type", CONTROL_TYPES, ids=lambda t: t.__name__)
def test_a_new_message_equals_the_constructors_and_shares_nothing(msg_type) -> None:
    """``wire.new`` (what the converters build messages from) gives what ``msg_type()``
    gives, with nested messages, sequences and arrays of its own."""
    first, second = new(msg_type), new(msg_type)
    assert type(first) is msg_type and first == msg_type()
    fill(first, np.random.default_rng(11))
    assert second == msg_type() and first != second
