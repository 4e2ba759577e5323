"""A recorder killed with SIGKILL leaves a bag that reads up to its last complete chunk."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from rosbags.rosbag2 import Reader

from traction_control.analysis.metrics import compute_metrics, json_ready
from traction_control.analysis.trace import Trace
from traction_control.bags.reader import open_bag
from traction_control.bags.report import run_info
from traction_control.bags.sequence import sequence_of
from traction_control.graph.topology import GRAPH
from traction_control.nodes import topics

SEQUENCED = [t.name for t in GRAPH if t.rate == "step" and t.name not in
             (topics.CLOCK, topics.IMU)]


def test_the_killed_recorders_bag_reads_as_a_prefix_of_the_run(recorded_run) -> None:
    killed = recorded_run.killed
    assert not (killed / "metadata.yaml").exists()          # killed: no clean close
    with pytest.raises(FileNotFoundError):
        Reader(killed)                                        # rosbags alone cannot open it
    with open_bag(recorded_run.bag) as full:
        complete = {t: {sequence_of(m.data): m.data for m in full.messages([t])}
                    for t in SEQUENCED}
    with open_bag(killed) as bag:
        assert bag.recovery is not None and "no metadata.yaml" in bag.recovery
        assert "has no summary (not closed)" in bag.recovery
        for topic in SEQUENCED:
            data = [m.data for m in bag.messages([topic])]
            sequences = [sequence_of(d) for d in data]
            assert sequences == list(range(1, len(data) + 1)), topic   # nothing missing inside
            assert data == [complete[topic][s] for s in sequences], topic  # byte for byte
            # at most the last 0.5 s (chunk period) and one chunk are lost, and nothing is
            # there from after the kill (the step at the kill lies between the plant's last
            # status before it and its first after it)
            assert recorded_run.killed_at_step // 2 <= len(data) <= recorded_run.killed_by_step + 1
        assert bag.topics[topics.GROUND_TRUTH].count < recorded_run.steps
        # the run information given at the start survives the kill
        assert run_info(bag) == recorded_run.killed_info


def _messages_per_chunk(path: Path) -> list[tuple[int, int]]:
    """(end offset, messages) of each chunk, from mcap's own reader and the summary."""
    with open(path, "rb") as stream:
        indexes = make_reader(stream).get_summary().chunk_indexes
    with open(path, "rb") as stream:
        chunks = [r for r in StreamReader(stream, emit_chunks=True).records
                  if isinstance(r, Chunk)]
    assert len(chunks) == len(indexes)
    return [(i.chunk_start_offset + i.chunk_length,
             sum(isinstance(r, Message) for r in breakup_chunk(c)))
            for i, c in zip(sorted(indexes, key=lambda i: i.chunk_start_offset), chunks,
                            strict=True)]


@pytest.mark.parametrize("fraction", [0.37, 0.81])
def test_a_file_cut_inside_a_chunk_reads_every_chunk_before_the_cut(
        recorded_run, tmp_path: Path, fraction: float) -> None:
    source = recorded_run.bag / "bag.mcap"
    data = source.read_bytes()
    chunks = _messages_per_chunk(source)
    ends = [end for end, _ in chunks]
    cut = int(len(data) * fraction)
    while cut in ends:      # cut inside a chunk, not on its boundary
        cut += 7
    bag = tmp_path / "cut"
    bag.mkdir()
    (bag / "cut.mcap").write_bytes(data[:cut])
    expected = sum(n for end, n in chunks if end <= cut)
    with open_bag(bag) as recovered:
        assert recovered.message_count == expected
        complete = sum(1 for end, _ in chunks if end <= cut)
        assert f"read its {complete} complete chunks" in recovered.recovery
        assert "bytes of a record cut off" in recovered.recovery
        with open(source, "rb") as stream:  # the complete file in file order, read by mcap
            in_file_order = [bytes(r.data) for r in StreamReader(stream).records
                             if isinstance(r, Message)]
        assert [m.data for m in recovered.messages()] == in_file_order[:expected]


def test_report_on_the_killed_bag_says_what_was_recovered(recorded_run, venv_bin: Path,
                                                          tmp_path: Path) -> None:
    done = subprocess.run([str(venv_bin / "traction"), "report", str(recorded_run.killed),
                           "--out", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "bag cut short" in done.stdout
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    with open_bag(recorded_run.killed) as bag:
        assert metrics["steps"] == bag.topics[topics.GROUND_TRUTH].count
    # the run info given at the start is in the bag from its first bytes
    assert metrics["configuration"] == recorded_run.killed_info["configuration"]
    assert "complete chunks" in metrics["bag_recovery"]
    # the metrics of the run's first steps, as many as were recovered (solve times and the
    # position error aside: the last step's command and estimate may have been lost with the
    # chunk in memory while its truth was not)
    arrays = Trace.read_csv(recorded_run.out / "trace.csv").arrays()
    prefix = Trace.from_rows({c: float(v[i]) for c, v in arrays.items()}
                             for i in range(metrics["steps"]))
    for key, value in json_ready(compute_metrics(prefix, 0)).items():
        if not key.startswith(("solve_ms", "position_error")):
            assert metrics[key] == value, key
