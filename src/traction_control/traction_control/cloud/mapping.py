"""From the service's per-side runs to the core's :class:`FrictionMap`, and live updates.

A :class:`FrictionSegment` needs mu on both wheel tracks. Where the cloud knows both,
the segment carries both, ``confidence`` = the smaller of the two, ``valid_until_s``
(UNIX seconds, the service clock) = the earlier, ``source = "v2x"``. Where it knows
only one side the stretch is left out by default (unknown stays unknown: the preview
then falls back to mu under the wheels); ``one_sided="copy"`` uses the known side for
both, with its confidence halved. Adjacent segments with equal values are merged.
"""

from __future__ import annotations

import bisect
import dataclasses
import itertools

from traction_control.cloud.errors import MapRejectedError
from traction_control.cloud.schema import MapBody, SideRun
from traction_control.friction.map import FrictionMap, FrictionSegment

ONE_SIDED = ("omit", "copy")


def _covering(runs: tuple[SideRun, ...], starts: list[float], a: float,
              b: float) -> SideRun | None:
    """The run holding [a, b), from ``runs`` sorted by start and not overlapping (as the
    schema has them) and their ``starts``; by bisection (a dense map has 20 000 runs)."""
    i = bisect.bisect_right(starts, a) - 1
    if i >= 0 and runs[i].start_m <= a and b <= runs[i].end_m:
        return runs[i]
    return None


def runs_to_friction_map(left: tuple[SideRun, ...], right: tuple[SideRun, ...], *,
                         one_sided: str = "omit") -> FrictionMap:
    """Combine left and right runs into a :class:`FrictionMap` (see the module docstring).

    Raises:
        MapRejectedError: ``one_sided`` is not ``omit`` or ``copy``.
    """
    if one_sided not in ONE_SIDED:
        raise MapRejectedError(f"one_sided={one_sided!r} not one of {ONE_SIDED}")
    edges = sorted({r.start_m for r in left + right} | {r.end_m for r in left + right})
    lstarts, rstarts = [r.start_m for r in left], [r.start_m for r in right]
    segments: list[FrictionSegment] = []
    for a, b in itertools.pairwise(edges):
        lrun, rrun = _covering(left, lstarts, a, b), _covering(right, rstarts, a, b)
        if lrun is not None and rrun is not None:
            seg = FrictionSegment(a, b, lrun.mu, rrun.mu, min(lrun.confidence, rrun.confidence),
                                  "v2x", min(lrun.valid_until_s, rrun.valid_until_s))
        elif one_sided == "copy" and (run := lrun if lrun is not None else rrun) is not None:
            seg = FrictionSegment(a, b, run.mu, run.mu, 0.5 * run.confidence, "v2x",
                                  run.valid_until_s)
        else:
            continue
        prev = segments[-1] if segments else None
        if prev is not None and prev.end_m == seg.start_m and \
                dataclasses.replace(prev, start_m=0.0, end_m=0.0) == \
                dataclasses.replace(seg, start_m=0.0, end_m=0.0):
            segments[-1] = dataclasses.replace(prev, end_m=seg.end_m)
        else:
            segments.append(seg)
    return FrictionMap(segments)


def _replace(runs: tuple[SideRun, ...], start_m: float, end_m: float,
             new: tuple[SideRun, ...]) -> tuple[SideRun, ...]:
    kept: list[SideRun] = []
    for run in runs:
        if run.end_m <= start_m or run.start_m >= end_m:
            kept.append(run)
            continue
        if run.start_m < start_m:
            kept.append(dataclasses.replace(run, end_m=start_m))
        if run.end_m > end_m:
            kept.append(dataclasses.replace(run, start_m=end_m))
    return tuple(sorted(kept + list(new), key=lambda r: r.start_m))


class RoadView:
    """A vehicle's view of one road: a fetched map kept current by updates.

    Args:
        body: a verified map body.
    """

    def __init__(self, body: MapBody) -> None:
        self.road = body.road
        self.service_id = body.service_id
        self.seq = body.seq
        self.left = body.left
        self.right = body.right

    def apply(self, update: MapBody) -> bool:
        """Apply a verified update; returns False when it is older than the view.

        Raises:
            MapRejectedError: the update is for another road or service.
        """
        if update.road != self.road or update.service_id != self.service_id:
            raise MapRejectedError(f"update for {update.service_id}/{update.road} applied to "
                                   f"the view of {self.service_id}/{self.road}")
        if update.seq <= self.seq:
            return False
        self.left = _replace(self.left, update.start_m, update.end_m, update.left)
        self.right = _replace(self.right, update.start_m, update.end_m, update.right)
        self.seq = update.seq
        return True

    def friction_map(self, *, one_sided: str = "omit") -> FrictionMap:
        """The current view as a :class:`FrictionMap`."""
        return runs_to_friction_map(self.left, self.right, one_sided=one_sided)
