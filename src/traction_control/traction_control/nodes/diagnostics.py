"""What every node reports on ``/diagnostics``: rates, counters, stale inputs, mode, timings.

One :class:`Diagnostics` per node publishes a ``diagnostic_msgs/DiagnosticArray`` with one
status named after the node, on a wall-clock (steady) timer, so it reports while sim time
stands still too (before the plant starts, or while it waits in lockstep), and at once when
the level changes. Its key/values:

* ``ready``: the node has built its core objects; ``state``: what it is doing;
* ``rate <topic>``: messages per wall second received (or published) since the last status;
* ``pub <topic>`` / ``sub <topic>``: matched subscriptions / publishers of each endpoint
  (the graph orchestrator waits on these before it starts the plant);
* counters (``rejected <topic>``, ``solver_failures`` ...) and free-form values
  (``mode``, ``solve_ms_p50`` ...);
* ``stale``: inputs not received for longer than their timeout (the level is then at least
  WARN), ``waiting``: inputs never received yet.

With the node's parameter ``timeline_dir`` set it also keeps the node's
:class:`~.timeline.Timeline`: its subscriptions' callbacks, its timers' (made with
:meth:`Diagnostics.timer`) and its endpoints' publishes.
"""

from __future__ import annotations

import time
from collections import Counter
from typing import Any, Callable, overload

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription
from rclpy.timer import Timer

from traction_control.nodes import qos, topics, wire
from traction_control.nodes.timeline import TimedPublisher, node_timeline

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
HARDWARE_ID = "traction_control"
_MIN_EVENT_INTERVAL_S = 0.05  # [s] status published at most this often on events


def now_ns(node: Node) -> int:
    """The node's clock now [ns] (sim time under ``use_sim_time``): what rclpy's
    ``Clock.now().nanoseconds`` reads, from the clock's handle without building a ``Time``
    (0.85 against 2.4 us a call in a loop here; the nodes read it on every input)."""
    handle = node.get_clock().handle
    with handle:
        return handle.get_now().nanoseconds


class InputWatch:
    """Receipt times of a node's inputs on the node's clock, and which of them are stale.

    Args:
        node: its clock is used (sim time under ``use_sim_time``).
        timeouts_s: input name -> time after which it is stale [s].
    """

    def __init__(self, node: Node, timeouts_s: dict[str, float]) -> None:
        self._node = node
        self.timeouts_s = dict(timeouts_s)
        self._last_ns: dict[str, int] = {}

    def received(self, name: str) -> None:
        """Note that ``name`` arrived now."""
        self._last_ns[name] = now_ns(self._node)

    def age_s(self, name: str) -> float:
        """Time since ``name`` last arrived [s] (inf when never)."""
        last = self._last_ns.get(name)
        if last is None:
            return float("inf")
        return (now_ns(self._node) - last) * 1e-9

    def stale(self) -> list[str]:
        """Inputs received before but not within their timeout."""
        return [n for n, t in self.timeouts_s.items() if n in self._last_ns and self.age_s(n) > t]

    def waiting(self) -> list[str]:
        """Inputs never received."""
        return [n for n in self.timeouts_s if n not in self._last_ns]


class Diagnostics:
    """The node's ``/diagnostics`` status.

    Args:
        node: the node reporting.
        period_s: status period, wall clock [s].
        extra: called at each status for more key/values (timings, mode ...).
    """

    def __init__(self, node: Node, period_s: float,
                 extra: Callable[[], dict[str, str]] | None = None) -> None:
        self.node = node
        self.extra = extra
        self.counters: Counter[str] = Counter()
        self.values: dict[str, str] = {"ready": "false", "state": "starting"}
        self.level = OK
        self.message = "starting"
        self.watch: InputWatch | None = None
        self.timeline = node_timeline(
            node.get_name(), str(getattr(node, "params", {}).get("timeline_dir", "")))
        self._endpoints: list[tuple[str, Publisher | Subscription]] = []
        self._rates: Counter[str] = Counter()
        self._rate_since = time.monotonic()
        self._last_publish = 0.0
        self._publisher = node.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                                qos.DIAGNOSTICS)
        self._timer = self.timer(period_s, "diagnostics", self.publish,
                                 Clock(clock_type=ClockType.STEADY_TIME))

    @overload
    def endpoint(self, entity: Publisher) -> Publisher | TimedPublisher: ...

    @overload
    def endpoint(self, entity: Subscription) -> Subscription: ...

    def endpoint(self, entity: Publisher | Subscription
                 ) -> Publisher | Subscription | TimedPublisher:
        """Report ``entity``'s matched count; returns it (wrap create_publisher/subscription),
        a publisher on the timeline when there is one."""
        kind = "pub" if isinstance(entity, Publisher) else "sub"
        self._endpoints.append((f"{kind} {entity.topic_name}", entity))
        if self.timeline is not None and isinstance(entity, Publisher):
            return self.timeline.publisher(entity)
        return entity

    def timer(self, period_s: float, name: str, callback: Callable[[], None],
              clock: Clock | None = None, autostart: bool = True) -> Timer:
        """``node.create_timer(period_s, callback, clock=clock, autostart=autostart)``, the
        callback on the timeline as the timer ``name`` when there is one."""
        if self.timeline is not None:
            callback = self.timeline.timer(name, callback)
        return self.node.create_timer(period_s, callback, clock=clock, autostart=autostart)

    def subscribe(self, msg_type: type, topic: str, callback: Callable[[Any], None],
                  profile: QoSProfile) -> Subscription:
        """A reported subscription that decodes its messages from their bytes
        (:mod:`.wire`: the same message object, built without rclpy's per-field
        conversion); bytes that are not a ``msg_type`` are refused and counted."""
        on_bytes = wire.decoding(msg_type, callback, lambda why: self.reject(topic, why))
        if self.timeline is not None:
            on_bytes = self.timeline.callback(topic, on_bytes)
        return self.endpoint(self.node.create_subscription(msg_type, topic, on_bytes, profile,
                                                           raw=True))

    def tick(self, topic: str) -> None:
        """Count one message on ``topic`` for its rate."""
        self._rates[topic] += 1

    def count(self, name: str, n: int = 1) -> None:
        """Add ``n`` to the counter ``name``."""
        self.counters[name] += n

    def reject(self, topic: str, why: str) -> None:
        """Count a refused input message and log the reason (throttled)."""
        self.counters[f"rejected {topic}"] += 1
        self.node.get_logger().warning(f"rejected a message on {topic}: {why}",
                                       throttle_duration_sec=1.0)

    def accept(self, topic: str, finite: bool, watched: str) -> bool:
        """One input message on ``topic``: counted; refused (and counted) when not
        ``finite``, else the input ``watched`` is marked received. Returns whether to use it."""
        return self.accept_unless(topic, "" if finite else "non-finite value", watched)

    def accept_unless(self, topic: str, problem: str, watched: str) -> bool:
        """As :meth:`accept`, refused when ``problem`` (why the message cannot be used) is
        not empty."""
        self.tick(topic)
        if problem:
            self.reject(topic, problem)
            return False
        if self.watch is not None:
            self.watch.received(watched)
        return True

    def set_status(self, level: int, message: str) -> None:
        """Set level and message; a level change is published at once."""
        changed = level != self.level
        self.level, self.message = level, message
        if changed:
            self.publish()

    def publish(self) -> None:
        """Publish the status now (rate limited on events)."""
        now = time.monotonic()
        if now - self._last_publish < _MIN_EVENT_INTERVAL_S:
            return
        elapsed = max(now - self._rate_since, 1e-9)
        level, message = self.level, self.message
        values = dict(self.values)
        if self.watch is not None:
            stale = self.watch.stale()
            values["stale"] = ",".join(stale)
            values["waiting"] = ",".join(self.watch.waiting())
            if stale and level == OK:
                level, message = WARN, "stale inputs: " + ",".join(stale)
        status = DiagnosticStatus(level=level, name=self.node.get_name(), message=message,
                                  hardware_id=HARDWARE_ID)
        for topic, n in self._rates.items():
            values[f"rate {topic}"] = f"{n / elapsed:.3f}"
        for key, entity in self._endpoints:
            count = (entity.get_subscription_count() if isinstance(entity, Publisher)
                     else entity.get_publisher_count())
            values[key] = str(count)
        for name, n in self.counters.items():
            values[name] = str(n)
        if self.extra is not None:
            values.update(self.extra())
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.node.get_clock().now().to_msg()
        self._publisher.publish(array)
        self._rates.clear()
        self._rate_since = now
        self._last_publish = now


def status_values(status: DiagnosticStatus) -> dict[str, str]:
    """A status's key/values as a dictionary."""
    return {kv.key: kv.value for kv in status.values}
