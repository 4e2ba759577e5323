"""A road's line from a drive's GNSS fixes: the points of a polyline road (road.yaml's
``points:``, :class:`~traction_control.estimation.road_frame.RoadFrame`).

The fixes, in time order, go through the local plane at the first one; a fix is kept
when it is at least ``spacing_m`` from the last kept one (so a car standing still adds
no point, whatever its fixes wander), and the last fix closes the line. A fix farther
from the previous good one than ``max_speed_mps`` times the time between them is a jump
(multipath, a cold start) and is left out. The line is as good as the receiver: a
metre-level receiver's error wanders over tens of seconds and stays in the line, so a
map wants an RTK drive. S = 0 at the first fix.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Iterable

from traction_control.errors import ConfigError
from traction_control.estimation.gnss import GnssReading
from traction_control.estimation.road_frame import MIN_PIECE_M, RoadFrame


@dataclasses.dataclass
class Survey:
    """The line and what was left out.

    Attributes:
        points_deg: [lat, lon] of the line's points [deg, WGS84].
        fixes: fixes read.
        no_fix: fixes without a fix or with non-finite numbers.
        jumps: fixes left out as jumps.
        length_m: length of the line [m].
    """

    points_deg: list[list[float]]
    fixes: int = 0
    no_fix: int = 0
    jumps: int = 0
    length_m: float = 0.0


def survey_road(readings: Iterable[GnssReading], spacing_m: float = 20.0,
                max_speed_mps: float = 90.0) -> Survey:
    """The polyline of a drive's fixes (module docstring).

    Raises:
        ConfigError: the spacing or speed is out of range, or the good fixes span less
            than one piece.
    """
    if not 1.0 <= spacing_m <= 1000.0:
        raise ConfigError(f"spacing_m={spacing_m}: expected a number in [1, 1000] [m]")
    if not 1.0 <= max_speed_mps <= 1000.0:
        raise ConfigError(f"max_speed_mps={max_speed_mps}: expected a number in [1, 1000] [m/s]")
    survey = Survey(points_deg=[])
    plane: RoadFrame | None = None
    kept: tuple[float, float] | None = None        # the last point of the line, in the plane
    # the last good fix: time, east, north, latitude, longitude
    last: tuple[float, float, float, float, float] | None = None
    for r in readings:
        survey.fixes += 1
        if not (r.has_fix and math.isfinite(r.latitude_deg) and math.isfinite(r.longitude_deg)
                and math.isfinite(r.time_s)):
            survey.no_fix += 1
            continue
        if plane is None:
            plane = RoadFrame.straight(r.latitude_deg, r.longitude_deg, 0.0)
        east, north = plane.plane(r.latitude_deg, r.longitude_deg)
        if last is not None and math.hypot(east - last[1], north - last[2]) > (
                max_speed_mps * max(r.time_s - last[0], 0.0) + MIN_PIECE_M):
            survey.jumps += 1
            continue
        last = (r.time_s, east, north, r.latitude_deg, r.longitude_deg)
        step = math.inf if kept is None else math.hypot(east - kept[0], north - kept[1])
        if step >= spacing_m:
            if kept is not None:
                survey.length_m += step
            kept = (east, north)
            survey.points_deg.append([r.latitude_deg, r.longitude_deg])
    if last is not None and kept is not None:
        tail = math.hypot(last[1] - kept[0], last[2] - kept[1])
        if tail >= MIN_PIECE_M:  # the last fix closes the line
            survey.points_deg.append([last[3], last[4]])
            survey.length_m += tail
    if len(survey.points_deg) < 2:
        raise ConfigError(f"the {survey.fixes - survey.no_fix - survey.jumps} good fixes (of "
                          f"{survey.fixes}) span less than {MIN_PIECE_M} m: no line to draw")
    return survey
