"""Helpers the nodes share: their clock reading (``nodes.diagnostics.now_ns``) against
rclpy's, and publishers whose codec is built up front (``nodes.wire.publisher``)."""

from __future__ import annotations

import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Time

from traction_msgs.msg import PredictedState

from traction_control.nodes import wire
from traction_control.nodes.diagnostics import InputWatch, now_ns


def test_now_ns_reads_the_node_clock_as_rclpy_does() -> None:
    """Under ``use_sim_time`` the time /clock set (here set as rclpy's time source sets it);
    on the wall clock, between two readings of rclpy's."""
    context = Context()
    rclpy.init(context=context)
    try:
        sim = Node("sim_clock", context=context,
                   parameter_overrides=[Parameter("use_sim_time", value=True)])
        sim.get_clock().set_ros_time_override(Time(nanoseconds=12_345_678_901))
        assert now_ns(sim) == sim.get_clock().now().nanoseconds == 12_345_678_901
        watch = InputWatch(sim, {"state": 0.05})
        watch.received("state")
        sim.get_clock().set_ros_time_override(Time(nanoseconds=12_445_678_901))
        assert watch.age_s("state") == 0.1
        assert watch.stale() == ["state"]
        wall = Node("wall_clock", context=context)
        before = wall.get_clock().now().nanoseconds
        reading = now_ns(wall)
        assert before <= reading <= wall.get_clock().now().nanoseconds
        assert reading > 1_600_000_000 * 10**9  # the wall clock, not sim time
    finally:
        rclpy.shutdown(context=context)


def test_a_wire_publisher_has_its_codec_before_the_first_publish() -> None:
    """Built at the first publish, a codec cost 0.9-4.1 ms there (the first command of a
    realtime run came 9-14 ms late); ``wire.publisher`` builds it with the publisher."""
    wire._CODECS.pop(PredictedState, None)
    context = Context()
    rclpy.init(context=context)
    try:
        node = Node("wire_publisher", context=context)
        publisher = wire.publisher(node, PredictedState, "/predicted_state_probe", 1)
        assert PredictedState in wire._CODECS
        assert publisher.topic_name == "/predicted_state_probe"
        assert publisher.msg_type is PredictedState
    finally:
        rclpy.shutdown(context=context)
