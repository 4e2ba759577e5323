"""``traction replay BAG``: publish recorded messages with their timing, and ``/clock``.

As ``ros2 bag play``: messages go out in the order and at the intervals they were received
(divided by ``rate``), as the serialized bytes that were recorded. ``/clock`` is the
recorded one when the bag has it (the plant's simulated time, which the messages' stamps
follow); otherwise it is made from the bag's timestamps, one tick before each new timestamp.
Nodes running with ``use_sim_time`` then process the messages as if live.

Publishers offer the recorded durability (latched maps stay latched) and are reliable, so
best-effort and reliable subscriptions both receive them.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Callable, Iterable

import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock

from traction_control.bags.messages import NS_PER_S, message_class
from traction_control.bags.qos import replay_qos
from traction_control.bags.reader import Bag, BagMessage, open_bag
from traction_control.errors import BagError
from traction_control.nodes import qos, topics
from traction_control.nodes.runtime import spin_for

_SLEEP_SLICE_S = 0.02  # [s] longest sleep between checks (Ctrl-C stays responsive)
# [s] at the end, wait this long for the last reliable messages' acks: longer than two of
# Fast DDS's periodic heartbeats (3 s by default, WriterTimes.heartbeat_period), after which
# a reader whose last acknowledgement went missing acknowledges again (2 s missed it in about
# one replay in five here); the wait ends as soon as every message is acknowledged
FLUSH_TIMEOUT_S = 7.0


class ReplayNode:
    """An rclpy node in its own context that publishes a bag's topics (and ``/clock``).

    Args:
        bag: the open bag (its topics' types and recorded QoS).
        topics_: the topics to publish.
        domain_id: DDS domain (None: ROS_DOMAIN_ID of the environment).
        clock: also publish a generated ``/clock`` (the bag has none selected).
    """

    def __init__(self, bag: Bag, topics_: Iterable[str], *, domain_id: int | None = None,
                 clock: bool = False) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node("bag_replay", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.publishers = {}
        for topic in topics_:
            info = bag.topics[topic]
            self.publishers[topic] = self.node.create_publisher(
                message_class(info.msgtype), topic, replay_qos(info.qos))
        self.clock_publisher = (self.node.create_publisher(Clock, topics.CLOCK, qos.CLOCK)
                                if clock and topics.CLOCK not in self.publishers else None)
        self.published = 0

    def publish(self, message: BagMessage) -> None:
        """Publish one recorded message as its recorded bytes."""
        self.publishers[message.topic].publish(message.data)
        self.published += 1

    def publish_clock(self, stamp_ns: int) -> None:
        """Publish ``/clock`` = ``stamp_ns`` [ns] (generated clock only)."""
        if self.clock_publisher is not None:
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(int(stamp_ns), NS_PER_S)
            self.clock_publisher.publish(msg)

    def subscribe(self, topic: str, msgtype: str, callback: Callable[[bytes], None],
                  profile: QoSProfile) -> None:
        """Take a topic as serialized bytes (the outputs of a re-run part)."""
        self.node.create_subscription(message_class(msgtype), topic, callback, profile,
                                      raw=True)

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds`` of wall time."""
        spin_for(self.executor, seconds, _SLEEP_SLICE_S)

    def flush(self, timeout_s: float = FLUSH_TIMEOUT_S) -> list[str]:
        """Wait until the subscribers have acknowledged every reliable message (the last
        ones would be lost with the publisher otherwise); returns the topics still
        unacknowledged after ``timeout_s`` [s] in all."""
        deadline = time.monotonic() + timeout_s
        pending = []
        for topic, publisher in self.publishers.items():
            left = max(deadline - time.monotonic(), 0.0)
            if not publisher.wait_for_all_acked(Duration(nanoseconds=int(left * NS_PER_S))):
                pending.append(topic)
        return pending

    def close(self) -> None:
        """Leave the domain."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


@dataclasses.dataclass
class ReplayStats:
    """What a replay published.

    Attributes:
        messages: messages published (all loops).
        loops: passes through the bag.
        bag_span_s: bag time covered by one pass [s].
        wall_s: wall time of the replay [s].
        unacknowledged: reliable topics whose last messages no subscriber had acknowledged
            when the replay ended (after waiting ``FLUSH_TIMEOUT_S``).
    """

    messages: int = 0
    loops: int = 0
    bag_span_s: float = 0.0
    wall_s: float = 0.0
    unacknowledged: list[str] = dataclasses.field(default_factory=list)


def select_topics(bag: Bag, wanted: Iterable[str] | None) -> list[str]:
    """The topics to replay: ``wanted`` (each must be in the bag) or all of the bag's.

    Raises:
        BagError: a wanted topic is not in the bag, or the bag has nothing to replay.
    """
    wanted = list(wanted or [])
    missing = [t for t in wanted if t not in bag.topics]
    if missing:
        raise BagError(f"{bag.path}: no topic {missing} in the bag; it has: {bag.found()}")
    selected = wanted or sorted(bag.topics)
    if not any(bag.topics[t].count for t in selected):
        raise BagError(f"{bag.path}: nothing to replay on {selected}")
    return selected


def replay(path: str, *, rate: float = 1.0, topics_: Iterable[str] | None = None,
           start_s: float = 0.0, loop: bool = False, delay_s: float = 1.0,
           progress: Callable[[int, int], None] | None = None) -> ReplayStats:
    """Publish the bag's messages with their recorded timing (divided by ``rate``).

    Args:
        rate: playback speed (2 = twice as fast).
        topics_: topics to publish (None: every topic of the bag).
        start_s: skip the first ``start_s`` of bag time [s].
        loop: start over at the end, until interrupted.
        delay_s: wall time for subscribers to discover the publishers first [s].
        progress: called with (messages published in this pass, messages per pass).

    Raises:
        BagError: bad bag, topics or arguments.
    """
    if not rate > 0.0:
        raise BagError(f"rate={rate}: expected a positive playback rate")
    if start_s < 0.0:
        raise BagError(f"start={start_s} s: expected a non-negative offset")
    with open_bag(path) as bag:
        selected = select_topics(bag, topics_)
        total = sum(bag.topics[t].count for t in selected)
        node = ReplayNode(bag, selected, clock=topics.CLOCK not in selected)
        stats = ReplayStats()
        started = time.monotonic()
        try:
            node.spin_for(delay_s)
            while True:
                _one_pass(bag, selected, node, rate, start_s, stats, total, progress)
                stats.loops += 1
                if not loop or stats.messages == 0:
                    break
            stats.unacknowledged = node.flush()
        finally:
            stats.wall_s = time.monotonic() - started
            node.close()
    return stats


def _one_pass(bag: Bag, selected: list[str], node: ReplayNode, rate: float, start_s: float,
              stats: ReplayStats, total: int,
              progress: Callable[[int, int], None] | None) -> None:
    first_ns: int | None = None
    t0_wall = 0.0
    last_clock = -1
    done = 0
    for message in bag.messages(selected):
        if first_ns is None:
            first_ns = message.timestamp_ns + int(start_s * NS_PER_S)
            t0_wall = time.monotonic()
        if message.timestamp_ns < first_ns:
            continue
        target = t0_wall + (message.timestamp_ns - first_ns) / NS_PER_S / rate
        while (remaining := target - time.monotonic()) > 0:
            time.sleep(min(remaining, _SLEEP_SLICE_S))
        if message.timestamp_ns > last_clock:
            node.publish_clock(message.timestamp_ns)
            last_clock = message.timestamp_ns
        node.publish(message)
        stats.messages += 1
        done += 1
        stats.bag_span_s = (message.timestamp_ns - first_ns) / NS_PER_S
        if progress is not None and done % 100 == 0:
            progress(done, total)
    if progress is not None:
        progress(done, total)
