"""The control topics' messages read from and written to their CDR bytes in Python.

rclpy hands a subscription a Python message built field by field through the generated
class's ``__init__`` and property setters, and turns a published one back the same way;
for the small messages of the lockstep chain that conversion is most of what a callback
costs (measured on the graph's floor, see README "Why the graph"). A :class:`Codec` does
the same with :mod:`struct` on the serialized bytes (``raw=True`` subscriptions, and
``Publisher.publish(bytes)``): the wire format is unchanged, so ``ros2 topic echo``, bags
and other nodes see the same messages (only the padding bytes may differ: rclpy leaves them
as they were in memory), and ``tests/ros/test_wire.py`` checks every control message both
ways against rclpy's own serializer.

The format is the one Fast DDS uses for ROS 2 messages: a 4-byte encapsulation header
(``00 01``: plain CDR, little endian; no padding after the last field), then the fields in
order, each primitive aligned to its size counted from the end of the header, strings as a
uint32 length (the terminating NUL included) and their bytes, unbounded sequences as a
uint32 count and their elements, fixed arrays as their elements. Strings are C strings,
as rclpy writes and reads them: up to the first NUL, invalid UTF-8 replaced. Kinds the
control messages do not use (wide and bounded strings, bounded sequences, arrays or
sequences of booleans, strings or messages, ``byte`` fields, messages without fields) are
refused when a codec is built.

Decoding builds an object of the message's own class without running its constructor:
its slots are set directly (``_<field>``), as the generated ``__init__`` would set them
(numbers, ``str``, ``array.array`` for sequences, ``numpy.ndarray`` for fixed arrays,
messages for nested types, ``_check_fields`` as ``ROS_PYTHON_CHECK_FIELDS`` says), so every
converter in :mod:`.convert` reads it unchanged.
"""

from __future__ import annotations

import array
import importlib
import struct
from typing import Any, Callable

import numpy as np
import rosidl_parser.definition as idl

_CODES = {"boolean": "?", "uint8": "B", "int8": "b", "uint16": "H", "int16": "h",
          "uint32": "I", "int32": "i", "uint64": "Q", "int64": "q", "float": "f",
          "double": "d"}
_HEADER = b"\x00\x01\x00\x00"  # CDR, little endian, no options
_U32 = struct.Struct("<I")


class WireError(ValueError):
    """Bytes that are not a message of the codec's type (truncated, wrong encoding)."""


def _message_class(namespaced: idl.NamespacedType) -> type:
    module = importlib.import_module(".".join(namespaced.namespaces))
    return getattr(module, namespaced.name)


def _pad(offset: int, size: int) -> int:
    """The padding before a field of ``size`` bytes at ``offset`` (counted from the end of
    the encapsulation header)."""
    return -offset % size


def _structs(codes: list[str]) -> list[struct.Struct]:
    """Consecutive primitives as one :class:`struct.Struct` per start offset mod 8 (the
    padding CDR puts before each depends on where the run starts)."""
    out = []
    for start in range(8):
        fmt, offset = "<", start
        for code in codes:
            size = struct.calcsize(code)
            fmt += "x" * _pad(offset, size) + code
            offset += _pad(offset, size) + size
        out.append(struct.Struct(fmt))
    return out


def _string(data: bytes, pos: int, where: str) -> tuple[int, str]:
    pos += _pad(pos - 4, 4)
    (length,) = _U32.unpack_from(data, pos)
    pos += 4
    if pos + length > len(data):
        raise ValueError(f"string {where} of length {length} overruns")
    # as Fast CDR and rclpy read it: up to the first NUL, invalid UTF-8 replaced
    text = bytes(data[pos:pos + length]).split(b"\x00", 1)[0].decode("utf-8", "replace")
    return pos + length, text


def _sequence(data: bytes, pos: int, code: str, size: int,
              where: str) -> tuple[int, array.array[Any]]:
    pos += _pad(pos - 4, 4)
    (count,) = _U32.unpack_from(data, pos)
    pos += 4
    if count:
        pos += _pad(pos - 4, size)
    end = pos + count * size
    if end > len(data):
        raise ValueError(f"sequence {where} of {count} elements overruns")
    values = array.array(code)
    values.frombytes(data[pos:end])
    return end, values


def _array(data: bytes, pos: int, dtype: np.dtype, count: int, where: str
           ) -> tuple[int, np.ndarray]:
    pos += _pad(pos - 4, dtype.itemsize)
    end = pos + count * dtype.itemsize
    if end > len(data):
        raise ValueError(f"array {where} overruns")
    return end, np.frombuffer(data, dtype, count, pos).astype(dtype.type)


def _put_string(parts: list[bytes], offset: int, value: str) -> int:
    # a C string, as rclpy writes it: up to the first NUL
    text = value.encode("utf-8").split(b"\x00", 1)[0] + b"\x00"
    pad = _pad(offset, 4)
    parts.append(b"\x00" * pad + _U32.pack(len(text)) + text)
    return offset + pad + 4 + len(text)


def _put_sequence(parts: list[bytes], offset: int, values: Any, code: str, size: int) -> int:
    if not (isinstance(values, array.array) and values.typecode == code):
        values = array.array(code, values)
    body = values.tobytes()
    pad = _pad(offset, 4)
    offset += pad + 4
    inner = _pad(offset, size) if body else 0
    parts.append(b"\x00" * pad + _U32.pack(len(values)) + b"\x00" * inner + body)
    return offset + inner + len(body)


def _put_array(parts: list[bytes], offset: int, values: Any, dtype: np.dtype, count: int,
               where: str) -> int:
    values = np.ascontiguousarray(values, dtype)
    if values.size != count:  # every field after it would be read shifted
        raise ValueError(f"{where}: {values.size} elements, the array has {count}")
    pad = _pad(offset, dtype.itemsize)
    parts.append(b"\x00" * pad + values.tobytes())
    return offset + pad + count * dtype.itemsize


class _Source:
    """The Python source of one type's decoder and encoder, and the objects it names.

    The message's fields are walked depth first; consecutive primitives, across nested
    messages too, become one ``struct`` call, which assigns (or reads) the slots of every
    object they belong to at once."""

    def __init__(self, msg_type: type) -> None:
        self.names: dict[str, Any] = {"_string": _string, "_sequence": _sequence,
                                      "_array": _array, "_put_string": _put_string,
                                      "_put_sequence": _put_sequence, "_put_array": _put_array}
        self.names["_sequence_of"] = array.array
        self.decode = ["def decode(data, pos):"]
        self.encode = ["def encode(m0, parts, offset):"]
        self.new = ["def new():"]
        self._run: list[tuple[str, str]] = []  # (object.slot, code) of the open run
        self._objects = 0
        self._walk(msg_type, "m0", msg_type.__name__, msg_type())
        self._close_run()
        self.decode.append("    return m0, pos")
        self.encode.append("    return offset")
        self.new.append("    return m0")

    def name(self, value: Any) -> str:
        key = f"_k{len(self.names)}"
        self.names[key] = value
        return key

    def _walk(self, msg_type: Any, var: str, where: str, prototype: Any) -> None:
        """Emit ``var``'s fields; ``prototype`` (a default-constructed message) gives
        :meth:`Codec.new` the defaults the message file declares."""
        cls = self.name(msg_type)
        if not msg_type.get_fields_and_field_types():  # its C struct has a dummy byte
            raise TypeError(f"{where}: a message without fields is not handled by the codec")
        checks = self.name(prototype._check_fields)  # as the constructor (ROS_PYTHON_CHECK_FIELDS)
        create = f"    {var} = {cls}.__new__({cls}); {var}._check_fields = {checks}"
        self.decode.append(create)
        self.new.append(create)
        for (name, _), kind in zip(msg_type.get_fields_and_field_types().items(),
                                   msg_type.SLOT_TYPES, strict=True):
            target, field = f"{var}._{name}", f"{where}.{name}"
            default = getattr(prototype, name)
            if isinstance(kind, idl.NamespacedType):
                self._objects += 1
                child = f"m{self._objects}"
                self.encode.append(f"    {child} = {target}")
                self._walk(_message_class(kind), child, field, default)
                self.decode.append(f"    {target} = {child}")
                self.new.append(f"    {target} = {child}")
                continue
            if isinstance(default, array.array):
                self.new.append(f"    {target} = _sequence_of({default.typecode!r}, "
                                f"{self.name(default)})")
            elif isinstance(default, np.ndarray):
                self.new.append(f"    {target} = {self.name(default)}.copy()")
            else:  # a number or a string: immutable
                self.new.append(f"    {target} = {self.name(default)}")
            if isinstance(kind, idl.BasicType) and kind.typename in _CODES:
                self._run.append((target, _CODES[kind.typename]))
            else:
                self._close_run()
                self._variable(kind, target, field)

    def _variable(self, kind: Any, target: str, field: str) -> None:
        where = repr(field)
        if isinstance(kind, idl.UnboundedString):
            self.decode.append(f"    pos, {target} = _string(data, pos, {where})")
            self.encode.append(f"    offset = _put_string(parts, offset, {target})")
            return
        value = getattr(kind, "value_type", None)
        if not (isinstance(kind, (idl.UnboundedSequence, idl.Array))
                and isinstance(value, idl.BasicType) and value.typename in _CODES
                and value.typename != "boolean"):
            raise TypeError(f"{field}: {type(kind).__name__} fields are not handled by the codec")
        code = _CODES[value.typename]
        if isinstance(kind, idl.Array):
            dtype = self.name(np.dtype("<" + code))
            self.decode.append(f"    pos, {target} = _array(data, pos, {dtype}, {kind.size}, "
                               f"{where})")
            self.encode.append(f"    offset = _put_array(parts, offset, {target}, {dtype}, "
                               f"{kind.size}, {where})")
            return
        size = struct.calcsize(code)
        self.decode.append(f"    pos, {target} = _sequence(data, pos, {code!r}, {size}, "
                           f"{where})")
        self.encode.append(f"    offset = _put_sequence(parts, offset, {target}, {code!r}, "
                           f"{size})")

    def _close_run(self) -> None:
        if not self._run:
            return
        structs = self.name(_structs([code for _, code in self._run]))
        targets = ", ".join(target for target, _ in self._run)
        self.decode += [f"    s = {structs}[(pos - 4) & 7]",
                        f"    ({targets},) = s.unpack_from(data, pos)",
                        "    pos += s.size"]
        self.encode += [f"    s = {structs}[offset & 7]",
                        f"    parts.append(s.pack({targets}))",
                        "    offset += s.size"]
        self._run = []


class Codec:
    """CDR of one ROS 2 message type (its Python class, e.g. ``traction_msgs.msg.VehicleState``),
    as a decoder and an encoder generated for the type (see :class:`_Source`).

    Raises:
        TypeError: the type has a field kind the codec does not handle (named).
    """

    def __init__(self, msg_type: type) -> None:
        self.msg_type = msg_type
        source = _Source(msg_type)
        namespace = dict(source.names)
        exec("\n".join(source.decode + source.encode + source.new),  # noqa: S102 (our own)
             namespace)
        self._decode = namespace["decode"]
        self._encode = namespace["encode"]
        self.new: Callable[[], Any] = namespace["new"]
        """A new message with the defaults, as ``msg_type()`` makes it, without running the
        generated constructor and its setters."""

    def decode(self, data: bytes) -> Any:
        """The message in ``data`` (the bytes of a ``raw=True`` subscription).

        Raises:
            WireError: naming the type, when the bytes are not such a message.
        """
        if data[:2] != _HEADER[:2]:
            raise WireError(f"{self.msg_type.__name__}: encapsulation {bytes(data[:4]).hex()} "
                            "is not little-endian CDR (0001)")
        try:
            msg, _ = self._decode(data, 4)
        except (struct.error, ValueError) as exc:  # UnicodeDecodeError is a ValueError
            raise WireError(f"{self.msg_type.__name__}: malformed payload of {len(data)} "
                            f"bytes ({exc})") from None
        return msg

    def encode(self, msg: Any) -> bytes:
        """The CDR bytes of ``msg`` (a message of this type), for ``Publisher.publish``."""
        parts: list[bytes] = [_HEADER]
        self._encode(msg, parts, 0)
        return b"".join(parts)  # no padding after the last field, as rmw_fastrtps writes it


_CODECS: dict[type, Codec] = {}


def codec_for(msg_type: type) -> Codec:
    """The (cached) codec of ``msg_type``."""
    codec = _CODECS.get(msg_type)
    if codec is None:
        codec = _CODECS[msg_type] = Codec(msg_type)
    return codec


def new(msg_type: type) -> Any:
    """A new ``msg_type`` message (equal to ``msg_type()``, built faster)."""
    return codec_for(msg_type).new()


def encoded(msg: Any) -> bytes:
    """``msg``'s CDR bytes, to publish (``Publisher.publish`` takes them as they are)."""
    return codec_for(type(msg)).encode(msg)


def publisher(node: Any, msg_type: type, topic: str, profile: Any) -> Any:
    """``node.create_publisher(msg_type, topic, profile)`` for messages published as their
    bytes (:func:`encoded`), with the type's codec built now rather than at the first
    publish: generating one took 0.9-4.1 ms there, and each node's first message then made
    the first command of a realtime run 9-14 ms late (2-3 missed ticks at 200 Hz)."""
    codec_for(msg_type)
    return node.create_publisher(msg_type, topic, profile)


def decoding(msg_type: type, callback: Callable[[Any], None],
             refuse: Callable[[str], None]) -> Callable[[bytes], None]:
    """A ``raw=True`` subscription's callback: ``callback(message)`` for every message that
    decodes, ``refuse(reason)`` for bytes that do not."""
    decode = codec_for(msg_type).decode

    def on_bytes(data: bytes) -> None:
        try:
            msg = decode(data)
        except WireError as exc:
            refuse(str(exc))
            return
        callback(msg)
    return on_bytes
