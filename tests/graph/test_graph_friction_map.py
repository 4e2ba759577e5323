"""friction_map_server: a map from a file, replaced by a valid V2X map, a malformed one refused."""

from __future__ import annotations

import time
from pathlib import Path

from graph_probe import GraphProbe
from traction_msgs.msg import FrictionMap as FrictionMapMsg
from traction_msgs.msg import FrictionSegment

from traction_control.graph.processes import ProcessGroup
from traction_control.nodes import convert, qos, topics


def _wait(condition, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def test_map_from_file_then_v2x_and_a_malformed_v2x_map_refused(
        node_executables: Path, repo: Path, domain_env: dict, tmp_path: Path) -> None:
    map_file = tmp_path / "road.yaml"
    map_file.write_text("default_mu: 0.9\nsegments:\n"
                        "  - {start_m: 0.0, end_m: 20.0, mu_left: 0.8, mu_right: 0.7}\n",
                        encoding="utf-8")
    with ProcessGroup() as group:
        group.start("friction_map_server", [
            str(node_executables / "friction_map_server"), "--ros-args", "--params-file",
            str(repo / "config/traction_control.yaml"),
            "-p", f"friction_map_server:map_file:={map_file}"],
            domain_env, tmp_path / "friction_map_server.log")
        probe = GraphProbe(int(domain_env["ROS_DOMAIN_ID"]),
                           topics=(topics.FRICTION_MAP, topics.DIAGNOSTICS))
        try:
            _wait(lambda: probe.messages(topics.FRICTION_MAP), 30.0, "the latched file map")
            first = probe.messages(topics.FRICTION_MAP)[-1]
            assert first.source == str(map_file) and first.version == 1
            assert [(s.start, s.end, s.mu_left, s.mu_right) for s in first.segments] == \
                [(0.0, 20.0, 0.8, 0.7)] and first.default_mu == 0.9
            v2x = probe.publisher(topics.V2X_FRICTION_MAP, FrictionMapMsg, qos.LATCHED)
            bad = FrictionMapMsg(source="cloud", version=7, default_mu=0.5, segments=[
                FrictionSegment(start=10.0, end=5.0, mu_left=0.5, mu_right=0.5)])
            v2x.publish(bad)

            def rejected() -> int:
                for array in reversed(probe.messages(topics.DIAGNOSTICS)):
                    for status in array.status:
                        if status.name == "friction_map_server":
                            values = {kv.key: kv.value for kv in status.values}
                            return int(values.get(f"rejected {topics.V2X_FRICTION_MAP}", "0"))
                return 0
            _wait(lambda: rejected() >= 1, 10.0, "the malformed map to be counted")
            assert probe.messages(topics.FRICTION_MAP)[-1].version == 1  # still the file's
            good = FrictionMapMsg(source="cloud", version=8, default_mu=0.6,
                                  issued=convert.stamp(1.0), segments=[
                                      FrictionSegment(start=0.0, end=40.0, mu_left=0.3,
                                                      mu_right=0.35, confidence=0.9)])
            v2x.publish(good)
            _wait(lambda: probe.messages(topics.FRICTION_MAP)[-1].version == 2, 10.0,
                  "the V2X map to replace the file's")
            latest = probe.messages(topics.FRICTION_MAP)[-1]
            assert latest.source == "v2x cloud v8" and latest.segments[0].mu_right == 0.35
        finally:
            probe.close()
