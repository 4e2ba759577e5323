"""Bad input: missing, foreign or malformed bags are refused with what was found (exit 2);
sequence counting finds the gaps."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from traction_msgs.msg import TorqueCommand, WheelSpeeds

from traction_control.bags.reader import MCAP_MAGIC
from traction_control.bags.sequence import SequenceCounter, sequence_of
from traction_control.bags.writer import BagWriter


def _traction(venv_bin: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(venv_bin / "traction"), *args], capture_output=True, text=True,
                          timeout=120)


def _refused(done: subprocess.CompletedProcess[str], *fragments: str) -> None:
    assert done.returncode == 2, (done.returncode, done.stdout, done.stderr)
    assert "Traceback" not in done.stderr
    for fragment in fragments:
        assert fragment in done.stderr, (fragment, done.stderr)


def _chatter_bag(path: Path, storage: StoragePlugin) -> Path:
    """A bag from someone else's graph: three std_msgs/String on /chatter."""
    store = get_typestore(Stores.ROS2_JAZZY)
    string = store.types["std_msgs/msg/String"]
    with Writer(path, version=9, storage_plugin=storage) as writer:
        connection = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=store)
        for i in range(3):
            writer.write(connection, i * 1000, store.serialize_cdr(string(data=f"hi {i}"),
                                                                   "std_msgs/msg/String"))
    return path


def test_missing_and_non_bags_are_refused_with_what_was_found(venv_bin: Path,
                                                               tmp_path: Path) -> None:
    _refused(_traction(venv_bin, "report", str(tmp_path / "nope"), "--out", str(tmp_path / "o")),
             "no such bag")
    text = tmp_path / "notes.mcap"
    text.write_text("not a bag at all\n")
    _refused(_traction(venv_bin, "report", str(text), "--out", str(tmp_path / "o")),
             "not an MCAP file", "b'not a ba'")
    folder = tmp_path / "folder"
    folder.mkdir()
    (folder / "a.txt").write_text("x")
    _refused(_traction(venv_bin, "replay", str(folder)),
             "not a rosbag2 bag: no metadata.yaml and no .mcap file", "['a.txt']")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(MCAP_MAGIC)
    _refused(_traction(venv_bin, "report", str(empty), "--out", str(tmp_path / "o")),
             "/sim/ground_truth (traction_msgs/msg/GroundTruth) is missing", "no topics")


def test_unknown_storage_is_refused_naming_it(recorded_run, venv_bin: Path,
                                              tmp_path: Path) -> None:
    bag = tmp_path / "odd"
    bag.mkdir()
    metadata = (recorded_run.bag / "metadata.yaml").read_text()
    (bag / "metadata.yaml").write_text(metadata.replace("storage_identifier: mcap",
                                                        "storage_identifier: bagfs"))
    _refused(_traction(venv_bin, "report", str(bag), "--out", str(tmp_path / "o")),
             "storage 'bagfs' is not readable here", "['mcap', 'sqlite3']")


@pytest.mark.parametrize("storage", [StoragePlugin.SQLITE3, StoragePlugin.MCAP],
                         ids=["sqlite3", "mcap"])
def test_a_bag_of_other_message_types_is_read_and_refused_for_what_it_lacks(
        venv_bin: Path, tmp_path: Path, storage: StoragePlugin) -> None:
    bag = _chatter_bag(tmp_path / "chatter", storage)
    _refused(_traction(venv_bin, "report", str(bag), "--out", str(tmp_path / "o")),
             "/sim/ground_truth (traction_msgs/msg/GroundTruth) is missing",
             "The bag has: /chatter (std_msgs/msg/String, 3)")
    _refused(_traction(venv_bin, "replay", str(bag), "--inputs-for", "controller", "--out",
                       str(tmp_path / "c"), "--configuration", "nmpc", "--scenario", "step-mu"),
             "/traction/predicted_state (traction_msgs/msg/PredictedState) is missing", "/chatter")
    _refused(_traction(venv_bin, "replay", str(bag), "--topics", "/nope"),
             "no topic ['/nope'] in the bag", "/chatter")


def test_a_topic_of_the_wrong_type_is_named(venv_bin: Path, tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / "wrong")
    writer.add_topic("/sim/ground_truth", "traction_msgs/msg/WheelSpeeds")
    writer.write("/sim/ground_truth", 0, serialize_message(WheelSpeeds()))
    writer.close()
    _refused(_traction(venv_bin, "report", str(tmp_path / "wrong"), "--out", str(tmp_path / "o")),
             "/sim/ground_truth is traction_msgs/msg/WheelSpeeds, expected "
             "traction_msgs/msg/GroundTruth")


def test_recording_into_an_existing_bag_and_bad_arguments_are_refused(
        recorded_run, venv_bin: Path, tmp_path: Path) -> None:
    _refused(_traction(venv_bin, "record", "--out", str(recorded_run.bag), "--duration", "1"),
             "exists already")
    _refused(_traction(venv_bin, "record", "--out", str(tmp_path / "b"), "--info", "oops"),
             "--info 'oops': expected KEY=VALUE")
    _refused(_traction(venv_bin, "replay", str(recorded_run.bag), "--inputs-for", "controller"),
             "give --out DIR")
    assert not (tmp_path / "b").exists()
    shutil.rmtree(tmp_path)


def test_sequence_is_read_from_cdr_and_gaps_are_counted() -> None:
    counter = SequenceCounter()
    counter.add_topic("/powertrain/torque_command", sequenced=True)
    counter.add_topic("/vehicle/imu", sequenced=False)
    for sequence, frame in ((1, ""), (2, "a"), (5, "base_link"), (6, "abcdefgh"), (6, ""),
                            (9, "abc")):
        msg = TorqueCommand(sequence=sequence)
        msg.header.frame_id = frame
        raw = serialize_message(msg)
        assert sequence_of(raw) == sequence
        counter.add("/powertrain/torque_command", raw)
        counter.add("/vehicle/imu", raw)
    count = counter.topics["/powertrain/torque_command"]
    assert (count.received, count.first, count.last, count.missed, count.repeated) == \
        (6, 1, 9, 4, 1)
    assert counter.topics["/vehicle/imu"].missed == 0 and counter.total_missed() == 4
    assert counter.lines()[0] == ("/powertrain/torque_command: 6 received, sequence 1..9, "
                                  "4 missed, 1 not advancing")
    assert sequence_of(b"\x00\x01\x00\x00") is None


def test_a_topic_recorded_with_another_definition_of_a_traction_type_is_refused(
        tmp_path: Path) -> None:
    """Bytes of another version of traction_msgs would not decode, or decode into the
    wrong fields: refused naming the topic and both type hashes, before any is read."""
    from traction_control.bags.reader import open_bag
    from traction_control.bags.typestore import definition
    from traction_control.errors import BagError
    text, installed = definition("traction_msgs/msg/TorqueCommand")
    other = "RIHS01_" + "0" * 64
    for rihs01, name in ((installed, "same"), (other, "older")):
        with Writer(tmp_path / name, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
            connection = writer.add_connection("/powertrain/torque_command",
                                               "traction_msgs/msg/TorqueCommand",
                                               msgdef=text, rihs01=rihs01)
            writer.write(connection, 1000, serialize_message(TorqueCommand(torque_mod=1.0)))
    with open_bag(tmp_path / "same") as bag:
        assert [m.topic for m in bag.messages()] == ["/powertrain/torque_command"]
    with open_bag(tmp_path / "older") as bag, pytest.raises(BagError) as refused:
        list(bag.messages())
    assert "/powertrain/torque_command was recorded with another definition of " \
        "traction_msgs/msg/TorqueCommand" in str(refused.value)
    assert other[:19] in str(refused.value) and installed[:19] in str(refused.value)

