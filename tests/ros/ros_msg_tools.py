"""Message <-> plain data helpers for the ROS tests (used in-process and by dds_peer.py).

``to_data`` turns a rosidl message into dicts, lists and scalars; ``from_data`` builds a
message from such data; ``sample_data`` makes distinctive values for every field of a type
(full-width integers, non-ASCII strings, non-trivial floats), so a lost or swapped field shows.
"""

from __future__ import annotations

import importlib
from typing import Any

_SCALARS = {
    "double": lambda i: 1000.0 * i + 0.1 + 1.0 / 3.0,
    "float": lambda i: 0.5 * i + 0.25,
    "uint64": lambda i: 2**64 - 1 - i,
    "int64": lambda i: -(2**63) + i,
    "uint32": lambda i: 2**32 - 1 - i,
    "int32": lambda i: -(2**31) + i,
    "uint16": lambda i: 2**16 - 1 - i,
    "uint8": lambda i: 200 + i % 50,
    "boolean": lambda i: i % 2 == 0,
    "string": lambda i: f"road-{i}/µ=0.3 ä",
}


def message_class(type_name: str) -> type:
    """Return the class for ``pkg/Name`` (e.g. ``traction_msgs/TorqueCommand``)."""
    package, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


def to_data(msg: Any) -> Any:
    """Return a message as nested dicts and lists (arrays become lists)."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {name: to_data(getattr(msg, name)) for name in msg.get_fields_and_field_types()}
    if isinstance(msg, (list, tuple)) or type(msg).__name__ == "array":
        return [to_data(item) for item in msg]
    return msg


def from_data(cls: type, data: dict[str, Any]) -> Any:
    """Build a ``cls`` message from nested data as made by :func:`to_data`."""
    msg = cls()
    types = cls.get_fields_and_field_types()
    for name, value in data.items():
        field_type = types[name]
        if field_type.startswith("sequence<") and "/" in field_type:
            item_cls = message_class(field_type[len("sequence<"):-1])
            value = [from_data(item_cls, item) for item in value]
        elif "/" in field_type:
            value = from_data(message_class(field_type), value)
        setattr(msg, name, value)
    return msg


def sample_data(cls: type, seed: int = 1) -> dict[str, Any]:
    """Return distinctive values for every field of ``cls`` (recursively)."""
    data: dict[str, Any] = {}
    for index, (name, field_type) in enumerate(cls.get_fields_and_field_types().items()):
        i = seed * 100 + index
        if field_type == "builtin_interfaces/Time":
            data[name] = {"sec": 1_700_000_000 + i, "nanosec": 999_999_000 + i % 999}
        elif field_type.startswith("sequence<") and "/" in field_type:
            item_cls = message_class(field_type[len("sequence<"):-1])
            data[name] = [sample_data(item_cls, seed=i + k) for k in range(3)]
        elif field_type.startswith("sequence<"):
            scalar = _SCALARS[field_type[len("sequence<"):-1]]
            data[name] = [scalar(i + k) for k in range(11)]  # N+1 points for N=10
        elif "/" in field_type:
            data[name] = sample_data(message_class(field_type), seed=i)
        else:
            data[name] = _SCALARS[field_type](i)
    return data
