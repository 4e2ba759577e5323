"""What a vehicle reports to the cloud: friction observations per road cell and side.

Confident on-board estimates (:mod:`traction_control.estimation.friction_estimator`) are
averaged per cell of ``cell_m`` and wheel track, confidence-weighted. Where the wheels
hit a slippery patch unprepared, the first stretch is a violent spin-up in which the
torque balance cannot be trusted, so no confident estimate exists there; yet the patch
starts where the wheel first slipped beyond its reference. The builder therefore
remembers each spin onset and, when a confident estimate follows within
``onset_reach_m`` that is at least ``drop_mu`` below the friction assumed at the onset,
fills the cells from the onset to that estimate with it, at ``onset_confidence``.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from typing import Callable

from traction_control.estimation.friction_estimator import FrictionEstimate

SIDES = ("left", "right")


@dataclasses.dataclass(frozen=True)
class Observation:
    """One cell's observation: [start_m, end_m) on one wheel track, as measured at
    ``stamp_s`` (the newest estimate in it, on the clock the builder was given) [s]."""

    start_m: float
    end_m: float
    side: str
    mu: float
    confidence: float
    stamp_s: float


class ObservationBuilder:
    """Collects estimates and spin onsets during a drive; yields observations.

    Args:
        cell_m: cell length [m] (the cloud service's cell size).
        min_confidence: estimates below this are ignored [-].
        min_samples: cells with fewer confident samples are not reported.
        onset_margin: slip above reference by this much marks a spin onset [-].
        onset_reach_m: how far after an onset a confident estimate may explain it [m].
        drop_mu: how much lower than assumed that estimate must be [-].
        onset_confidence: confidence of the cells filled back to the onset [-].
        min_speed_mps: no onset below this vehicle speed, where the slip ratio is
            ill-defined (a launch slips) [m/s].
    """

    def __init__(self, cell_m: float = 0.25, min_confidence: float = 0.5, min_samples: int = 2,
                 onset_margin: float = 0.05, onset_reach_m: float = 3.0, drop_mu: float = 0.2,
                 onset_confidence: float = 0.6, min_speed_mps: float = 1.0) -> None:
        self.cell_m = cell_m
        self.min_confidence = min_confidence
        self.min_samples = min_samples
        self.onset_margin = onset_margin
        self.onset_reach_m = onset_reach_m
        self.drop_mu = drop_mu
        self.onset_confidence = onset_confidence
        self.min_speed_mps = min_speed_mps
        # per cell and side: (mu, confidence, time) of each confident estimate
        self._cells: dict[tuple[int, str], list[tuple[float, float, float]]] = (
            collections.defaultdict(list))
        # per side: (position, assumed mu) or None
        self._onsets: list[list[tuple[float, float] | None]] = [[None], [None]]
        self._filled: dict[tuple[int, str], tuple[float, float, float]] = {}

    def add(self, estimates: tuple[FrictionEstimate, FrictionEstimate],
            slip_ratio: tuple[float, float], sigma_ref: tuple[float, float],
            mu_assumed: tuple[float, float], speed_mps: float, time_s: float) -> None:
        """One step: the two wheels' estimates, measured slip, reference, assumed mu, the
        vehicle speed [m/s] and when it was measured [s] (the cloud's clock: UNIX time)."""
        for side, est in enumerate(estimates):
            onset = self._onsets[side][0]
            if onset is None and slip_ratio[side] > sigma_ref[side] + self.onset_margin \
                    and est.position_m >= 0.0 and speed_mps >= self.min_speed_mps:
                self._onsets[side][0] = (est.position_m, mu_assumed[side])
                onset = self._onsets[side][0]
            if onset is not None and est.position_m - onset[0] > self.onset_reach_m:
                self._onsets[side][0] = onset = None
            if not (est.confidence >= self.min_confidence and math.isfinite(est.mu)
                    and est.position_m >= 0.0):
                continue
            self._cells[(self._cell(est.position_m), SIDES[side])].append(
                (est.mu, est.confidence, time_s))
            if onset is not None:
                if est.mu <= onset[1] - self.drop_mu:
                    for cell in range(self._cell(onset[0]), self._cell(est.position_m)):
                        self._filled.setdefault((cell, SIDES[side]),
                                                (est.mu, self.onset_confidence, time_s))
                self._onsets[side][0] = None

    def _cell(self, position_m: float) -> int:
        return int(position_m // self.cell_m)

    def cell_count(self) -> int:
        """Cells (per side) holding estimates or a fill-back, reported or not."""
        return len(self._cells.keys() | self._filled.keys())

    def take_before(self, limit_m: float) -> list[Observation]:
        """The observations of the cells that end at or before ``limit_m`` [m], which the
        builder then forgets (what a drive leaves behind is reported once and not kept)."""
        def behind(key: tuple[int, str]) -> bool:
            return (key[0] + 1) * self.cell_m <= limit_m
        out = self.observations(behind)
        for store in (self._cells, self._filled):
            for key in [k for k in store if behind(k)]:
                del store[key]
        return out

    def observations(self, select: Callable[[tuple[int, str]], bool] | None = None
                     ) -> list[Observation]:
        """Observations of the cells with enough confident samples, and the filled ones
        (those whose (cell, side) key ``select`` admits, if given)."""
        out: dict[tuple[int, str], Observation] = {}
        for (cell, side), (mu, conf, time_s) in self._filled.items():
            if select is not None and not select((cell, side)):
                continue
            out[(cell, side)] = Observation(cell * self.cell_m, (cell + 1) * self.cell_m, side,
                                            round(mu, 4), conf, time_s)
        for (cell, side), samples in self._cells.items():
            if len(samples) < self.min_samples or (select is not None
                                                   and not select((cell, side))):
                continue
            weight = sum(c for _, c, _ in samples)
            mu = sum(m * c for m, c, _ in samples) / weight
            out[(cell, side)] = Observation(cell * self.cell_m, (cell + 1) * self.cell_m, side,
                                            round(mu, 4), round(min(1.0, weight / len(samples)), 4),
                                            max(t for _, _, t in samples))
        return [out[key] for key in sorted(out)]
