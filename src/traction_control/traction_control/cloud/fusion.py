"""How observations become cell values: a confidence- and age-weighted mean that decays.

Cells: a road is cut into cells ``[i * cell_m, (i + 1) * cell_m)`` per wheel track.
The default ``cell_m = 0.25 m``: the paper's preview horizon is 250 ms (N = 10 at
Ts = 25 ms), which at 10-50 km/h covers 0.7-3.5 m, so even at 10 km/h the horizon spans
about three cells; and the edge of a friction step (the paper's experiment) is placed
within +-0.125 m, i.e. 45 ms of travel at 10 km/h (under two 25 ms control steps) and
9 ms at 50 km/h (under one). Finer cells would resolve less than vehicle positioning
(and the observation's own distance range) can.

Each cell holds ``mu``, an evidence weight ``w`` valid at time ``w_at_s``, the number of
observations ``n_obs`` and the time of the newest observation ``last_obs_s``.
With ``h`` the half-life [s]:

- decay: ``w(t) = w * 2 ** (-(t - w_at_s) / h)``;
- observation weight at receipt time ``t``:
  ``w_obs = confidence * 2 ** (-(t - stamp_s) / h) * overlap / cell_m``
  (``overlap``: length of the observed stretch inside the cell [m]);
- fusion: ``mu' = (w(t) mu + w_obs mu_obs) / (w(t) + w_obs)``,
  ``w' = min(w(t) + w_obs, w_max)``, ``w_at_s' = t``;
- served confidence: ``1 - exp(-w(t))`` (one fresh observation of confidence 1 gives
  0.63, ``w_max = 4`` gives 0.98);
- forgetting: a cell whose ``w(t)`` is below ``w_min`` is not served and is deleted;
  ``valid_until_s = w_at_s + h log2(w / w_min)`` is when that happens.

The cap ``w_max`` bounds the inertia of the map: when the road changes (rain, ice), a
run of new observations takes over after about ``w_max`` of them instead of being
outvoted by a long history.
"""

from __future__ import annotations

import dataclasses
import math

from traction_control.cloud.errors import CloudConfigError


@dataclasses.dataclass(frozen=True)
class FusionParams:
    """Parameters of the fusion rule.

    Attributes:
        cell_m: cell length [m].
        half_life_s: half-life of the evidence weight [s].
        w_max: largest evidence weight a cell can hold [-].
        w_min: weight below which a cell is forgotten [-].
    """

    cell_m: float = 0.25
    half_life_s: float = 1800.0
    w_max: float = 4.0
    w_min: float = 0.05

    def __post_init__(self) -> None:
        checks = [("cell_m", self.cell_m, 0.01, 100.0), ("half_life_s", self.half_life_s, 1.0, 1e9),
                  ("w_max", self.w_max, 0.1, 1e6), ("w_min", self.w_min, 1e-6, 1.0)]
        for name, value, lo, hi in checks:
            if not (math.isfinite(value) and lo <= value <= hi):
                raise CloudConfigError(f"fusion: {name}={value} outside [{lo}, {hi}]")
        if self.w_min >= self.w_max:
            raise CloudConfigError(f"fusion: w_min={self.w_min} must be below w_max={self.w_max}")


@dataclasses.dataclass(frozen=True)
class Cell:
    """The fused state of one cell on one wheel track.

    Attributes:
        mu: fused friction coefficient [-].
        weight: evidence weight at ``w_at_s`` [-].
        w_at_s: time the weight refers to [s, UNIX].
        n_obs: observations fused so far [-].
        last_obs_s: measurement time of the newest observation [s, UNIX].
    """

    mu: float
    weight: float
    w_at_s: float
    n_obs: int
    last_obs_s: float


def decayed_weight(cell: Cell, now_s: float, params: FusionParams) -> float:
    """The cell's evidence weight at ``now_s`` [-] (never grows when ``now_s < w_at_s``)."""
    dt = max(now_s - cell.w_at_s, 0.0)
    return float(cell.weight * 2.0 ** (-dt / params.half_life_s))


def confidence(weight: float) -> float:
    """Served confidence ``1 - exp(-w)`` of an evidence weight [-]."""
    return 1.0 - math.exp(-max(weight, 0.0))


def valid_until(cell: Cell, params: FusionParams) -> float:
    """When the cell's decayed weight falls below ``w_min`` [s, UNIX]."""
    if cell.weight <= params.w_min:
        return cell.w_at_s
    return cell.w_at_s + params.half_life_s * math.log2(cell.weight / params.w_min)


def observation_weight(obs_confidence: float, stamp_s: float, now_s: float, overlap_m: float,
                       params: FusionParams) -> float:
    """Weight of one observation in one cell [-].

    Args:
        obs_confidence: the vehicle's confidence (0, 1] [-].
        stamp_s: measurement time [s, UNIX].
        now_s: receipt time [s, UNIX].
        overlap_m: length of the observed stretch inside the cell [m].
    """
    age = max(now_s - stamp_s, 0.0)
    fraction = min(max(overlap_m / params.cell_m, 0.0), 1.0)
    return float(obs_confidence * 2.0 ** (-age / params.half_life_s) * fraction)


def fuse(cell: Cell | None, *, mu: float, weight: float, stamp_s: float, now_s: float,
         params: FusionParams) -> Cell:
    """Fuse one observation of weight ``weight`` into ``cell`` (None: an empty cell).

    Args:
        mu: observed friction coefficient [-].
        weight: from :func:`observation_weight` [-], > 0.
        stamp_s: measurement time [s, UNIX].
        now_s: receipt time [s, UNIX].
    """
    if cell is None:
        return Cell(mu=mu, weight=min(weight, params.w_max), w_at_s=now_s, n_obs=1,
                    last_obs_s=stamp_s)
    w_old = decayed_weight(cell, now_s, params)
    total = w_old + weight
    fused_mu = (w_old * cell.mu + weight * mu) / total
    return Cell(mu=fused_mu, weight=min(total, params.w_max), w_at_s=max(now_s, cell.w_at_s),
                n_obs=cell.n_obs + 1, last_obs_s=max(cell.last_obs_s, stamp_s))


def cell_range(start_m: float, end_m: float, cell_m: float) -> range:
    """Indices of the cells that [start_m, end_m) touches."""
    first = math.floor(start_m / cell_m + 1e-9)
    last = math.ceil(end_m / cell_m - 1e-9)
    return range(first, max(last, first + 1))


def overlap(index: int, start_m: float, end_m: float, cell_m: float) -> float:
    """Length of [start_m, end_m) inside cell ``index`` [m]."""
    lo = max(start_m, index * cell_m)
    hi = min(end_m, (index + 1) * cell_m)
    return max(hi - lo, 0.0)
