"""A node's timeline (parameter ``timeline_dir``): its publishes and subscription callbacks,
timed on the machine's monotonic clock, written at shutdown and read back by the analysis;
off, nothing is wrapped."""

from __future__ import annotations

import time
from pathlib import Path

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from std_msgs.msg import Header

from traction_control.analysis.timeline import read_node_file
from traction_control.graph.domains import DomainLease
from traction_control.nodes import wire
from traction_control.nodes.diagnostics import Diagnostics
from traction_control.nodes.params import COMMON, ParameterTable
from traction_control.nodes.runtime import write_timeline
from traction_control.nodes.timeline import Timeline

TOPIC = "/timeline_probe"


def _node(context: Context, name: str, timeline_dir: str) -> Node:
    node = Node(name, context=context,
                parameter_overrides=[Parameter("timeline_dir", value=timeline_dir)])
    node.params = ParameterTable(node, COMMON)  # as every node of the stack declares it
    node.diag = Diagnostics(node, 1.0)
    return node


def test_a_node_times_its_publishes_and_callbacks_and_writes_them(tmp_path: Path) -> None:
    received: list[int] = []
    with DomainLease() as lease:
        context = Context()
        rclpy.init(context=context, domain_id=lease.domain_id)
        try:
            node = _node(context, "timeline_probe", str(tmp_path / "timeline"))
            publisher = node.diag.endpoint(wire.publisher(node, Header, TOPIC, 10))
            node.diag.subscribe(Header, TOPIC, lambda m: received.append(m.stamp.sec), 10)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            deadline = time.monotonic() + 10.0
            while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            before = time.monotonic_ns()
            for sec in range(1, 6):
                msg = Header()
                msg.stamp.sec = sec
                publisher.publish(wire.encoded(msg))
            while len(received) < 5 and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            after = time.monotonic_ns()
            write_timeline(node)
        finally:
            rclpy.shutdown(context=context)
    assert received == [1, 2, 3, 4, 5]
    events = read_node_file(tmp_path / "timeline" / "timeline_probe.csv")
    publishes = [e for e in events if e.kind == "publish" and e.topic == TOPIC]
    callbacks = [e for e in events if e.kind == "callback" and e.topic == TOPIC]
    assert len(publishes) == len(callbacks) == 5
    for pub, cb in zip(publishes, callbacks, strict=True):
        assert before <= pub.start_ns <= pub.end_ns <= cb.start_ns <= cb.end_ns <= after
        assert pub.cpu_ns > 0 and cb.cpu_ns > 0  # (its bound: see test_graph_timeline.py)
    assert {e.node for e in events} == {"timeline_probe"}
    # each event carries its message's stamp, read from the bytes
    assert [e.stamp_ns for e in publishes] == [e.stamp_ns for e in callbacks] == \
        [sec * 10**9 for sec in range(1, 6)]


def test_off_nothing_is_wrapped(tmp_path: Path) -> None:
    with DomainLease() as lease:
        context = Context()
        rclpy.init(context=context, domain_id=lease.domain_id)
        try:
            node = _node(context, "no_timeline", "")
            publisher = node.diag.endpoint(wire.publisher(node, Header, TOPIC, 10))
            assert node.diag.timeline is None
            assert type(publisher) is Publisher
            write_timeline(node)  # nothing to write
        finally:
            rclpy.shutdown(context=context)
    assert not list(tmp_path.iterdir())


def test_events_past_the_limit_are_counted_not_kept(tmp_path: Path) -> None:
    timeline = Timeline(tmp_path / "n.csv", max_events=3)
    timed = timeline.callback("/t", lambda msg: None)
    for i in range(5):
        timed(i)
    assert (len(timeline), timeline.dropped) == (3, 2)
    events = read_node_file(timeline.write())
    assert [(e.node, e.kind, e.topic) for e in events] == [("n", "callback", "/t")] * 3
