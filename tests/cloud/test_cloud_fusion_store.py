"""Fusion rule and SQLite store: values, decay, cap, replay guard, persistence."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from traction_control.cloud import fusion
from traction_control.cloud.errors import PayloadError, StoreError
from traction_control.cloud.fusion import Cell, FusionParams
from traction_control.cloud.schema import Observation
from traction_control.cloud.store import FrictionStore

P = FusionParams(cell_m=0.25, half_life_s=100.0, w_max=4.0, w_min=0.05)
T0 = 1.7e9


def obs(seq: int, mu: float, *, start: float = 10.0, end: float = 11.0, side: str = "both",
        conf: float = 1.0, stamp: float = T0, vehicle: str = "veh-1") -> Observation:
    return Observation(vehicle, seq, stamp, "A1", start, end, side, mu, conf)


def test_fusion_is_a_confidence_and_age_weighted_mean() -> None:
    c = fusion.fuse(None, mu=0.8, weight=1.0, stamp_s=T0, now_s=T0, params=P)
    assert (c.mu, c.weight, c.n_obs) == (0.8, 1.0, 1)
    # second observation: weight 0.5 (confidence 0.5, fresh), old weight decayed by one
    # half-life to 0.5 -> equal weights -> mean of 0.8 and 0.2
    c2 = fusion.fuse(c, mu=0.2, weight=fusion.observation_weight(0.5, T0 + 100, T0 + 100,
                                                                 0.25, P),
                     stamp_s=T0 + 100, now_s=T0 + 100, params=P)
    assert c2.mu == pytest.approx(0.5)
    assert c2.weight == pytest.approx(1.0)
    assert c2.n_obs == 2
    # age weighting: an observation measured one half-life before receipt counts half
    assert fusion.observation_weight(1.0, T0, T0 + 100, 0.25, P) == pytest.approx(0.5)
    # partial coverage counts pro rata
    assert fusion.observation_weight(1.0, T0, T0, 0.05, P) == pytest.approx(0.2)


def test_weight_cap_and_forgetting() -> None:
    c = None
    for _ in range(10):
        c = fusion.fuse(c, mu=0.9, weight=1.0, stamp_s=T0, now_s=T0, params=P)
    assert c is not None and c.weight == P.w_max
    c = fusion.fuse(c, mu=0.1, weight=1.0, stamp_s=T0, now_s=T0, params=P)
    assert c.mu == pytest.approx((4 * 0.9 + 0.1) / 5)  # the cap bounds the inertia
    assert fusion.confidence(4.0) == pytest.approx(1 - math.exp(-4))
    until = fusion.valid_until(c, P)
    assert until == pytest.approx(T0 + 100 * math.log2(4.0 / 0.05))
    assert fusion.decayed_weight(c, until, P) == pytest.approx(P.w_min)


def test_store_fuses_serves_runs_and_guards_replay(tmp_path: Path) -> None:
    db = tmp_path / "s.sqlite"
    store = FrictionStore(db, P)
    acc = store.accept(obs(1, 0.3, side="left"), T0)
    assert (acc.update_seq, acc.start_m, acc.end_m) == (1, 10.0, 11.0)
    store.accept(obs(2, 0.7, start=10.5, end=11.0, side="both"), T0)
    left, right = store.runs("A1", 0.0, 20.0, T0)
    assert [(r.start_m, r.end_m, r.mu, r.n_obs) for r in left] == [(10.0, 10.5, 0.3, 1),
                                                                   (10.5, 11.0, 0.5, 2)]
    assert [(r.start_m, r.end_m, r.mu) for r in right] == [(10.5, 11.0, 0.7)]
    assert left[1].confidence == pytest.approx(1 - math.exp(-2.0), abs=1e-4)
    with pytest.raises(PayloadError, match="replayed"):
        store.accept(obs(2, 0.5), T0)
    store.close()
    again = FrictionStore(db, P)  # reopen: same cells, same counters, same guard
    assert again.runs("A1", 0.0, 20.0, T0) == (left, right)
    assert (again.accepted_count(), again.update_seq(), again.last_seq("veh-1")) == (2, 2, 2)
    with pytest.raises(PayloadError, match="replayed"):
        again.accept(obs(1, 0.5), T0)
    # decay: after 10 half-lives every cell is below w_min: not served, then pruned
    assert again.runs("A1", 0.0, 20.0, T0 + 1000) == ((), ())
    assert again.cell_count() == 6  # 4 left cells on [10, 11), 2 right on [10.5, 11)
    assert again.prune(T0 + 1000) == 6
    assert again.cell_count() == 0
    again.close()
    with pytest.raises(StoreError, match="cell_m"):
        FrictionStore(db, FusionParams(cell_m=0.5))


def test_runs_are_clipped_to_the_range(tmp_path: Path) -> None:
    store = FrictionStore(":memory:", P)
    store.accept(obs(1, 0.4, start=0.0, end=5.0), T0)
    left, _ = store.runs("A1", 1.1, 2.0, T0)
    assert [(r.start_m, r.end_m, r.mu) for r in left] == [(1.1, 2.0, 0.4)]
    assert Cell(0.4, 1.0, T0, 1, T0) == Cell(0.4, 1.0, T0, 1, T0)
