"""Friction arbitration: V2X over file, validity, link, contradiction, mu now."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from traction_control.estimation.observations import ObservationBuilder
from traction_control.estimation.friction_estimator import FrictionEstimate
from traction_control.friction.arbiter import DEFAULT_SETTINGS, FrictionArbiter, overlay
from traction_control.friction.map import FrictionMap, FrictionSegment

FILE = FrictionMap([FrictionSegment(0.0, 100.0, 1.0, 1.0, source="file")], default_mu=1.0)
V2X = FrictionMap([FrictionSegment(10.0, 20.0, 0.3, 0.3, source="v2x")])


def test_v2x_overrides_the_file_map_where_it_has_segments() -> None:
    merged = overlay(FILE, V2X)
    assert merged.sample([5.0, 15.0, 25.0])[0].tolist() == [1.0, 0.3, 1.0]
    assert [s.source for s in merged.segments] == ["file", "v2x", "file"]


def test_stale_map_and_lost_link_refuse_the_preview() -> None:
    arb = FrictionArbiter(DEFAULT_SETTINGS, FILE, v2x_expected=True)
    assert not arb.arbitrate(0.0, 5.0, 1.0).preview_ok            # no V2X map yet
    arb.set_v2x_map(V2X, now_s=0.0)
    ok = arb.arbitrate(0.5, 5.0, 1.0)
    assert ok.preview_ok and ok.source == "mixed" and ok.friction_map.sample(15.0)[0, 0] == 0.3
    down = arb.arbitrate(0.5 + DEFAULT_SETTINGS.link_timeout_s + 0.1, 5.0, 1.0)
    assert not down.preview_ok and "link down" in down.reason
    assert down.friction_map.sample(15.0)[0, 0] == 1.0             # back to the file map
    arb.heard_from_link(400.0)
    stale = arb.arbitrate(400.0, 5.0, 1.0)
    assert not stale.preview_ok and "stale" in stale.reason


def test_the_links_silence_is_judged_on_its_own_clock() -> None:
    """A map server on simulated time, 20x faster than the wall clock the bridge's
    heartbeat runs on: 10 s of simulated time are 0.5 s of wall time, and the link, heard
    0.5 s ago, is up. On the vehicle clock it would have been silent for 10 s."""
    wall = [100.0]
    arb = FrictionArbiter(DEFAULT_SETTINGS, FILE, v2x_expected=True, link_clock=lambda: wall[0])
    arb.set_v2x_map(V2X, now_s=0.0)
    wall[0] = 100.5
    assert arb.arbitrate(10.0, 5.0, 1.0).preview_ok
    wall[0] = 100.5 + DEFAULT_SETTINGS.link_timeout_s + 0.1
    down = arb.arbitrate(10.0, 5.0, 1.0)
    assert not down.preview_ok and "link down" in down.reason
    arb.heard_from_link(12.0)  # a heartbeat: heard now on the link's clock
    assert arb.arbitrate(12.0, 5.0, 1.0).preview_ok
    same_clock = FrictionArbiter(DEFAULT_SETTINGS, FILE, v2x_expected=True)
    same_clock.set_v2x_map(V2X, now_s=0.0)
    assert "link down" in same_clock.arbitrate(10.0, 5.0, 1.0).reason


def test_the_merged_map_is_kept_until_a_source_changes() -> None:
    arb = FrictionArbiter(DEFAULT_SETTINGS, FILE, v2x_expected=True)
    arb.set_v2x_map(V2X, now_s=0.0)
    first, again = arb.arbitrate(0.1, 5.0, 1.0), arb.arbitrate(0.2, 6.0, 1.0)
    assert again.friction_map is first.friction_map                # not merged again
    newer = FrictionMap([FrictionSegment(10.0, 20.0, 0.5, 0.4, source="v2x")])
    arb.set_v2x_map(newer, now_s=0.3)
    assert arb.arbitrate(0.3, 5.0, 1.0).friction_map.sample(15.0)[:, 0].tolist() == [0.5, 0.4]
    down = arb.arbitrate(0.3 + DEFAULT_SETTINGS.link_timeout_s + 0.1, 5.0, 1.0)
    assert down.friction_map.sample(15.0)[0, 0] == 1.0              # the file map alone
    arb.heard_from_link(2.0)
    assert arb.arbitrate(2.0, 5.0, 1.0).friction_map.sample(15.0)[0, 0] == 0.5  # fresh again


def test_wheels_that_contradict_the_map_refuse_it_ahead() -> None:
    arb = FrictionArbiter(DEFAULT_SETTINGS, FILE)
    arb.observe(1.0, 12.0, (0.3, 0.3), (0.9, 0.9))                  # map says 1.0 here
    out = arb.arbitrate(1.0, 12.0, 2.0)
    assert not out.preview_ok and "contradicted" in out.reason
    assert out.mu_now.tolist() == [0.3, 0.3]                        # the wheels' mu now
    assert arb.contradictions == 1
    later = arb.arbitrate(5.0, 12.0 + DEFAULT_SETTINGS.distrust_length_m + 1.0, 2.0)
    assert later.preview_ok                                         # past the distrusted stretch


def test_unconfident_estimates_change_nothing() -> None:
    arb = FrictionArbiter(DEFAULT_SETTINGS, FILE)
    arb.observe(1.0, 12.0, (0.3, math.nan), (0.2, 0.0))
    out = arb.arbitrate(1.0, 12.0, 2.0)
    assert out.preview_ok and out.mu_now.tolist() == [1.0, 1.0] and arb.contradictions == 0


def _est(position: float, mu: float, confidence: float) -> FrictionEstimate:
    return FrictionEstimate(0.0, position, mu, mu, confidence, 0.1)


def test_observations_fill_back_to_the_spin_onset() -> None:
    builder = ObservationBuilder()
    # dry, no slip; then the wheel spins at 1.0 m (slip far above the 0.11 reference)
    # measured at 1000 s + x / 2.5 (UNIX-like seconds; the position x grows at 2.5 m/s)
    for x in np.arange(0.0, 1.0, 0.05):
        builder.add((_est(x, 1.0, 0.1), _est(x, 1.0, 0.1)), (0.05, 0.05), (0.11, 0.11),
                    (1.0, 1.0), 2.5, 1000.0 + x / 2.5)
    for x in np.arange(1.0, 2.0, 0.05):
        builder.add((_est(x, 0.2, 0.0), _est(x, 0.2, 0.0)), (0.6, 0.6), (0.11, 0.11),
                    (1.0, 1.0), 2.8, 1000.0 + x / 2.5)
    for x in np.arange(2.0, 2.5, 0.05):  # recovered: confident estimates of mu 0.3
        builder.add((_est(x, 0.3, 0.8), _est(x, 0.3, 0.8)), (0.03, 0.03), (0.036, 0.036),
                    (0.3, 0.3), 3.0, 1000.0 + x / 2.5)
    obs = builder.observations()
    left = [o for o in obs if o.side == "left"]
    assert left[0].start_m == 1.0 and left[0].mu == 0.3 and left[0].confidence == 0.6
    assert max(o.end_m for o in left) == 2.5
    assert all(o.start_m >= 1.0 for o in obs)       # nothing claimed about the dry road
    # each observation carries when it was measured: the filled cells the time of the
    # estimate that explained the spin (x = 2.0), a measured cell its newest estimate's
    assert left[0].stamp_s == 1000.0 + 2.0 / 2.5
    last = next(o for o in left if o.start_m == 2.25)
    assert last.stamp_s == pytest.approx(1000.0 + 2.45 / 2.5)


def test_no_onset_at_launch_speed() -> None:
    builder = ObservationBuilder()
    builder.add((_est(0.1, 1.0, 0.0), _est(0.1, 1.0, 0.0)), (0.5, 0.5), (0.11, 0.11), (1.0, 1.0),
                0.3, 0.0)
    for x in np.arange(0.5, 1.0, 0.05):
        builder.add((_est(x, 0.3, 0.8), _est(x, 0.3, 0.8)), (0.03, 0.03), (0.036, 0.036),
                    (1.0, 1.0), 2.0, x)
    assert min(o.start_m for o in builder.observations()) == 0.5
    assert dataclasses.is_dataclass(builder.observations()[0])


def test_the_cells_left_behind_are_reported_once_and_forgotten() -> None:
    """A long drive must not grow the builder: what lies behind is taken and dropped."""
    builder = ObservationBuilder()
    for x in np.arange(0.0, 10.0, 0.05):
        builder.add((_est(x, 0.3, 0.8), _est(x, 0.3, 0.8)), (0.03, 0.03), (0.036, 0.036),
                    (0.3, 0.3), 3.0, x)
    assert builder.cell_count() == 80  # 40 cells of 0.25 m, two wheel tracks
    taken = builder.take_before(5.0)
    assert len(taken) == 40 and max(o.end_m for o in taken) == 5.0
    assert builder.cell_count() == 40 and builder.take_before(5.0) == []
    assert min(o.start_m for o in builder.observations()) == 5.0
    assert len(builder.take_before(math.inf)) == 40 and builder.cell_count() == 0


def test_the_upload_queue_keeps_the_newest_while_the_link_is_down() -> None:
    from traction_control.estimation.observations import Observation
    from traction_control.nodes.v2x_link import MAX_PENDING_UPLOADS, CloudLink, LinkSettings
    link = CloudLink(lambda: None, LinkSettings(road="A1"))  # never started: no worker
    cells = [Observation(0.25 * i, 0.25 * (i + 1), "left", 0.3, 0.8, float(i))
             for i in range(MAX_PENDING_UPLOADS + 5)]
    assert link.upload(cells) == MAX_PENDING_UPLOADS + 5
    assert link.pending() == MAX_PENDING_UPLOADS
    assert link.snapshot().counters["uploads_dropped"] == 5
    assert link._uploads[0].stamp_s == 5.0  # the five oldest went
