"""``traction road``: a road's line from a recorded drive's GNSS fixes, read from a real bag
and checked against the road the fixes came from."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from traction_control.bags.writer import BagWriter
from traction_control.errors import ConfigError
from traction_control.estimation.gnss import GnssReading
from traction_control.estimation.road_frame import RoadFrame, load_road_frame
from traction_control.estimation.road_survey import survey_road
from traction_control.nodes import convert, topics
from traction_control.sim.scenario import load_scenario

RTK_STD_M = 0.02


def _position(t: float) -> float:
    """S [m] of a drive at 25 m/s that stands for 5 s at 1000 m (40 s to 45 s)."""
    return 25.0 * min(t, 40.0) + 25.0 * max(t - 45.0, 0.0)


def _drive(road: RoadFrame, seconds: float = 105.0) -> list[GnssReading]:
    """Fixes at 10 Hz along ``road`` (RTK: 2 cm per axis), with three without a fix and
    one 60 m off at 30 s (multipath)."""
    rng = np.random.default_rng(4)
    out = []
    for k in range(int(seconds * 10) + 1):
        t = k / 10.0
        east, north = road.point(_position(t))
        if k == 300:
            east += 60.0
        east, north = east + rng.normal(0.0, RTK_STD_M), north + rng.normal(0.0, RTK_STD_M)
        lat, lon = road.geodetic(east, north)
        out.append(GnssReading(t, lat, lon, RTK_STD_M**2, RTK_STD_M**2,
                               has_fix=k not in (100, 101, 102)))
    return out


def _bag(path: Path, readings: list[GnssReading], topic: str = topics.GNSS_FIX) -> Path:
    writer = BagWriter(path)
    writer.add_topic(topic, "sensor_msgs/msg/NavSatFix")
    for r in readings:
        writer.write(topic, int(round(r.time_s * 1e9)),
                     serialize_message(convert.nav_sat_fix_msg(r)))
    writer.close()
    return path


def _traction(venv_bin: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(venv_bin / "traction"), "road", *args], capture_output=True,
                          text=True, timeout=120)


def test_the_line_of_a_recorded_drive_follows_the_road_it_was_driven_on(
        venv_bin: Path, tmp_path: Path) -> None:
    """winding-road-gnss driven with an RTK receiver, recorded, drawn at 5 m. That road
    is itself a polyline turning up to 7.07 deg at a point, so a chord of the line (5 to
    7.5 m: a fix every 2.5 m) across one of its corners passes up to a b sin(7.07 deg) /
    (a + b) <= 0.23 m inside it (a + b <= 7.5 m) and is shorter: the line is within
    0.25 m of the road (a few cm but at the corners) and its S within 0.02 % of the
    road's. The jump and the three fixes without a fix are left out."""
    road = load_scenario("winding-road-gnss").road_frame()
    bag = _bag(tmp_path / "drive", _drive(road))
    out = tmp_path / "road.yaml"
    done = _traction(venv_bin, str(bag), "--out", str(out), "--spacing", "5")
    assert done.returncode == 0, done.stderr
    assert "1051 fixes, 3 without a fix, 1 jumps" in done.stdout
    line = load_road_frame(out)
    assert line.length_m == pytest.approx(2500.0, rel=2e-4)
    offsets = []
    for s in np.arange(0.0, 2500.0, 3.7):
        along, lateral = line.to_road(*road.to_geodetic(float(s)))
        assert abs(along - s) < 2e-4 * s + 4 * RTK_STD_M
        offsets.append(abs(lateral))
    assert max(offsets) < 0.25 and np.median(offsets) < 0.03
    again = _traction(venv_bin, str(bag), "--out", str(out))
    assert again.returncode == 2 and "exists already" in again.stderr


def test_a_drive_is_drawn_without_its_stops_and_jumps() -> None:
    """At 20 m a point per 20 m of the drive, none while it stands (its fixes wander by
    their 2 cm), not the jump; a line needs two points."""
    road = load_scenario("winding-road-gnss").road_frame()
    survey = survey_road(_drive(road), spacing_m=20.0)
    assert (survey.fixes, survey.no_fix, survey.jumps) == (1051, 3, 1)
    assert 112 <= len(survey.points_deg) <= 126  # 2500 m in steps of 20-22.5 m
    stop = road.to_geodetic(_position(42.0))
    near_stop = [p for p in survey.points_deg
                 if math.dist(road.plane(*p), road.plane(*stop)) < 25.0]
    assert len(near_stop) <= 3  # as many as 50 m of driving gives, not one per fix
    standing = [GnssReading(0.1 * k, *stop, 1e-4, 1e-4) for k in range(50)]
    with pytest.raises(ConfigError, match="span less than"):
        survey_road(standing)


@pytest.mark.parametrize("args,message", [
    (["--spacing", "0.5"], "spacing_m=0.5: expected a number in [1, 1000]"),
    (["--topic", "/gps/fix"], "/gps/fix (sensor_msgs/msg/NavSatFix) is missing"),
])
def test_bad_arguments_are_refused_naming_them(venv_bin: Path, tmp_path: Path, args,
                                               message) -> None:
    road = load_scenario("winding-road-gnss").road_frame()
    bag = _bag(tmp_path / "drive", _drive(road, seconds=10.0))
    done = _traction(venv_bin, str(bag), "--out", str(tmp_path / "road.yaml"), *args)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert message in done.stderr, done.stderr
    assert not (tmp_path / "road.yaml").exists()
