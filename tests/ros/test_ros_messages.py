"""traction_msgs: every type imports, has the agreed fields, and survives CDR serialization."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from ros_msg_tools import from_data, message_class, sample_data, to_data
from traction_msgs_spec import CONSTANTS, FIELDS

MSG_DIR = Path(__file__).resolve().parents[2] / "msgs" / "traction_msgs" / "msg"
_FIELD_LINE = re.compile(r"^(?P<type>[A-Za-z0-9_/]+(\[\])?)\s+"
                         r"(?P<name>[a-z][a-z0-9_]*)\s*(?P<rest>.*)$")


def test_every_msg_file_is_specified() -> None:
    on_disk = sorted(path.stem for path in MSG_DIR.glob("*.msg"))
    assert on_disk == sorted(FIELDS), "msgs/traction_msgs/msg and traction_msgs_spec.py differ"


@pytest.mark.parametrize("name", sorted(FIELDS))
def test_fields_and_types(name: str) -> None:
    cls = message_class(f"traction_msgs/{name}")
    assert list(cls.get_fields_and_field_types().items()) == FIELDS[name]


@pytest.mark.parametrize("name", sorted(FIELDS))
def test_constants(name: str) -> None:
    cls = message_class(f"traction_msgs/{name}")
    declared = {attr: getattr(cls, attr) for attr in dir(cls)
                if attr.isupper() and not attr.startswith("_")
                and isinstance(getattr(cls, attr), int)}
    assert declared == CONSTANTS.get(name, {})


@pytest.mark.parametrize("name", sorted(FIELDS))
def test_serialize_round_trip(name: str) -> None:
    cls = message_class(f"traction_msgs/{name}")
    data = sample_data(cls)
    msg = from_data(cls, data)
    assert to_data(msg) == data, "the Python class did not keep the values set"
    raw = serialize_message(msg)
    assert isinstance(raw, bytes) and len(raw) > 4
    back = deserialize_message(raw, cls)
    assert back == msg
    assert to_data(back) == data


def test_torque_command_values() -> None:
    from builtin_interfaces.msg import Time
    from traction_msgs.msg import TorqueCommand

    msg = TorqueCommand(sequence=42, source_stamp=Time(sec=12, nanosec=500_000_000),
                        torque_mod=87.5, torque_driver=120.0,
                        mode=TorqueCommand.MODE_PREVIEW, solver_status=TorqueCommand.SOLVER_OK,
                        solve_time=0.0031, solver_failures=3)
    msg.header.frame_id = "base_link"
    back = deserialize_message(serialize_message(msg), TorqueCommand)
    assert (back.sequence, back.torque_mod, back.torque_driver) == (42, 87.5, 120.0)
    assert (back.mode, back.solver_status, back.solver_failures) == (2, 0, 3)
    assert back.solve_time == 0.0031
    assert (back.source_stamp.sec, back.source_stamp.nanosec) == (12, 500_000_000)
    assert back.header.frame_id == "base_link"


def test_friction_map_nan_default_and_segments() -> None:
    from traction_msgs.msg import FrictionMap, FrictionSegment

    segments = [FrictionSegment(start=0.0, end=50.0, mu_left=0.9, mu_right=0.3, confidence=0.75,
                                source="vehicle-17", observations=4),
                FrictionSegment(start=50.0, end=80.5, mu_left=0.1, mu_right=0.1, confidence=1.0)]
    msg = FrictionMap(road_id="A1", segments=segments, default_mu=math.nan, source="cloud",
                      version=7, verified=True)
    back = deserialize_message(serialize_message(msg), FrictionMap)
    assert math.isnan(back.default_mu)
    assert [(s.start, s.end, s.mu_left, s.mu_right) for s in back.segments] == [
        (0.0, 50.0, 0.9, 0.3), (50.0, 80.5, 0.1, 0.1)]
    assert back.segments[0].source == "vehicle-17" and back.segments[0].observations == 4
    assert (back.segments[1].valid_until.sec, back.segments[1].valid_until.nanosec) == (0, 0)
    assert (back.road_id, back.version, back.verified) == ("A1", 7, True)


def test_friction_preview_arrays() -> None:
    from traction_msgs.msg import FrictionPreview

    n = 50
    distance = [12.0 + 0.1 * k for k in range(n + 1)]
    msg = FrictionPreview(distance=distance, mu_left=[0.3] * (n + 1), mu_right=[1.0] * (n + 1),
                          mode=FrictionPreview.MODE_FALLBACK, reason="map stale by 2.5 s")
    back = deserialize_message(serialize_message(msg), FrictionPreview)
    assert list(back.distance) == distance
    assert list(back.mu_right) == [1.0] * (n + 1)
    assert (back.mode, back.reason) == (2, "map stale by 2.5 s")


@pytest.mark.parametrize("path", sorted(MSG_DIR.glob("*.msg")), ids=lambda p: p.stem)
def test_msg_file_conventions(path: Path) -> None:
    """Header first (where there is one); every float64 field states its unit, e.g. [m/s]."""
    fields = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#") or "=" in stripped.split("#")[0]:
            continue  # blank, comment or constant
        match = _FIELD_LINE.match(stripped)
        assert match, f"{path.name}:{number}: not a field line: {line!r}"
        fields.append(match["name"])
        if match["type"].startswith("float64"):
            assert re.search(r"#.*\[[^\]]+\]", match["rest"]), (
                f"{path.name}:{number}: float64 field {match['name']} has no [unit] in its comment")
    if path.stem != "FrictionSegment":
        assert fields[0] == "header", f"{path.name}: std_msgs/Header header must come first"
