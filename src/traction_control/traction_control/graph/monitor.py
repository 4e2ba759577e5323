"""The orchestrator's own rclpy node: reads ``/diagnostics`` and starts the plant.

It runs in its own rclpy context, on the run's isolated domain, with rclpy's signal handlers
off, so that Ctrl-C raises KeyboardInterrupt in the orchestrator (which then stops the nodes).
"""

from __future__ import annotations

import signal
import threading
import time
from typing import Callable

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.client import Client
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger

from traction_control.graph.processes import GraphError
from traction_control.graph.topology import NODES, expected_matches
from traction_control.nodes import qos, topics
from traction_control.nodes.diagnostics import status_values
from traction_control.nodes.runtime import spin_for

RESEND_S = 2.0  # [s] a start request without an answer is sent again after this long
FRESH_STATUS_WAIT_S = 2.0  # [s] ready: how long to wait for every node's next status at most


class GraphMonitor:
    """Latest diagnostics of every node, readiness, and the plant's start service.

    Args:
        domain_id: the run's ROS_DOMAIN_ID.
        v2x: the run includes the v2x_bridge (its endpoints are awaited too).
        delay: the run's predictor integrates over a delay (it subscribes the preview too).
    """

    def __init__(self, domain_id: int, v2x: bool = False, delay: bool = False) -> None:
        self.matches = expected_matches(v2x, delay)
        self.domain_id = domain_id
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node("traction_graph_monitor", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.status: dict[str, dict[str, str]] = {}
        self.messages: dict[str, str] = {}
        self.received: dict[str, int] = {}  # statuses received per node
        self.node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diagnostics,
                                      qos.DIAGNOSTICS)
        self.start_client = self.node.create_client(Trigger, topics.START_SERVICE)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            self.status[status.name] = status_values(status)
            self.messages[status.name] = status.message
            self.received[status.name] = self.received.get(status.name, 0) + 1

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds`` of wall time.

        A SIGINT or SIGTERM that arrives meanwhile is delivered once the executor has
        returned: raised inside rclpy's conversion of a message to Python, the
        KeyboardInterrupt of Ctrl-C came out as pybind11's RuntimeError ("Unable to convert
        call argument"), and the run ended with a traceback instead of stopping its nodes
        as interrupted (seen once in the suite)."""
        if threading.current_thread() is not threading.main_thread():
            spin_for(self.executor, seconds)
            return
        arrived: list[int] = []
        previous = {sig: signal.signal(sig, lambda signum, _frame: arrived.append(signum))
                    for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            spin_for(self.executor, seconds)
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, signal.SIG_DFL if handler is None else handler)
        if arrived:
            signal.raise_signal(arrived[0])  # to the handler that was in place

    def unready(self) -> list[str]:
        """What is not ready yet: nodes not reporting ready, endpoints not matched."""
        missing = []
        for node, endpoints in self.matches.items():
            values = self.status.get(node)
            if values is None or values.get("ready") != "true":
                state = values.get("state", "starting") if values else "no status"
                missing.append(f"{node} ({state})")
                continue
            for key, count in endpoints.items():
                if int(values.get(key, "0")) < count:
                    missing.append(f"{node} {key} {values.get(key, '0')}/{count}")
        return missing

    def foreign(self) -> list[str]:
        """Subscriptions matched to more publishers than the run has: the nodes hear a
        publisher of another ROS 2 graph on this domain."""
        extra = []
        for node, endpoints in self.matches.items():
            values = self.status.get(node, {})
            for key, count in endpoints.items():
                if key.startswith("sub ") and int(values.get(key, "0")) > count:
                    extra.append(f"{node} {key} {values[key]}/{count}")
        return extra

    def wait_ready(self, timeout_s: float, alive: Callable[[], None],
                   settle_s: float = 0.3) -> None:
        """Wait until every node is ready and every endpoint matched.

        Args:
            alive: raises if a node died (called while waiting).
            settle_s: extra wait once everything is matched [s].

        Raises:
            GraphError: not ready within ``timeout_s``, naming what is missing; or another
                graph publishes on the run's topics on its domain (see :meth:`foreign`).
        """
        deadline = time.monotonic() + timeout_s
        while self.unready():
            alive()
            if time.monotonic() > deadline:
                raise GraphError(f"graph not ready after {timeout_s:.0f} s: "
                                 + "; ".join(self.unready()))
            self.spin_for(0.1)
        # settle, and hear every node once more: a status sent before its last match
        # would hide a foreign publisher (statuses come every diagnostics_period_s)
        reported = dict(self.received)
        self.spin_for(settle_s)
        deadline = time.monotonic() + FRESH_STATUS_WAIT_S
        while time.monotonic() < deadline and any(
                self.received.get(n, 0) <= reported.get(n, 0) for n in self.matches):
            self.spin_for(0.05)
        foreign = self.foreign()
        if foreign:
            raise GraphError(f"another ROS 2 graph publishes on DDS domain {self.domain_id}: "
                             f"{'; '.join(foreign)} (node, its subscription, publishers "
                             "matched/the run's); its messages would mix with the run's")

    def start_plant(self, timeout_s: float = 10.0) -> None:
        """Call ``/plant_simulator/start``; the request is sent again every
        :data:`RESEND_S` without an answer (Fast DDS can drop a service's first response
        when the reply path to a new client is not matched yet: "failed to send response
        (timeout)" in the server's log). A plant that answers a repeated request with
        ``already ...`` was started by an earlier one.

        Raises:
            GraphError: the service is not there, does not answer or refuses.
        """
        result, sends = self._request(self.start_client, topics.START_SERVICE, timeout_s,
                                      resend_s=RESEND_S)
        if result.success or (sends > 1 and result.message.startswith("already")):
            return
        raise GraphError(f"plant refused to start: {result.message}")

    def trigger(self, service: str, timeout_s: float = 10.0) -> str:
        """Call a std_srvs/Trigger service once (it need not be idempotent); returns its
        message.

        Raises:
            GraphError: the service is not there, does not answer or refuses.
        """
        client = self.node.create_client(Trigger, service)
        try:
            result, _ = self._request(client, service, timeout_s)
        finally:
            self.node.destroy_client(client)
        if not result.success:
            raise GraphError(f"{service} refused: {result.message}")
        return str(result.message)

    def _request(self, client: Client, service: str, timeout_s: float,
                 resend_s: float | None = None) -> tuple[Trigger.Response, int]:
        """Send a Trigger request (again every ``resend_s`` without an answer); returns the
        first answer and how many requests were sent."""
        if not client.wait_for_service(timeout_sec=timeout_s):
            raise GraphError(f"service {service} not available")
        deadline = time.monotonic() + timeout_s
        futures = [client.call_async(Trigger.Request())]
        sent_at = time.monotonic()
        while True:
            answered = next((f for f in futures if f.done() and f.result() is not None), None)
            if answered is not None:
                return answered.result(), len(futures)
            now = time.monotonic()
            if now > deadline:
                raise GraphError(f"service {service} did not answer")
            if resend_s is not None and now - sent_at > resend_s:
                futures.append(client.call_async(Trigger.Request()))
                sent_at = now
            self.executor.spin_once(timeout_sec=0.05)

    def plant(self) -> dict[str, str]:
        """The plant simulator's latest values."""
        return self.status.get("plant_simulator", {})

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


__all__ = ["GraphMonitor", "NODES"]
