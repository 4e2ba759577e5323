"""One side of the DDS exchange test: publish one message type, report the other.

Run by test_ros_dds.py as a separate process with the venv's Python::

    python dds_peer.py --name a --publish traction_msgs/TorqueCommand /test/cmd DATA_JSON \
        --expect traction_msgs/WheelSpeeds /test/wheels

It publishes a message built from DATA_JSON every 50 ms on the first topic and, when the first
message arrives on the second, prints one line ``RECEIVED <json of its fields>``. It goes on
publishing (the other side may not have its message yet) until it is interrupted, or
exits with status 3 after --timeout seconds without a message.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_msg_tools import from_data, message_class, to_data


class Peer(Node):
    """Publishes ``message`` on ``pub_topic``; prints the first message on ``sub_topic``."""

    def __init__(self, name: str, *, pub_type: type, pub_topic: str, message: object,
                 sub_type: type, sub_topic: str) -> None:
        super().__init__(f"dds_peer_{name}")
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.message = message
        self.received = False
        self.publisher = self.create_publisher(pub_type, pub_topic, qos)
        self.subscription = self.create_subscription(sub_type, sub_topic, self.on_message, qos)
        self.timer = self.create_timer(0.05, self.on_timer)

    def on_timer(self) -> None:
        self.publisher.publish(self.message)

    def on_message(self, msg: object) -> None:
        if not self.received:
            self.received = True
            print("RECEIVED " + json.dumps(to_data(msg)), flush=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--name", required=True)
    parser.add_argument("--publish", nargs=3, metavar=("TYPE", "TOPIC", "DATA_JSON"), required=True)
    parser.add_argument("--expect", nargs=2, metavar=("TYPE", "TOPIC"), required=True)
    parser.add_argument("--timeout", type=float, default=30.0)
    args = parser.parse_args()
    pub_type = message_class(args.publish[0])
    rclpy.init()
    node = Peer(args.name, pub_type=pub_type, pub_topic=args.publish[1],
                message=from_data(pub_type, json.loads(args.publish[2])),
                sub_type=message_class(args.expect[0]), sub_topic=args.expect[1])
    deadline = time.monotonic() + args.timeout
    try:
        while rclpy.ok() and (node.received or time.monotonic() < deadline):
            rclpy.spin_once(node, timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        received = node.received
        node.destroy_node()
        rclpy.try_shutdown()
    return 0 if received else 3


if __name__ == "__main__":
    sys.exit(main())
