"""The versioned JSON payloads exchanged with the friction service, and their checks.

Every payload is a JSON object with ``"schema"`` and ``"version"`` fields; a reader
refuses any other schema or version. Every number is range-checked and must be finite
(``NaN``/``Infinity`` literals and overflowing numbers such as ``1e999`` are refused).
Units: distances in metres along the road's travelled-distance axis, times in UNIX
seconds (wall clock, UTC), mu and confidence dimensionless.

Observation (vehicle -> service, at most :data:`MAX_OBSERVATION_BYTES` bytes)::

    {"schema": "traction.friction.obs", "version": 1,
     "vehicle_id": "veh-042", "seq": 1718000000123456, "stamp_s": 1718000000.12,
     "road": "A1-north", "start_m": 120.0, "end_m": 121.5, "side": "left",
     "mu": 0.31, "confidence": 0.8}

- ``seq``: per-vehicle sequence number, strictly increasing over the vehicle's life
  (the client uses ``max(last + 1, microseconds since the epoch)``), integer in
  [0, 2**53]. The service refuses ``seq <= last accepted seq`` (``replayed``).
- ``stamp_s``: when the vehicle measured mu; refused when older than the service's
  ``max_observation_age_s`` (``stale``) or ahead of its clock by more than
  ``max_clock_skew_s`` (``future``).
- ``start_m < end_m``, both in [0, :data:`MAX_DISTANCE_M`], span at most
  :data:`MAX_OBSERVATION_SPAN_M`; ``side`` in ``left``/``right``/``both``;
  ``mu`` in :data:`MU_RANGE`; ``confidence`` in (0, 1].

Map and update bodies (service -> vehicle, always inside a signed envelope, see
:mod:`traction_control.cloud.signing`)::

    {"schema": "traction.friction.map" | "traction.friction.update", "version": 1,
     "service_id": "svc-a", "road": "A1-north", "seq": 17, "issued_s": 1718000001.0,
     "cell_m": 0.25, "start_m": 100.0, "end_m": 200.0,
     "left":  [{"start_m": 120.0, "end_m": 121.5, "mu": 0.31, "confidence": 0.55,
                "n_obs": 1, "last_obs_s": 1718000000.12, "valid_until_s": 1718008000.0}],
     "right": []}

``left``/``right`` are runs of equal cells on ``[start_m, end_m)``, ordered and not
overlapping; where no run is given the service knows nothing. ``seq`` is the
service's update counter (a map carries the counter at the time it was read, so a
client can drop older updates). An update carries the full state of every cell in its
``[start_m, end_m)``: it replaces that range.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from typing import Any, Callable, Mapping, TypeVar

from traction_control.cloud.errors import PayloadError
from traction_control.cloud.keys import check_id
from traction_control.friction.map import MU_RANGE

T = TypeVar("T")

SCHEMA_VERSION = 1
OBSERVATION_SCHEMA = "traction.friction.obs"
MAP_SCHEMA = "traction.friction.map"
UPDATE_SCHEMA = "traction.friction.update"

MAX_OBSERVATION_BYTES = 2048
"""An observation is about 250 bytes; anything above this is refused unread."""
MAX_BODY_BYTES = 4 * 1024 * 1024
"""Largest map or update body a client accepts [bytes]."""
MAX_DISTANCE_M = 1.0e7
"""Largest travelled distance on a road [m] (10 000 km)."""
MAX_OBSERVATION_SPAN_M = 50.0
"""Longest stretch one observation may describe [m]."""
MAX_MAP_SPAN_M = 2500.0
"""Longest stretch one map may cover [m]: the service refuses longer queries and the bridge
asks for no more. The densest map over it (a run of its own in every 0.25 m cell on both
wheel tracks) is 2.6 MB, signed 2.9 MB, inside :data:`MAX_BODY_BYTES` (tested); over
5000 m, the limit before 2026-12-14, it was 5.3 MB, which the client refused."""
MAX_SEQ = 2**53
"""Largest sequence number (exactly representable in IEEE doubles, so in any JSON reader)."""
SIDES = ("left", "right", "both")

REFUSAL_REASONS = (
    "malformed",            # not UTF-8 JSON object
    "oversized",            # larger than the limit, not parsed
    "unsupported_version",  # unknown schema name or version
    "missing_field",
    "unknown_field",
    "bad_type",
    "non_finite",           # NaN, Infinity, 1e999
    "out_of_range",
    "key_mismatch",         # road or vehicle in the key differs from the payload
    "stale",                # stamp older than the maximum age
    "future",               # stamp ahead of the service clock
    "replayed",             # seq not above the last accepted one of that vehicle
)
"""Every reason a payload can be refused for; the service counts each one."""


def _refuse_constant(name: str) -> float:
    raise PayloadError("non_finite", f"literal {name} is not allowed")


def _refusing(what: str) -> Callable[[Callable[..., T]], Callable[..., T]]:
    """A parser of untrusted bytes whose every failure is a :class:`PayloadError`: whatever
    else the input provokes in it is refused as ``malformed``."""
    def wrap(parse: Callable[..., T]) -> Callable[..., T]:
        @functools.wraps(parse)
        def parse_refusing(*args: Any, **kwargs: Any) -> T:
            try:
                return parse(*args, **kwargs)
            except PayloadError:
                raise
            except Exception as exc:
                raise PayloadError("malformed", f"{what}: {type(exc).__name__}: "
                                   f"{exc}"[:300]) from None
        return parse_refusing
    return wrap


def load_object(payload: bytes, *, max_bytes: int, what: str) -> dict[str, Any]:
    """Parse a JSON object, refusing oversized, non-UTF-8, non-object and NaN input.

    Args:
        payload: raw bytes as received.
        max_bytes: size limit [bytes]; checked before anything is parsed.
        what: name used in error details.

    Raises:
        PayloadError: ``oversized``, ``malformed`` or ``non_finite``.
    """
    if len(payload) > max_bytes:
        raise PayloadError("oversized", f"{what} has {len(payload)} bytes, limit {max_bytes}")
    try:
        text = payload.decode("utf-8")
        obj = json.loads(text, parse_constant=_refuse_constant)
    except UnicodeDecodeError as exc:
        raise PayloadError("malformed", f"{what} is not UTF-8: {exc.reason}") from None
    except json.JSONDecodeError as exc:
        raise PayloadError("malformed", f"{what} is not JSON: {exc.msg} at {exc.pos}") from None
    except ValueError as exc:  # e.g. an integer past Python's 4300-digit conversion limit
        raise PayloadError("malformed", f"{what} is not usable JSON: {exc}"[:200]) from None
    except RecursionError:
        raise PayloadError("malformed", f"{what} is nested too deeply") from None
    if not isinstance(obj, dict):
        raise PayloadError("malformed", f"{what} must be a JSON object, got {type(obj).__name__}")
    return obj


def check_header(obj: Mapping[str, Any], schema: str, what: str) -> None:
    """Refuse any schema name or version other than ``schema`` / :data:`SCHEMA_VERSION`.

    Raises:
        PayloadError: ``missing_field`` or ``unsupported_version``.
    """
    for name in ("schema", "version"):
        if name not in obj:
            raise PayloadError("missing_field", f"{what}: '{name}' is missing")
    if obj["schema"] != schema or type(obj["version"]) is not int \
            or obj["version"] != SCHEMA_VERSION:
        raise PayloadError("unsupported_version",
                           f"{what}: schema {str(obj['schema'])[:40]!r} version "
                           f"{str(obj['version'])[:20]} is not {schema!r} version {SCHEMA_VERSION}")


def check_fields(obj: Mapping[str, Any], allowed: frozenset[str], what: str) -> None:
    """Refuse unknown and missing fields.

    Raises:
        PayloadError: ``unknown_field`` or ``missing_field``.
    """
    unknown = sorted(set(obj) - allowed)
    if unknown:
        names = [u[:40] for u in unknown[:5]]
        raise PayloadError("unknown_field", f"{what}: unknown field(s) {names}")
    missing = sorted(allowed - set(obj))
    if missing:
        raise PayloadError("missing_field", f"{what}: missing field(s) {missing}")


def number(obj: Mapping[str, Any], name: str, lo: float, hi: float, what: str, *,
           lo_open: bool = False) -> float:
    """A finite number in [lo, hi] (or (lo, hi] with ``lo_open``).

    Raises:
        PayloadError: ``bad_type``, ``non_finite`` or ``out_of_range``.
    """
    value = obj[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise PayloadError("bad_type", f"{what}: {name} must be a number, "
                           f"got {type(value).__name__}")
    try:
        value = float(value)
    except OverflowError:  # an integer beyond the largest double
        raise PayloadError("non_finite", f"{what}: {name} is an integer beyond the largest "
                           "double") from None
    if not math.isfinite(value):
        raise PayloadError("non_finite", f"{what}: {name}={value} is not finite")
    if value < lo or value > hi or (lo_open and value == lo):
        left = "(" if lo_open else "["
        raise PayloadError("out_of_range", f"{what}: {name}={value} outside {left}{lo}, {hi}]")
    return value


def integer(obj: Mapping[str, Any], name: str, lo: int, hi: int, what: str) -> int:
    """An integer (JSON number without fraction) in [lo, hi].

    Raises:
        PayloadError: ``bad_type`` or ``out_of_range``.
    """
    value = obj[name]
    if type(value) is not int:
        raise PayloadError("bad_type", f"{what}: {name} must be an integer, "
                           f"got {type(value).__name__}")
    if not lo <= value <= hi:
        raise PayloadError("out_of_range", f"{what}: {name}={value} outside [{lo}, {hi}]")
    return value


@dataclasses.dataclass(frozen=True)
class Observation:
    """One friction observation of one vehicle.

    Attributes:
        vehicle_id: who observed (matches the key's ``<vehicle>``).
        seq: per-vehicle sequence number, strictly increasing [-].
        stamp_s: time of the measurement [s, UNIX].
        road: road identifier (matches the key's ``<road>``).
        start_m, end_m: the stretch observed, [start_m, end_m) [m].
        side: ``left``, ``right`` or ``both`` wheel tracks.
        mu: tyre-road friction coefficient [-].
        confidence: the vehicle's confidence in ``mu``, (0, 1] [-].
    """

    vehicle_id: str
    seq: int
    stamp_s: float
    road: str
    start_m: float
    end_m: float
    side: str
    mu: float
    confidence: float

    def to_json(self) -> bytes:
        """The observation as its versioned JSON payload (raises if out of range)."""
        body = {"schema": OBSERVATION_SCHEMA, "version": SCHEMA_VERSION,
                **dataclasses.asdict(self)}
        payload = json.dumps(body, allow_nan=False, separators=(",", ":")).encode()
        parse_observation(payload)  # refuse to send what the service would refuse
        return payload


_OBSERVATION_FIELDS = frozenset({"schema", "version"}
                                | {f.name for f in dataclasses.fields(Observation)})


@_refusing("observation")
def parse_observation(payload: bytes) -> Observation:
    """Parse and range-check one observation payload (freshness and replay not included).

    Raises:
        PayloadError: with the first reason found.
    """
    what = "observation"
    obj = load_object(payload, max_bytes=MAX_OBSERVATION_BYTES, what=what)
    check_header(obj, OBSERVATION_SCHEMA, what)
    check_fields(obj, _OBSERVATION_FIELDS, what)
    vehicle_id = check_id(obj["vehicle_id"], "vehicle_id")
    road = check_id(obj["road"], "road")
    seq = integer(obj, "seq", 0, MAX_SEQ, what)
    stamp_s = number(obj, "stamp_s", 0.0, 1.0e11, what)
    start_m = number(obj, "start_m", 0.0, MAX_DISTANCE_M, what)
    end_m = number(obj, "end_m", 0.0, MAX_DISTANCE_M, what)
    if not end_m > start_m:
        raise PayloadError("out_of_range", f"{what}: end_m={end_m} must exceed start_m={start_m}")
    if end_m - start_m > MAX_OBSERVATION_SPAN_M:
        raise PayloadError("out_of_range", f"{what}: span {end_m - start_m} m exceeds "
                           f"{MAX_OBSERVATION_SPAN_M} m")
    side = obj["side"]
    if not isinstance(side, str):
        raise PayloadError("bad_type", f"{what}: side must be a string")
    if side not in SIDES:
        raise PayloadError("out_of_range", f"{what}: side={side[:20]!r} not one of {SIDES}")
    mu = number(obj, "mu", MU_RANGE[0], MU_RANGE[1], what)
    confidence = number(obj, "confidence", 0.0, 1.0, what, lo_open=True)
    return Observation(vehicle_id=vehicle_id, seq=seq, stamp_s=stamp_s, road=road,
                       start_m=start_m, end_m=end_m, side=side, mu=mu, confidence=confidence)


def check_freshness(obs: Observation, *, now_s: float, max_age_s: float,
                    max_skew_s: float) -> None:
    """Refuse observations measured too long ago or in the future.

    Args:
        now_s: the service clock [s, UNIX].
        max_age_s: oldest accepted observation age [s].
        max_skew_s: how far ahead of ``now_s`` a stamp may be [s].

    Raises:
        PayloadError: ``stale`` or ``future``.
    """
    age = now_s - obs.stamp_s
    if age > max_age_s:
        raise PayloadError("stale", f"observation of {obs.vehicle_id} seq {obs.seq} is "
                           f"{age:.1f} s old, limit {max_age_s} s")
    if -age > max_skew_s:
        raise PayloadError("future", f"observation of {obs.vehicle_id} seq {obs.seq} is "
                           f"{-age:.1f} s ahead of the service clock, limit {max_skew_s} s")


@dataclasses.dataclass(frozen=True)
class SideRun:
    """A run of equal cells on one wheel track.

    Attributes:
        start_m, end_m: [start_m, end_m) [m].
        mu: fused friction coefficient [-].
        confidence: fused confidence in [0, 1] at ``issued_s`` [-].
        n_obs: smallest number of observations fused into a cell of the run [-].
        last_obs_s: oldest "last observation" time among the run's cells [s, UNIX].
        valid_until_s: when the knowledge has decayed below the service's forget
            threshold [s, UNIX].
    """

    start_m: float
    end_m: float
    mu: float
    confidence: float
    n_obs: int
    last_obs_s: float
    valid_until_s: float


@dataclasses.dataclass(frozen=True)
class MapBody:
    """A validated map or update body.

    Attributes:
        kind: ``map`` or ``update``.
        service_id: the service that issued it.
        road: the road it describes.
        seq: the service's update counter [-].
        issued_s: when it was issued [s, UNIX].
        cell_m: the service's cell size [m].
        start_m, end_m: the range covered [m].
        left, right: runs per wheel track.
    """

    kind: str
    service_id: str
    road: str
    seq: int
    issued_s: float
    cell_m: float
    start_m: float
    end_m: float
    left: tuple[SideRun, ...]
    right: tuple[SideRun, ...]

    def to_dict(self) -> dict[str, Any]:
        """The body as a JSON-ready dictionary with its schema header."""
        out: dict[str, Any] = {"schema": MAP_SCHEMA if self.kind == "map" else UPDATE_SCHEMA,
                               "version": SCHEMA_VERSION}
        for f in dataclasses.fields(self):
            if f.name == "kind":
                continue
            value = getattr(self, f.name)
            out[f.name] = [dataclasses.asdict(r) for r in value] if f.name in ("left", "right") \
                else value
        return out

    def to_json(self) -> bytes:
        """Canonical compact JSON bytes of :meth:`to_dict`."""
        return json.dumps(self.to_dict(), allow_nan=False, separators=(",", ":"),
                          sort_keys=True).encode()


_BODY_FIELDS = frozenset({"schema", "version"} | {f.name for f in dataclasses.fields(MapBody)}
                         - {"kind"})
_RUN_FIELDS = frozenset(f.name for f in dataclasses.fields(SideRun))


@_refusing("map body")
def parse_map_body(payload: bytes, *, kind: str) -> MapBody:
    """Parse and validate a map (``kind="map"``) or update (``kind="update"``) body.

    Raises:
        PayloadError: with the first reason found.
    """
    what = f"friction {kind}"
    obj = load_object(payload, max_bytes=MAX_BODY_BYTES, what=what)
    check_header(obj, MAP_SCHEMA if kind == "map" else UPDATE_SCHEMA, what)
    check_fields(obj, _BODY_FIELDS, what)
    service_id = check_id(obj["service_id"], "service_id")
    road = check_id(obj["road"], "road")
    seq = integer(obj, "seq", 0, MAX_SEQ, what)
    issued_s = number(obj, "issued_s", 0.0, 1.0e11, what)
    cell_m = number(obj, "cell_m", 0.0, 100.0, what, lo_open=True)
    start_m = number(obj, "start_m", 0.0, MAX_DISTANCE_M, what)
    end_m = number(obj, "end_m", 0.0, MAX_DISTANCE_M, what)
    if not end_m > start_m:
        raise PayloadError("out_of_range", f"{what}: end_m={end_m} must exceed start_m={start_m}")
    sides = []
    for side in ("left", "right"):
        rows = obj[side]
        if not isinstance(rows, list):
            raise PayloadError("bad_type", f"{what}: {side} must be a list")
        runs: list[SideRun] = []
        previous_end = start_m
        for i, row in enumerate(rows):
            where = f"{what} {side}[{i}]"
            if not isinstance(row, dict):
                raise PayloadError("bad_type", f"{where} must be an object")
            check_fields(row, _RUN_FIELDS, where)
            run = SideRun(
                start_m=number(row, "start_m", previous_end, end_m, where),
                end_m=number(row, "end_m", 0.0, end_m, where),
                mu=number(row, "mu", MU_RANGE[0], MU_RANGE[1], where),
                confidence=number(row, "confidence", 0.0, 1.0, where),
                n_obs=integer(row, "n_obs", 1, MAX_SEQ, where),
                last_obs_s=number(row, "last_obs_s", 0.0, 1.0e11, where),
                valid_until_s=number(row, "valid_until_s", 0.0, 1.0e12, where))
            if not run.end_m > run.start_m:
                raise PayloadError("out_of_range", f"{where}: end_m={run.end_m} must exceed "
                                   f"start_m={run.start_m}")
            previous_end = run.end_m
            runs.append(run)
        sides.append(tuple(runs))
    return MapBody(kind=kind, service_id=service_id, road=road, seq=seq, issued_s=issued_s,
                   cell_m=cell_m, start_m=start_m, end_m=end_m, left=sides[0], right=sides[1])
