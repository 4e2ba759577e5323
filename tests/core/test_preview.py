"""Friction preview (19)-(21) sampled from a map of mu against distance, per side."""

from __future__ import annotations

import math

import numpy as np
import pytest

from traction_control.control.reference_slip import ReferenceSlipMap
from traction_control.errors import FrictionMapError
from traction_control.friction.map import FrictionMap, FrictionSegment
from traction_control.friction.preview import PreviewSampler

N, TS = 50, 0.005


@pytest.fixture(scope="module")
def sampler(setup):
    ref = ReferenceSlipMap(setup.vehicle.tire, setup.controller.reference_slip)
    return PreviewSampler(ref, N, TS)


@pytest.fixture(scope="module")
def split_map():
    # left track drops at 1.0 m, right track at 1.2 m
    return FrictionMap([FrictionSegment(0.0, 1.0, 1.0, 1.0), FrictionSegment(1.0, 1.2, 0.3, 1.0),
                        FrictionSegment(1.2, 100.0, 0.3, 0.3)], default_mu=1.0)


def test_preview_distances_and_mu_per_side(sampler, split_map) -> None:
    s0, v, delay = 0.5, 4.0, 0.02
    prev = sampler.sample(split_map, s0, v, np.array([3500.0, 3400.0]), preview=True,
                          dt_delay=delay)
    expected = s0 + v * TS * np.arange(N + 1) + v * delay  # (20) shifted by (21)
    assert np.allclose(prev.distances_m, expected)
    assert prev.dx_delay == pytest.approx(v * delay)
    left_low = expected >= 1.0
    right_low = expected >= 1.2
    assert np.array_equal(prev.mu[0], np.where(left_low, 0.3, 1.0))
    assert np.array_equal(prev.mu[1], np.where(right_low, 0.3, 1.0))
    assert np.array_equal(prev.mu_now, [1.0, 1.0])
    # the reference follows mu and each side's load (18)
    assert prev.sigma_ref[0, -1] < prev.sigma_ref[0, 0]
    assert prev.sigma_ref.shape == (2, N + 1)


def test_non_preview_uses_mu_now_along_the_horizon(sampler, split_map) -> None:
    prev = sampler.sample(split_map, 1.1, 4.0, np.array([3500.0, 3500.0]), preview=False,
                          dt_delay=0.05)
    assert np.array_equal(prev.mu, np.tile([[0.3], [1.0]], (1, N + 1)))
    assert prev.dt_delay == 0.0 and prev.dx_delay == 0.0 and not prev.preview


def test_unknown_mu_falls_back_to_mu_now(sampler) -> None:
    fmap = FrictionMap([FrictionSegment(0.0, 1.0, 0.5, 0.5)], default_mu=math.nan)
    prev = sampler.sample(fmap, 0.9, 4.0, np.array([3500.0, 3500.0]), preview=True)
    assert np.all(prev.mu == 0.5)


@pytest.mark.parametrize("segments, message", [
    ([FrictionSegment(0.0, 1.0, -0.2, 1.0)], "segment 0: mu_left=-0.2 outside"),
    ([FrictionSegment(0.0, 1.0, 1.0, 1.0), FrictionSegment(0.5, 2.0, 1.0, 1.0)], "overlaps"),
    ([FrictionSegment(1.0, 1.0, 1.0, 1.0)], "end_m=1.0 must exceed"),
    ([FrictionSegment(0.0, 1.0, math.nan, 1.0)], "mu_left=nan is not finite"),
    ([FrictionSegment(0.0, 1.0, 1.0, 1.0, confidence=2.0)], "confidence=2.0"),
])
def test_bad_maps_are_refused_naming_the_segment(segments, message) -> None:
    with pytest.raises(FrictionMapError, match=message):
        FrictionMap(segments)


def test_map_samples_each_segment_on_its_half_open_range_and_the_default_elsewhere() -> None:
    """Touching segments, a gap, the edges themselves, before, beyond, inf and NaN: every
    sample equals the segment that contains it ([start, end)), else the default."""
    fmap = FrictionMap([FrictionSegment(0.0, 1.0, 0.9, 0.8), FrictionSegment(1.0, 2.5, 0.3, 0.4),
                        FrictionSegment(4.0, 5.0, 0.1, 0.2)], default_mu=0.7)
    d = np.array([-1.0, 0.0, 0.5, 1.0 - 1e-12, 1.0, 2.5 - 1e-12, 2.5, 3.0, 4.0, 4.99, 5.0, 9.0,
                  math.inf, -math.inf, math.nan])
    expected = []
    for x in d:
        seg = fmap.segment_at(x) if math.isfinite(x) else None
        expected.append((seg.mu_left, seg.mu_right) if seg else (0.7, 0.7))
    np.testing.assert_array_equal(fmap.sample(d), np.array(expected).T)
    assert fmap.sample(1.0).shape == (2, 1) and fmap.sample(1.0)[:, 0].tolist() == [0.3, 0.4]
    empty = FrictionMap([], default_mu=math.nan)
    assert np.isnan(empty.sample([0.0, 3.0])).all() and empty.sample(0.0).shape == (2, 1)
