"""Recorded messages as rclpy objects, and the control step each belongs to.

Messages are decoded with rclpy's own deserializer into the generated classes, the very
objects the nodes receive, so what is computed from a bag (trace, metrics, comparisons) goes
through the nodes' conversions (:mod:`traction_control.nodes.convert`) unchanged.
"""

from __future__ import annotations

import importlib
from typing import Any

from rclpy.serialization import deserialize_message

from traction_control.errors import BagError

NS_PER_S = 1_000_000_000


def message_class(msgtype: str) -> type:
    """The generated Python class of ``pkg/msg/Name``.

    Raises:
        BagError: the package or the type is not installed.
    """
    package, _, name = msgtype.partition("/msg/")
    try:
        return getattr(importlib.import_module(f"{package}.msg"), name)
    except (ImportError, AttributeError, ValueError):
        raise BagError(f"message type {msgtype!r}: no Python class installed (package "
                       f"{package!r})") from None


def decode(data: bytes, msgtype: str) -> Any:
    """Deserialize CDR bytes of ``msgtype``.

    Raises:
        BagError: the bytes do not hold a ``msgtype``.
    """
    try:
        return deserialize_message(data, message_class(msgtype))
    except (RuntimeError, TypeError, ValueError) as exc:
        raise BagError(f"a {msgtype} message ({len(data)} bytes) does not decode: {exc}") \
            from None


def _ns(t: Any) -> int:
    return int(t.sec) * NS_PER_S + int(t.nanosec)


def step_stamp_ns(msg: Any) -> int | None:
    """The sample instant a message belongs to [ns]: ``source_stamp`` (what it was computed
    from), else ``header.stamp``, else the ``clock`` of a rosgraph_msgs/Clock; None if none."""
    for attribute in ("source_stamp", "header", "clock"):
        value = getattr(msg, attribute, None)
        if value is None:
            continue
        stamp = value.stamp if attribute == "header" else value
        return _ns(stamp)
    return None
