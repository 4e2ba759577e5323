"""``traction road``: a road's line (road.yaml's ``points:``) from a bag's GNSS fixes.

The fixes are read from the bag's ``sensor_msgs/NavSatFix`` topic with the estimator's own
conversion (:func:`~traction_control.nodes.convert.gnss_reading`), in stamp order, and
drawn into a polyline by :func:`~traction_control.estimation.road_survey.survey_road`.
"""

from __future__ import annotations

from pathlib import Path

import yaml

from traction_control.bags.messages import decode
from traction_control.bags.reader import open_bag
from traction_control.errors import BagError
from traction_control.estimation.road_frame import parse_road_frame
from traction_control.estimation.road_survey import Survey, survey_road
from traction_control.nodes import convert, topics

NAV_SAT_FIX = "sensor_msgs/msg/NavSatFix"


def road_from_bag(bag_path: Path, out: Path, topic: str = topics.GNSS_FIX,
                  spacing_m: float = 20.0, max_speed_mps: float = 90.0) -> Survey:
    """Write ``out`` (a road.yaml with ``points:``) from the fixes on ``topic``.

    Raises:
        BagError: the bag or the topic is missing, ``out`` exists, or the fixes draw no line.
        ConfigError: spacing or speed out of range, or too few good fixes.
    """
    if out.exists():
        raise BagError(f"{out} exists already: give a new file")
    with open_bag(bag_path) as bag:
        bag.require({topic: NAV_SAT_FIX}, "traction road")
        readings = [convert.gnss_reading(decode(m.data, m.msgtype))
                    for m in bag.messages([topic])]
    readings.sort(key=lambda r: r.time_s)
    survey = survey_road(readings, spacing_m, max_speed_mps)
    header = (f"# The road's line from {len(readings)} GNSS fixes on {topic} of {bag_path}\n"
              f"# (traction road): {len(survey.points_deg)} points at least {spacing_m:g} m "
              f"apart, {survey.length_m:.1f} m; left out:\n# {survey.no_fix} without a fix, "
              f"{survey.jumps} jumps faster than {max_speed_mps:g} m/s. S = 0 at the first "
              "fix. Use it as\n# config/road.yaml or as a scenario's geometry:.\n")
    body = yaml.safe_dump({"points": survey.points_deg}, default_flow_style=None)
    text = header + body
    parse_road_frame(yaml.safe_load(text), str(out))  # what is written reads back
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text, encoding="utf-8")
    return survey
