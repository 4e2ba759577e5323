"""A test-side rclpy participant on a graph's domain: records every topic, injects messages.

It runs in its own rclpy context, spun by a background thread, so a test can keep waiting on
the graph session in its main thread.
"""

from __future__ import annotations

import importlib
import threading
import time
from collections import defaultdict
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from traction_control.graph.topology import GRAPH
from traction_control.nodes import qos

INJECTED = "injected"  # header.frame_id of every message the probe publishes


def message_class(type_name: str) -> type:
    """``pkg/msg/Name`` -> the generated Python class."""
    package, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


class GraphProbe:
    """Subscribes to every topic of the graph (or ``topics``) and keeps what arrives.

    Attributes:
        received: topic -> list of (monotonic receipt time [s], message).
    """

    def __init__(self, domain_id: int, topics: tuple[str, ...] | None = None) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node("graph_probe", context=self.context)
        self.received: dict[str, list[tuple[float, Any]]] = defaultdict(list)
        self._lock = threading.Lock()
        self._publishers: dict[str, Any] = {}
        best_effort = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT)
        for topic in GRAPH:
            if topics is not None and topic.name not in topics:
                continue
            profile = qos.LATCHED if topic.rate in ("latched", "external") else best_effort
            self.node.create_subscription(message_class(topic.type), topic.name,
                                          lambda msg, t=topic.name: self._on(t, msg), profile)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _on(self, topic: str, msg: Any) -> None:
        with self._lock:
            self.received[topic].append((time.monotonic(), msg))

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def messages(self, topic: str) -> list[Any]:
        """Messages received on ``topic`` so far (not those the probe injected itself)."""
        with self._lock:
            return [m for _, m in self.received[topic]
                    if getattr(getattr(m, "header", None), "frame_id", "") != INJECTED]

    def rate_hz(self, topic: str, start: float, end: float) -> float:
        """Messages per second received on ``topic`` between two monotonic times."""
        with self._lock:
            n = sum(start <= t < end for t, _ in self.received[topic])
        return n / (end - start)

    def publisher(self, topic: str, msg_type: type, profile: QoSProfile) -> Any:
        """A publisher of the probe (made once per topic)."""
        if topic not in self._publishers:
            self._publishers[topic] = self.node.create_publisher(msg_type, topic, profile)
        return self._publishers[topic]

    def close(self) -> None:
        """Stop spinning and leave the domain."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()
