"""GNSS speed (Doppler) as a third measurement of V, and the wheels judged against it.

The speed filter's measurement is the free rear wheels' speed. Under braking they slip
(the ABS holds them 5-15 % under the car's speed) or lock, and two sensors, wheels and
accelerometer, cannot tell which one is wrong (README, The vehicle). A receiver's speed
over ground can: at each GNSS speed, valid at its stamp t, the wheels' speed at t is
compared with it. Within ``wheel_gate_mps`` (or 5 standard deviations of the two, if
more) the wheels are trusted and the GNSS speed is one more measurement of V (its
innovation against V as estimated at t, applied now). Beyond it the wheels are left out
until a GNSS speed agrees with them again, and V restarts on the GNSS speed plus what the
accelerometer integrated since t; it then runs on the accelerometer, corrected by each
GNSS speed. Without a receiver nothing changes.
"""

from __future__ import annotations

import dataclasses
import math

from traction_control.estimation.gnss import variance_problem
from traction_control.estimation.road_frame import RoadFrame, component_variance

COURSE_MIN_MPS = 1.0
"""Ground speed above which the receiver's course, not the road's direction, makes a GNSS
speed along the road [m/s] (20 times the simulated receiver's 0.05 m/s noise)."""


@dataclasses.dataclass(frozen=True)
class GnssVelocityReading:
    """A receiver's velocity over ground (``geometry_msgs/TwistWithCovarianceStamped`` in
    the graph, x east and y north).

    Attributes:
        time_s: time it is valid at [s].
        east_mps, north_mps: velocity [m/s].
        var_east_m2s2, var_north_m2s2: variances of the two [m^2/s^2], NaN when unknown.
        cov_east_north_m2s2: their covariance [m^2/s^2].
    """

    time_s: float
    east_mps: float
    north_mps: float
    var_east_m2s2: float
    var_north_m2s2: float
    cov_east_north_m2s2: float = 0.0


@dataclasses.dataclass(frozen=True)
class GnssSpeed:
    """A velocity reading as speed along the road.

    Attributes:
        time_s: time it is valid at [s].
        speed_mps: along the road's heading [m/s].
        speed_var_m2s2: its variance [m^2/s^2], NaN when unknown.
    """

    time_s: float
    speed_mps: float
    speed_var_m2s2: float


def speed_along_road(reading: GnssVelocityReading, road: RoadFrame,
                     at_m: float) -> GnssSpeed:
    """The reading as a speed along ``road`` where the car is, at S = ``at_m`` [m] (the
    estimate of S).

    Above ``COURSE_MIN_MPS`` it is the ground speed, signed by its component along the
    road: the car moves along the road, and the receiver's own course is better than the
    road's direction at the estimate (a metre of S error at a 7 degree bend of a polyline
    road turns that direction by 7 degrees: 0.75 % of the speed). Below, where the course
    is noise, it is the component along the road's direction.
    """
    along, left = road.road_axes(reading.east_mps, reading.north_mps, at_m)
    ground = math.hypot(along, left)
    if ground > COURSE_MIN_MPS:
        direction = (reading.east_mps / ground, reading.north_mps / ground)
        return GnssSpeed(reading.time_s, math.copysign(ground, along),
                         component_variance(reading.var_east_m2s2, reading.var_north_m2s2,
                                            reading.cov_east_north_m2s2, direction))
    return GnssSpeed(reading.time_s, along,
                     road.along_variance_m2(reading.var_east_m2s2, reading.var_north_m2s2,
                                            reading.cov_east_north_m2s2, at_m))


def speed_problem(speed: GnssSpeed) -> str | None:
    """Why ``speed`` cannot be used (the field and what was expected), or None."""
    if not (math.isfinite(speed.time_s) and math.isfinite(speed.speed_mps)):
        return "time_s and speed_mps must be finite"
    return variance_problem("speed_var_m2s2", speed.speed_var_m2s2)
