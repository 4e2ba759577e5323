"""``recorder``: writes the stack's topics into a rosbag2 bag (MCAP), as ``ros2 bag record``.

It subscribes to each wanted topic once a publisher of it is discovered, with the QoS that
matches every publisher (:func:`traction_control.bags.qos.recording_qos`), takes each message
as serialized CDR (``raw=True``) and writes the bytes as they are, stamped with the node's
clock at receipt (sim time under ``use_sim_time``). The bag carries every type's definition
and hash (:mod:`traction_control.bags.typestore`), so other tools decode it.

Chunks of ``chunk_bytes`` are written and flushed as they fill, and at least every
``chunk_period_s`` of wall time: a recorder killed with SIGKILL leaves a bag whose complete
chunks read (``traction report``/``replay`` recover them). On a clean stop (Ctrl-C, SIGTERM)
it writes the summary and metadata.yaml, with what it received per topic and, where messages
carry a ``sequence``, what it missed; it prints the same at the end.
"""

from __future__ import annotations

import functools
import json
import sys
from typing import Any, Sequence

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from traction_control.bags.messages import message_class
from traction_control.bags.parts import graph_topics
from traction_control.bags.qos import offered_qos, recording_qos
from traction_control.bags.sequence import SequenceCounter
from traction_control.bags.typestore import has_sequence
from traction_control.bags.writer import DEFAULT_CHUNK_BYTES, BagWriter
from traction_control.errors import BagError, ConfigError
from traction_control.graph.topology import GRAPH
from traction_control.nodes.diagnostics import OK, WARN, Diagnostics
from traction_control.nodes.params import DIAGNOSTICS_PERIOD, ParameterTable, ParamSpec

RUN_INFO_KEY = "traction.run"          # custom_data: what was run (JSON object)
RECORDER_KEY = "traction.recorder"     # custom_data: what the recorder received (JSON object)
DISCOVERY_PERIOD_S = 0.1               # [s] wall time between looks for new publishers

PARAMETERS = (
    ParamSpec("bag_path", "", "directory of the bag to write (must not exist yet)"),
    ParamSpec("topics", "", "comma-separated topics to record; '' = every topic of the graph "
              "(graph.topology, with /sim/ground_truth, /clock and /diagnostics)"),
    ParamSpec("chunk_bytes", DEFAULT_CHUNK_BYTES, "MCAP chunk size: a chunk is written and "
              "flushed once it holds this much [bytes]", limits=(1024, 1 << 26)),
    ParamSpec("chunk_period_s", 0.5, "wall time after which a chunk is written even if not "
              "full: the most a SIGKILL loses [s]", limits=(0.01, 60.0)),
    ParamSpec("run_info", "", "JSON object describing the run, stored in the bag's "
              "custom_data (traction demo: scenario, configuration, preset, solver, mode)"),
    DIAGNOSTICS_PERIOD,
)


class Recorder(Node):
    """Records topics of the graph into a rosbag2 bag with MCAP storage.

    Subscribes (raw) to every wanted topic as soon as it has a publisher; publishes its
    status on /diagnostics (``received <topic>``, ``missed <topic>``, ``chunks``). The bag
    path must not exist; a malformed ``run_info`` or ``topics`` is refused at start.
    """

    PARAMETERS = PARAMETERS

    def __init__(self) -> None:
        super().__init__("recorder")
        self.params = ParameterTable(self, self.PARAMETERS)
        path = str(self.params["bag_path"])
        if not path:
            raise ConfigError("recorder: parameter bag_path='' : name the bag directory to write")
        wanted = [t.strip() for t in str(self.params["topics"]).split(",") if t.strip()]
        if any(not t.startswith("/") for t in wanted):
            raise ConfigError(f"recorder: topics={self.params['topics']!r}: expected absolute "
                              "topic names separated by commas")
        self.wanted = wanted or sorted(graph_topics())
        self.run_info = _run_info(str(self.params["run_info"]))
        self.writer: BagWriter | None = BagWriter(
            path, chunk_bytes=int(self.params["chunk_bytes"]),
            custom_data={RUN_INFO_KEY: json.dumps(self.run_info, sort_keys=True)})
        self.counter = SequenceCounter()
        self.subscriptions_by_topic: dict[str, Any] = {}
        self.diag = Diagnostics(self, self.params["diagnostics_period_s"], extra=self.report)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(DISCOVERY_PERIOD_S, self.discover, clock=steady)
        self.create_timer(float(self.params["chunk_period_s"]), self.flush, clock=steady)
        self.diag.values.update(ready="true", state="recording", bag=path)
        self.diag.set_status(OK, f"recording into {path}")
        self.discover()

    def discover(self) -> None:
        """Subscribe to every wanted topic that has publishers now."""
        if self.writer is None:
            return
        for topic in list(self.wanted):
            if topic in self.subscriptions_by_topic:
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            msgtype = publishers[0].topic_type
            try:
                msg_class = message_class(msgtype)
                self.writer.add_topic(topic, msgtype, [offered_qos(publishers[0].qos_profile)])
            except BagError as exc:
                self.wanted.remove(topic)
                self.diag.set_status(WARN, f"not recording {topic}: {exc}")
                self.get_logger().warning(f"not recording {topic}: {exc}")
                continue
            self.counter.add_topic(topic, has_sequence(msgtype))
            profile = recording_qos([p.qos_profile for p in publishers])
            self.subscriptions_by_topic[topic] = self.diag.endpoint(self.create_subscription(
                msg_class, topic, functools.partial(self.on_message, topic), profile, raw=True))

    def on_message(self, topic: str, data: bytes) -> None:
        """Write one serialized message, stamped with the node's clock now."""
        if self.writer is None:
            return
        self.writer.write(topic, self.get_clock().now().nanoseconds, data)
        self.counter.add(topic, data)

    def flush(self) -> None:
        """Write the pending chunk (called every ``chunk_period_s``)."""
        if self.writer is not None:
            self.writer.flush()

    def report(self) -> dict[str, str]:
        """Counts for the diagnostics."""
        out = {"chunks": str(self.writer.storage.chunks_closed if self.writer else 0),
               "waiting_for": ",".join(t for t in self.wanted
                                       if t not in self.subscriptions_by_topic)}
        for topic, count in self.counter.topics.items():
            out[f"received {topic}"] = str(count.received)
            if topic in self.counter.sequenced:
                out[f"missed {topic}"] = str(count.missed)
        return out

    def summary(self) -> dict[str, Any]:
        """What was received per topic (and missed, by sequence)."""
        return {"topics": {t: c.summary() for t, c in sorted(self.counter.topics.items())},
                "sequenced": sorted(self.counter.sequenced),
                "missed": self.counter.total_missed(),
                "chunk_bytes": int(self.params["chunk_bytes"])}

    def close_bag(self) -> None:
        """Write the summary and metadata.yaml, and say what was recorded (once)."""
        writer, self.writer = self.writer, None
        if writer is None:
            return
        writer.set_custom_data(RECORDER_KEY, json.dumps(self.summary(), sort_keys=True))
        writer.close()
        lines = self.counter.lines() or ["nothing received"]
        print(f"recorder: wrote {writer.path} ({writer.messages} messages, "
              f"{self.counter.total_missed()} missed by sequence)\n  " + "\n  ".join(lines),
              flush=True)

    def destroy_node(self) -> None:
        """Close the bag, then the node."""
        self.close_bag()
        super().destroy_node()


def _run_info(text: str) -> dict[str, Any]:
    """The ``run_info`` parameter as a JSON object ({} when empty).

    Raises:
        ConfigError: it is not a JSON object.
    """
    if not text:
        return {}
    try:
        info = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"recorder: run_info={text!r}: not JSON ({exc})") from None
    if not isinstance(info, dict):
        raise ConfigError(f"recorder: run_info={text!r}: expected a JSON object")
    return info


def expected_publishers() -> dict[str, int]:
    """Per topic of the graph, the publishers the recorder should be matched with."""
    return {t.name: len(t.publishers) for t in GRAPH if t.publishers}


def unmatched(values: dict[str, str], expected: dict[str, int]) -> list[str]:
    """Topics the recorder's status (``sub <topic>`` values) has not matched yet."""
    return [f"{topic} {values.get(f'sub {topic}', '0')}/{count}"
            for topic, count in expected.items()
            if int(values.get(f"sub {topic}", "0")) < count]


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run traction_control recorder``."""
    from traction_control.nodes.runtime import run_node
    return run_node(Recorder, "recorder", args)


if __name__ == "__main__":
    sys.exit(main())
