"""Where the road is on the Earth: GNSS latitude/longitude <-> distance S along the road.

The scenarios' roads are straight. A :class:`RoadFrame` anchors one: the geodetic point of
S = 0 and the road's heading. Positions go through a local plane at that point (WGS84):

    north = M(lat0) (lat - lat0),   east = N(lat) cos(lat) (lon - lon0)

with M the meridional and N the prime-vertical radius of curvature; then S is the
component along the heading and the lateral offset the one to its left. The two
directions are exact inverses of each other, so the plant simulator's receiver and the
estimator's map matching agree to rounding. Over a test track's few kilometres the plane
differs from the ellipsoid by millimetres; a long road would be a polyline of such pieces.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from traction_control.params import bounded, from_mapping, load_yaml, register
from traction_control.paths import config_file

WGS84_A_M = 6378137.0
"""Semi-major axis of WGS84 [m]."""
WGS84_F = 1.0 / 298.257223563
"""Flattening of WGS84 [-]."""
_E2 = WGS84_F * (2.0 - WGS84_F)


def _prime_vertical_radius(lat_rad: float) -> float:
    return WGS84_A_M / math.sqrt(1.0 - _E2 * math.sin(lat_rad) ** 2)


def _meridional_radius(lat_rad: float) -> float:
    return WGS84_A_M * (1.0 - _E2) / (1.0 - _E2 * math.sin(lat_rad) ** 2) ** 1.5


@register
@dataclasses.dataclass(frozen=True)
class RoadFrame:
    """The road's anchor (config/road.yaml).

    Attributes:
        origin_lat_deg: latitude of S = 0 [deg, WGS84].
        origin_lon_deg: longitude of S = 0 [deg, WGS84].
        heading_deg: direction of increasing S, clockwise from north [deg].
    """

    origin_lat_deg: float = bounded(-85.0, 85.0, "latitude of S = 0 [deg]")
    origin_lon_deg: float = bounded(-180.0, 180.0, "longitude of S = 0 [deg]")
    heading_deg: float = bounded(0.0, 360.0, "heading of the road, clockwise from north [deg]")

    def to_geodetic(self, position_m: float, lateral_m: float = 0.0) -> tuple[float, float]:
        """Latitude and longitude [deg] of the point ``position_m`` along the road and
        ``lateral_m`` to its left [m]."""
        east, north = self.plane_axes(position_m, lateral_m)
        lat0 = math.radians(self.origin_lat_deg)
        lat = lat0 + north / _meridional_radius(lat0)
        lon = math.radians(self.origin_lon_deg) + east / (_prime_vertical_radius(lat)
                                                         * math.cos(lat))
        return math.degrees(lat), math.degrees(lon)

    def to_road(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """Distance along the road [m] and lateral offset to its left [m] of a point (NaN
        for a non-finite latitude or longitude)."""
        if not (math.isfinite(lat_deg) and math.isfinite(lon_deg)):
            return math.nan, math.nan
        lat0, lat = math.radians(self.origin_lat_deg), math.radians(lat_deg)
        north = _meridional_radius(lat0) * (lat - lat0)
        dlon = math.remainder(math.radians(lon_deg - self.origin_lon_deg), math.tau)
        east = _prime_vertical_radius(lat) * math.cos(lat) * dlon
        return self.road_axes(east, north)

    def along_variance_m2(self, var_east_m2: float, var_north_m2: float,
                          cov_east_north_m2: float = 0.0) -> float:
        """Variance of the along-road component of a position whose east and north errors
        have these variances and covariance [m^2]."""
        h = math.radians(self.heading_deg)
        sin_h, cos_h = math.sin(h), math.cos(h)
        return (var_east_m2 * sin_h**2 + var_north_m2 * cos_h**2
                + 2.0 * cov_east_north_m2 * sin_h * cos_h)

    def road_axes(self, east: float, north: float) -> tuple[float, float]:
        """A vector's east and north components as its components along the road and to
        its left (a position [m], a velocity [m/s])."""
        h = math.radians(self.heading_deg)
        return east * math.sin(h) + north * math.cos(h), -east * math.cos(h) + north * math.sin(h)

    def plane_axes(self, along: float, left: float) -> tuple[float, float]:
        """The inverse of :meth:`road_axes`: east and north from along and left."""
        h = math.radians(self.heading_deg)
        return along * math.sin(h) - left * math.cos(h), along * math.cos(h) + left * math.sin(h)


def load_road_frame(path: Path | None = None) -> RoadFrame:
    """Load ``config/road.yaml``."""
    path = path or config_file("road.yaml")
    return from_mapping(RoadFrame, load_yaml(path), path.name)
