"""Which friction the controller may trust: V2X map, file map and what the wheels feel.

Rules (issue 5), evaluated at every control step:

* the V2X map overrides the file map where it has segments; a V2X map older than
  ``map_validity_s`` since it was received, or received while the link has been
  silent for ``link_timeout_s``, is dropped (its stretch falls back to the file map or
  to "unknown");
* a confident on-board estimate (:mod:`traction_control.estimation.friction_estimator`)
  that differs from the map under the wheel by more than ``contradiction_mu`` marks the
  map as contradicted from there on for ``distrust_length_m`` of road;
* the preview is allowed only while the V2X map (when one is expected) is fresh, the
  link is up and no stretch of the horizon ahead is contradicted; otherwise the
  controller runs in current-mu (non-preview) mode, with the reason given. Friction that
  is merely unknown ahead does not refuse the preview: the sampler fills it with mu now,
  so a vehicle that knows only a patch still sees the patch coming;
* mu "now" for current-mu mode: a recent confident on-board estimate, else the map
  under the wheels, else ``unknown_mu``.

The arbiter holds no ROS types; ``friction_map_server`` wraps it and the in-process fleet
uses it directly.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np

from traction_control.friction.map import FrictionMap, FrictionSegment
from traction_control.params import bounded, register


@register
@dataclasses.dataclass(frozen=True)
class ArbiterSettings:
    """Thresholds of the rules above."""

    map_validity_s: float = bounded(0.1, 86400.0, "V2X map validity after receipt [s]")
    link_timeout_s: float = bounded(0.01, 600.0, "silence after which the link is down [s]")
    contradiction_mu: float = bounded(0.01, 1.5, "|mu_map - mu_wheels| that contradicts [-]")
    contradiction_confidence: float = bounded(0.0, 1.0, "estimates this confident count [-]")
    distrust_length_m: float = bounded(0.0, 1e4, "road distrusted after a contradiction [m]")
    estimate_hold_s: float = bounded(0.0, 60.0, "how long an estimate stands for mu now [s]")
    unknown_mu: float = bounded(0.05, 1.5, "mu assumed where nothing is known [-]")


DEFAULT_SETTINGS = ArbiterSettings(map_validity_s=300.0, link_timeout_s=1.0,
                                   contradiction_mu=0.15, contradiction_confidence=0.5,
                                   distrust_length_m=20.0, estimate_hold_s=1.0, unknown_mu=1.0)


@dataclasses.dataclass(frozen=True)
class Arbitration:
    """The arbiter's answer for one step.

    Attributes:
        friction_map: the merged map to sample (NaN where unknown).
        preview_ok: whether mu ahead may be used.
        mu_now: friction under the wheels for current-mu mode, left/right [-].
        reason: why the preview is refused ("" when allowed).
        source: "v2x", "file", "mixed" or "none".
    """

    friction_map: FrictionMap
    preview_ok: bool
    mu_now: np.ndarray
    reason: str
    source: str


class FrictionArbiter:
    """Merges and polices the friction sources.

    Args:
        settings: thresholds.
        file_map: the map from a file (may be None).
        v2x_expected: whether a V2X link is part of the set-up (its silence then matters).
        link_clock: the clock the link's liveness is judged on [s] (``link_timeout_s`` of
            silence); None: the vehicle clock every call passes as ``now_s``. A node on
            simulated time passes the wall clock here: the bridge's heartbeat runs on it,
            and a simulation faster than real time would otherwise hear the link fall
            silent.
    """

    def __init__(self, settings: ArbiterSettings = DEFAULT_SETTINGS,
                 file_map: FrictionMap | None = None, v2x_expected: bool = False,
                 link_clock: Callable[[], float] | None = None) -> None:
        self.settings = settings
        self.file_map = file_map
        self.v2x_expected = v2x_expected
        self._link_clock = link_clock
        self._v2x: FrictionMap | None = None
        self._v2x_received_s = -math.inf
        self._last_heard_s = -math.inf
        self._distrust: list[tuple[float, float]] = []  # contradicted road [start, end)
        self._estimate: tuple[float, np.ndarray] | None = None  # (time, mu left/right)
        self.contradictions = 0
        # the last merge and what it was made of: (file map, V2X map or None, map); the maps
        # are immutable, so it stands until a source is replaced or the V2X map goes stale
        self._merge: tuple[FrictionMap | None, FrictionMap | None, FrictionMap] | None = None

    # ---------------------------------------------------------------- inputs
    def set_v2x_map(self, fmap: FrictionMap, now_s: float) -> None:
        """A verified V2X map arrived at ``now_s`` [s] (vehicle clock)."""
        self._v2x = fmap
        self._v2x_received_s = now_s
        self._last_heard_s = self._link_now(now_s)

    def heard_from_link(self, now_s: float) -> None:
        """The bridge reports the link alive (a heartbeat or any update) at ``now_s``."""
        self._last_heard_s = self._link_now(now_s)

    def _link_now(self, now_s: float) -> float:
        return self._link_clock() if self._link_clock is not None else now_s

    def observe(self, now_s: float, position_m: float, mu: tuple[float, float],
                confidence: tuple[float, float]) -> None:
        """An on-board estimate per side; confident ones may contradict the map."""
        s = self.settings
        trusted = [c >= s.contradiction_confidence and math.isfinite(m)
                   for m, c in zip(mu, confidence, strict=True)]
        if not any(trusted):
            return
        held = self._estimate[1].copy() if self._estimate else np.full(2, np.nan)
        for side in (0, 1):
            if trusted[side]:
                held[side] = mu[side]
        self._estimate = (now_s, held)
        merged = self._merged(now_s)
        under = merged.sample(position_m)[:, 0]
        for side in (0, 1):
            if trusted[side] and math.isfinite(under[side]) \
                    and abs(under[side] - mu[side]) > s.contradiction_mu:
                self._distrust.append((position_m, position_m + s.distrust_length_m))
                self.contradictions += 1
                break

    # ---------------------------------------------------------------- output
    def link_up(self, now_s: float) -> bool:
        """True unless a V2X link is expected and has been silent too long."""
        return (not self.v2x_expected
                or self._link_now(now_s) - self._last_heard_s <= self.settings.link_timeout_s)

    def v2x_fresh(self, now_s: float) -> bool:
        """True when a V2X map is held, fresh and the link is up."""
        return (self._v2x is not None and self.link_up(now_s)
                and now_s - self._v2x_received_s <= self.settings.map_validity_s)

    def _merged(self, now_s: float) -> FrictionMap:
        """The file map with the V2X map laid over it while that is fresh (made again only
        when one of them changes: rebuilding it took 30 % of the map server's CPU)."""
        v2x = self._v2x if self.v2x_fresh(now_s) else None
        if self._merge is not None and self._merge[0] is self.file_map \
                and self._merge[1] is v2x:
            return self._merge[2]
        base = list(self.file_map.segments) if self.file_map else []
        default = self.file_map.default_mu if self.file_map else math.nan
        merged = FrictionMap(base, default_mu=default)
        if v2x is not None:
            merged = overlay(merged, v2x)
        self._merge = (self.file_map, v2x, merged)
        return merged

    def arbitrate(self, now_s: float, position_m: float, reach_m: float) -> Arbitration:
        """The map, preview permission and mu now for the stretch [S, S + reach_m]."""
        s = self.settings
        merged = self._merged(now_s)
        self._distrust = [(a, b) for a, b in self._distrust if b > position_m]
        reasons = []
        if self.v2x_expected and not self.link_up(now_s):
            reasons.append("V2X link down")
        elif self.v2x_expected and self._v2x is not None and not self.v2x_fresh(now_s):
            reasons.append("V2X map stale")
        elif self.v2x_expected and self._v2x is None:
            reasons.append("no V2X map yet")
        if self._distrust and any(
                a <= x < b for x in np.linspace(position_m, position_m + max(reach_m, 0.0), 16)
                for a, b in self._distrust):
            reasons.append("map contradicted by the wheels")
        under = merged.sample(position_m)[:, 0]
        mu_now = np.where(np.isnan(under), s.unknown_mu, under)
        if self._estimate is not None and now_s - self._estimate[0] <= s.estimate_hold_s:
            mu_now = np.where(np.isnan(self._estimate[1]), mu_now, self._estimate[1])
        has_v2x = self.v2x_fresh(now_s)
        source = ("mixed" if has_v2x and self.file_map else "v2x" if has_v2x
                  else "file" if self.file_map else "none")
        return Arbitration(friction_map=merged, preview_ok=not reasons, mu_now=mu_now,
                           reason="; ".join(reasons), source=source)


def overlay(base: FrictionMap, top: FrictionMap) -> FrictionMap:
    """``top``'s segments over ``base``'s: base is cut where top has a segment."""
    cuts = [(seg.start_m, seg.end_m) for seg in top.segments]
    pieces: list[FrictionSegment] = []
    for seg in base.segments:
        parts = [(seg.start_m, seg.end_m)]
        for a, b in cuts:
            parts = [piece for lo, hi in parts
                     for piece in ((lo, min(hi, a)), (max(lo, b), hi)) if piece[1] > piece[0]]
        pieces += [dataclasses.replace(seg, start_m=lo, end_m=hi) for lo, hi in parts]
    segments = sorted(pieces + list(top.segments), key=lambda seg: seg.start_m)
    default = top.default_mu if not math.isnan(top.default_mu) else base.default_mu
    return FrictionMap(segments, default_mu=default)
