"""Where the road is on the Earth: GNSS latitude/longitude <-> distance S along the road.

A :class:`RoadFrame` is the road's line as a polyline: straight pieces end to end, S = 0
at the first point, the first piece extended backwards and the last forwards. A straight
road (config/road.yaml's default: an anchor and a heading) is one piece; a road from a
map is its points (``points:``, WGS84 latitude and longitude). Positions go through a
local plane at the first point (WGS84):

    north = M(lat0) (lat - lat0),   east = N(lat) cos(lat) (lon - lon0)

with M the meridional and N the prime-vertical radius of curvature. A point at S and
``lateral`` metres to the left is the piece's start plus (S - S_k) along it and the
lateral offset across; a position maps back to the nearest point of the polyline. On a
piece the two directions are exact inverses, so the plant simulator's receiver and the
estimator's map matching agree to rounding; beside a bend's outer corner a point maps to
the corner. Over a test track's few kilometres the plane differs from the ellipsoid by
millimetres. A road that comes back within a fix's error of itself (a hairpin, a ring)
can match a fix to the wrong stretch: the nearest point is taken, not the one nearest
the estimate.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from traction_control.errors import ConfigError
from traction_control.params import bounded, from_mapping, load_yaml, register
from traction_control.paths import config_file

WGS84_A_M = 6378137.0
"""Semi-major axis of WGS84 [m]."""
WGS84_F = 1.0 / 298.257223563
"""Flattening of WGS84 [-]."""
_E2 = WGS84_F * (2.0 - WGS84_F)
MIN_PIECE_M = 0.1
"""Shortest piece of a polyline road [m]: closer points are a mistake in the file."""


def component_variance(var_east: float, var_north: float, cov_east_north: float,
                       direction: tuple[float, float]) -> float:
    """Variance of a vector's component along the unit ``direction`` (east, north), for
    east and north errors of these variances and covariance."""
    u_e, u_n = direction
    return var_east * u_e**2 + var_north * u_n**2 + 2.0 * cov_east_north * u_e * u_n


def _prime_vertical_radius(lat_rad: float) -> float:
    return WGS84_A_M / math.sqrt(1.0 - _E2 * math.sin(lat_rad) ** 2)


def _meridional_radius(lat_rad: float) -> float:
    return WGS84_A_M * (1.0 - _E2) / (1.0 - _E2 * math.sin(lat_rad) ** 2) ** 1.5


@register
@dataclasses.dataclass(frozen=True)
class StraightRoad:
    """A straight road's anchor (config/road.yaml without ``points``).

    Attributes:
        origin_lat_deg: latitude of S = 0 [deg, WGS84].
        origin_lon_deg: longitude of S = 0 [deg, WGS84].
        heading_deg: direction of increasing S, clockwise from north [deg].
    """

    origin_lat_deg: float = bounded(-85.0, 85.0, "latitude of S = 0 [deg]")
    origin_lon_deg: float = bounded(-180.0, 180.0, "longitude of S = 0 [deg]")
    heading_deg: float = bounded(0.0, 360.0, "heading of the road, clockwise from north [deg]")


class RoadFrame:
    """The road's line (build with :meth:`straight` or :meth:`through`).

    Args:
        origin_lat_deg, origin_lon_deg: the first point, S = 0 [deg, WGS84].
        starts: each piece's first point in the local plane, east and north [m] (k x 2).
        directions: each piece's unit vector, east and north (k x 2).
        lengths: each piece's length [m] (inf for a straight road); the last piece goes on
            past its end, the first back before its start.
    """

    def __init__(self, origin_lat_deg: float, origin_lon_deg: float, starts: np.ndarray,
                 directions: np.ndarray, lengths: np.ndarray) -> None:
        self.origin_lat_deg, self.origin_lon_deg = float(origin_lat_deg), float(origin_lon_deg)
        self._lat0 = math.radians(self.origin_lat_deg)
        self._starts = np.asarray(starts, dtype=float)
        self._dirs = np.asarray(directions, dtype=float)
        self._lengths = np.asarray(lengths, dtype=float)
        self._s0 = np.concatenate(([0.0], np.cumsum(self._lengths[:-1])))  # S at each start
        # how far each piece reaches back and on from its start: the first back for ever,
        # the last on for ever
        self._lo = np.zeros(len(self._lengths))
        self._lo[0] = -math.inf
        self._hi = self._lengths.copy()
        self._hi[-1] = math.inf

    @classmethod
    def straight(cls, origin_lat_deg: float, origin_lon_deg: float,
                 heading_deg: float) -> RoadFrame:
        """One straight piece from the anchor on ``heading_deg`` (clockwise from north)."""
        h = math.radians(heading_deg)
        return cls(origin_lat_deg, origin_lon_deg, np.zeros((1, 2)),
                   np.array([[math.sin(h), math.cos(h)]]), np.array([math.inf]))

    @classmethod
    def through(cls, points_deg: Any, where: str = "points") -> RoadFrame:
        """The polyline through WGS84 points [[lat, lon], ...] [deg] (at least two).

        Raises:
            ConfigError: naming the point that is malformed, out of range or too close to
                the one before.
        """
        if not isinstance(points_deg, (list, tuple)) or len(points_deg) < 2:
            raise ConfigError(f"{where}: expected a list of at least 2 [lat, lon] points")
        for i, p in enumerate(points_deg):
            ok = (isinstance(p, (list, tuple)) and len(p) == 2
                  and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                          and math.isfinite(x) for x in p))
            if not ok or not (-85.0 <= p[0] <= 85.0 and -180.0 <= p[1] <= 180.0):
                raise ConfigError(f"{where}[{i}]={p!r}: expected [lat, lon] with lat in "
                                  "[-85, 85] and lon in [-180, 180] [deg]")
        lat0, lon0 = float(points_deg[0][0]), float(points_deg[0][1])
        origin = cls.straight(lat0, lon0, 0.0)
        plane = np.array([origin.plane(float(p[0]), float(p[1])) for p in points_deg])
        steps = np.diff(plane, axis=0)
        lengths = np.hypot(steps[:, 0], steps[:, 1])
        short = np.flatnonzero(lengths < MIN_PIECE_M)
        if short.size:
            i = int(short[0]) + 1
            raise ConfigError(f"{where}[{i}]: {lengths[i - 1]:.3f} m from the point before; "
                              f"expected at least {MIN_PIECE_M} m")
        return cls(lat0, lon0, plane[:-1], steps / lengths[:, None], lengths)

    @property
    def length_m(self) -> float:
        """Length from the first point to the last [m] (inf for a straight road)."""
        return float(self._s0[-1] + self._lengths[-1])

    def plane(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """East and north [m] of a point in the local plane."""
        lat = math.radians(lat_deg)
        north = _meridional_radius(self._lat0) * (lat - self._lat0)
        dlon = math.remainder(math.radians(lon_deg - self.origin_lon_deg), math.tau)
        return _prime_vertical_radius(lat) * math.cos(lat) * dlon, north

    def geodetic(self, east: float, north: float) -> tuple[float, float]:
        """Latitude and longitude [deg] of a point of the local plane (inverse of :meth:`plane`)."""
        lat = self._lat0 + north / _meridional_radius(self._lat0)
        lon = math.radians(self.origin_lon_deg) + east / (_prime_vertical_radius(lat)
                                                         * math.cos(lat))
        return math.degrees(lat), math.degrees(lon)

    def _piece(self, position_m: float) -> int:
        """Index of the piece that holds S = ``position_m``."""
        return max(int(np.searchsorted(self._s0, position_m, side="right")) - 1, 0)

    def point(self, position_m: float, lateral_m: float = 0.0) -> tuple[float, float]:
        """East and north [m] of the point ``position_m`` along the road and ``lateral_m``
        to its left."""
        k = self._piece(position_m)
        along = position_m - self._s0[k]
        (start_e, start_n), (u_e, u_n) = self._starts[k], self._dirs[k]
        return (float(start_e + along * u_e - lateral_m * u_n),
                float(start_n + along * u_n + lateral_m * u_e))

    def to_geodetic(self, position_m: float, lateral_m: float = 0.0) -> tuple[float, float]:
        """Latitude and longitude [deg] of the point ``position_m`` along the road and
        ``lateral_m`` to its left [m]."""
        return self.geodetic(*self.point(position_m, lateral_m))

    def to_road(self, lat_deg: float, lon_deg: float, near_m: float | None = None,
                within_m: float = math.inf) -> tuple[float, float]:
        """Distance along the road [m] and offset to its left [m] of the nearest point of
        the road to a position (NaN for a non-finite latitude or longitude). With
        ``near_m``, only the pieces that reach into the stretch from ``near_m - within_m``
        to ``near_m + within_m`` [m] are candidates (so a hairpin's other leg is none); all
        are if none does."""
        if not (math.isfinite(lat_deg) and math.isfinite(lon_deg)):
            return math.nan, math.nan
        east, north = self.plane(lat_deg, lon_deg)
        rel_e, rel_n = east - self._starts[:, 0], north - self._starts[:, 1]
        u_e, u_n = self._dirs[:, 0], self._dirs[:, 1]
        along = np.clip(rel_e * u_e + rel_n * u_n, self._lo, self._hi)
        left = -rel_e * u_n + rel_n * u_e
        off_e, off_n = rel_e - along * u_e, rel_n - along * u_n
        distance2 = off_e * off_e + off_n * off_n
        if near_m is not None and math.isfinite(near_m) and len(self._s0) > 1:
            reach = ((self._s0 + self._lo <= near_m + within_m)
                     & (self._s0 + self._hi >= near_m - within_m))
            if np.any(reach):
                distance2 = np.where(reach, distance2, math.inf)
        k = int(np.argmin(distance2))
        lateral = float(left[k])
        beyond = float(np.hypot(off_e[k], off_n[k]))  # past a corner: the distance to it
        if abs(beyond) > abs(lateral) * (1.0 + 1e-12) + 1e-9:
            lateral = math.copysign(beyond, lateral)
        return float(self._s0[k] + along[k]), lateral

    def road_axes(self, east: float, north: float, at_m: float = 0.0) -> tuple[float, float]:
        """A vector's east and north components as its components along the road at S =
        ``at_m`` and to its left (a position error [m], a velocity [m/s])."""
        u_e, u_n = self._dirs[self._piece(at_m)].tolist()
        return east * u_e + north * u_n, -east * u_n + north * u_e

    def plane_axes(self, along: float, left: float, at_m: float = 0.0) -> tuple[float, float]:
        """The inverse of :meth:`road_axes`: east and north from along and left."""
        u_e, u_n = self._dirs[self._piece(at_m)].tolist()
        return along * u_e - left * u_n, along * u_n + left * u_e

    def along_variance_m2(self, var_east_m2: float, var_north_m2: float,
                          cov_east_north_m2: float = 0.0, at_m: float = 0.0) -> float:
        """Variance of the along-road component (at S = ``at_m``) of a vector whose east and
        north errors have these variances and covariance [m^2]."""
        u_e, u_n = self._dirs[self._piece(at_m)].tolist()
        return component_variance(var_east_m2, var_north_m2, cov_east_north_m2, (u_e, u_n))


def parse_road_frame(data: Any, where: str) -> RoadFrame:
    """A road from a mapping: ``points`` (a polyline of [lat, lon]) or a straight road's
    ``origin_lat_deg``, ``origin_lon_deg`` and ``heading_deg``.

    Raises:
        ConfigError: naming the field and what was expected.
    """
    if isinstance(data, dict) and "points" in data:
        unknown = sorted(set(data) - {"points"})
        if unknown:
            raise ConfigError(f"{where}: unknown key(s) {unknown} beside points")
        return RoadFrame.through(data["points"], f"{where}: points")
    anchor = from_mapping(StraightRoad, data, where)
    return RoadFrame.straight(anchor.origin_lat_deg, anchor.origin_lon_deg, anchor.heading_deg)


def load_road_frame(path: Path | None = None) -> RoadFrame:
    """Load ``config/road.yaml``."""
    path = path or config_file("road.yaml")
    return parse_road_frame(load_yaml(path), path.name)
