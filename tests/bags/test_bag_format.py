"""The recorded bag is standard rosbag2 (MCAP, version 9): rosbags and mcap open and decode it
from its own message definitions, and it holds one message per control step per topic."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from traction_control.bags.typestore import definition
from traction_control.graph.topology import GRAPH
from traction_control.nodes import topics
from traction_control.nodes.ground_truth import FIELDS
from traction_control.nodes.recorder import RECORDER_KEY, RUN_INFO_KEY

STEP_TOPICS = [t.name for t in GRAPH if t.rate == "step"]


def test_metadata_is_rosbag2_version_9_with_mcap_storage(recorded_run) -> None:
    info = yaml.safe_load((recorded_run.bag / "metadata.yaml").read_text())
    info = info["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["bag.mcap"]
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in info["topics_with_message_count"]}
    assert info["message_count"] == sum(counts.values())
    for topic in STEP_TOPICS:
        assert counts[topic] == recorded_run.steps, topic
    assert counts[topics.FRICTION_MAP] == 1  # latched, published once
    run = json.loads(info["custom_data"][RUN_INFO_KEY])
    assert run == {"scenario": "step-mu", "configuration": "preview", "mode": "lockstep",
                   "preset": "simulation", "solver": "fast", "step_s": 0.005, "overrides": {}}
    recorder = json.loads(info["custom_data"][RECORDER_KEY])
    assert recorder["missed"] == 0
    for topic in STEP_TOPICS:
        count = recorder["topics"][topic]
        assert count["received"] == recorded_run.steps
        if topic in recorder["sequenced"]:
            assert (count["first"], count["last"], count["missed"]) == (1, recorded_run.steps, 0)
    assert topics.IMU not in recorder["sequenced"] and topics.CLOCK not in recorder["sequenced"]


def test_rosbags_decodes_every_message_from_the_bags_own_definitions(recorded_run) -> None:
    counts: Counter[str] = Counter()
    with AnyReader([recorded_run.bag]) as reader:
        assert {c.topic for c in reader.connections} >= set(STEP_TOPICS)
        for connection, _, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] += 1
            if connection.topic == topics.GROUND_TRUTH and counts[connection.topic] == 1:
                assert [name for name, _ in FIELDS] == [
                    f for f in msg.__dataclass_fields__ if not f.startswith("__")][2:]
                assert msg.time == 0.0 and msg.mu_fl == 1.0 and msg.speed == 0.0
    assert all(counts[t] == recorded_run.steps for t in STEP_TOPICS)


def test_mcap_reads_it_with_summary_and_decodes_every_schema(recorded_run) -> None:
    with open(recorded_run.bag / "bag.mcap", "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == sum(
            1 for _ in make_reader(open(recorded_run.bag / "bag.mcap", "rb")).iter_messages())
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert len(summary.chunk_indexes) > 10  # small chunks (64 KiB), not one big one
        assert max(c.uncompressed_size for c in summary.chunk_indexes) < 2 * 65536
        seen: Counter[str] = Counter()
        last_torque = None
        for _, channel, _, decoded in reader.iter_decoded_messages():
            seen[channel.topic] += 1
            if channel.topic == topics.TORQUE_COMMAND:
                assert 0.0 <= decoded.torque_mod <= decoded.torque_driver + 1e-9
                last_torque = decoded
            if channel.topic == topics.DIAGNOSTICS:
                assert decoded.status[0].name  # nested diagnostic_msgs types decode
    assert all(seen[t] == recorded_run.steps for t in STEP_TOPICS)
    assert last_torque.sequence == recorded_run.steps


@pytest.mark.parametrize("msgtype", sorted({t.type for t in GRAPH}))
def test_definitions_and_hashes_are_those_rosidl_generated(msgtype: str) -> None:
    """The type hash in the bag equals the installed package's (ROS tools check it)."""
    import sys
    package, _, name = msgtype.partition("/msg/")
    generated = json.loads((Path(sys.prefix) / "share" / package / "msg" / f"{name}.json")
                           .read_text())
    expected = next(h["hash_string"] for h in generated["type_hashes"]
                    if h["type_name"] == msgtype)
    text, rihs01 = definition(msgtype)
    assert rihs01 == expected
    if msgtype.startswith("traction_msgs/") and msgtype != "traction_msgs/msg/FrictionSegment":
        assert "MSG: std_msgs/Header" in text and "MSG: builtin_interfaces/Time" in text
