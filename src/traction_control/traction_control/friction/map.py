"""A map of the tyre-road friction coefficient against travelled distance, per side.

The road is a sequence of segments ``[start_m, end_m)`` with mu under the left and
right wheels, a confidence, a source and a validity time; between and beyond the
segments the map returns ``default_mu`` (NaN meaning "unknown"). The map is
immutable; sampling is vectorised.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Iterable, Sequence

import numpy as np

from traction_control.errors import FrictionMapError

MU_RANGE = (0.0, 1.5)


@dataclasses.dataclass(frozen=True)
class FrictionSegment:
    """One stretch of road [start_m, end_m) with its friction.

    Attributes:
        start_m, end_m: travelled distance range [m].
        mu_left, mu_right: friction coefficient under each wheel track [-].
        confidence: 0 (guess) .. 1 (certain) [-].
        source: where the value comes from (``file``, ``v2x``, ``onboard``).
        valid_until_s: time after which the value is stale [s]; inf = always valid.
    """

    start_m: float
    end_m: float
    mu_left: float
    mu_right: float
    confidence: float = 1.0
    source: str = "file"
    valid_until_s: float = math.inf


class FrictionMap:
    """An ordered, non-overlapping set of :class:`FrictionSegment`.

    Raises:
        FrictionMapError: naming the segment and the field that is out of range.
    """

    def __init__(self, segments: Iterable[FrictionSegment], default_mu: float = math.nan) -> None:
        self.segments: tuple[FrictionSegment, ...] = tuple(segments)
        self.default_mu = float(default_mu)
        _validate(self.segments, self.default_mu)
        self._starts = np.array([s.start_m for s in self.segments], dtype=float)
        self._ends = np.array([s.end_m for s in self.segments], dtype=float)
        # the road as intervals between consecutive segment edges: column j of _table
        # holds mu on [_edges[j-1], _edges[j]) (default_mu in gaps and beyond), so one
        # searchsorted finds every sample
        self._edges = np.unique(np.concatenate([self._starts, self._ends]))
        self._table = np.full((2, self._edges.size + 1), self.default_mu)
        for seg in self.segments:
            first = int(np.searchsorted(self._edges, seg.start_m)) + 1
            last = int(np.searchsorted(self._edges, seg.end_m))
            self._table[0, first:last + 1] = seg.mu_left
            self._table[1, first:last + 1] = seg.mu_right

    @classmethod
    def uniform(cls, mu: float, length_m: float = 1e6) -> "FrictionMap":
        """A map with one friction everywhere on [0, length_m)."""
        return cls([FrictionSegment(0.0, length_m, mu, mu)], default_mu=mu)

    def sample(self, distance_m: Any) -> np.ndarray:
        """mu [-] at the given distances, shape (2, n): row 0 left, row 1 right."""
        d = np.asarray(distance_m, dtype=float).reshape(-1)
        return self._table[:, np.searchsorted(self._edges, d, side="right")]

    def segment_at(self, distance_m: float) -> FrictionSegment | None:
        """The segment containing ``distance_m``, or None."""
        idx = int(np.searchsorted(self._starts, distance_m, side="right")) - 1
        if idx >= 0 and distance_m < self._ends[idx]:
            return self.segments[idx]
        return None

    def to_dicts(self) -> list[dict[str, Any]]:
        """The segments as plain dictionaries (for YAML/JSON)."""
        return [dataclasses.asdict(s) for s in self.segments]

    @classmethod
    def from_dicts(cls, rows: Sequence[Any], default_mu: float = math.nan,
                   where: str = "friction map") -> "FrictionMap":
        """Build from dictionaries with the :class:`FrictionSegment` field names."""
        if not isinstance(rows, Sequence) or isinstance(rows, (str, bytes)):
            raise FrictionMapError(f"{where}: expected a list of segments")
        names = {f.name for f in dataclasses.fields(FrictionSegment)}
        segments = []
        for i, row in enumerate(rows):
            if not isinstance(row, dict):
                raise FrictionMapError(f"{where} segment {i}: expected a mapping")
            unknown = sorted(set(row) - names)
            if unknown:
                raise FrictionMapError(f"{where} segment {i}: unknown key(s) {unknown}")
            missing = sorted({"start_m", "end_m", "mu_left", "mu_right"} - set(row))
            if missing:
                raise FrictionMapError(f"{where} segment {i}: missing {missing}")
            try:
                values: dict[str, Any] = {k: (v if k == "source" else float(v))
                                          for k, v in row.items()}
                segments.append(FrictionSegment(**values))
            except (TypeError, ValueError):
                raise FrictionMapError(f"{where} segment {i}: values must be numbers") from None
        return cls(segments, default_mu)


def _validate(segments: Sequence[FrictionSegment], default_mu: float) -> None:
    lo, hi = MU_RANGE
    if not (math.isnan(default_mu) or lo <= default_mu <= hi):
        raise FrictionMapError(f"friction map: default_mu={default_mu} outside [{lo}, {hi}]")
    previous_end = -math.inf
    for i, seg in enumerate(segments):
        for name in ("start_m", "end_m", "mu_left", "mu_right", "confidence"):
            if not math.isfinite(getattr(seg, name)):
                raise FrictionMapError(f"friction map segment {i}: {name}={getattr(seg, name)} "
                                       "is not finite")
        if math.isnan(seg.valid_until_s):
            raise FrictionMapError(f"friction map segment {i}: valid_until_s is NaN")
        if not seg.end_m > seg.start_m:
            raise FrictionMapError(f"friction map segment {i}: end_m={seg.end_m} must exceed "
                                   f"start_m={seg.start_m}")
        if seg.start_m < previous_end:
            raise FrictionMapError(f"friction map segment {i}: start_m={seg.start_m} overlaps the "
                                   f"previous segment ending at {previous_end}")
        for name in ("mu_left", "mu_right"):
            value = getattr(seg, name)
            if not lo <= value <= hi:
                raise FrictionMapError(f"friction map segment {i}: {name}={value} outside "
                                       f"[{lo}, {hi}]")
        if not 0.0 <= seg.confidence <= 1.0:
            raise FrictionMapError(f"friction map segment {i}: confidence={seg.confidence} "
                                   "outside [0, 1]")
        previous_end = seg.end_m
