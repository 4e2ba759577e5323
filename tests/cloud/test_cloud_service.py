"""Service and client over real Zenoh sessions on loopback (router in this process)."""

from __future__ import annotations

import json
import time
from typing import Any

import numpy as np
import pytest

from cloud_helpers import InProcessService, wait_for
from traction_control.cloud.errors import CloudRequestError
from traction_control.cloud.schema import MAX_OBSERVATION_BYTES, MapBody


def test_query_returns_the_fused_map_as_friction_map(cloud: InProcessService) -> None:
    with cloud.client("veh-1") as vehicle:
        assert vehicle.submit("A1", 100.0, 102.0, "both", mu=0.3, confidence=1.0)["accepted"]
        assert vehicle.submit("A1", 101.0, 102.0, "left", mu=0.5, confidence=1.0)["accepted"]
        fmap = vehicle.fetch_map("A1", 90.0, 110.0)
    assert [(s.start_m, s.end_m, s.mu_left, s.mu_right, s.source) for s in fmap.segments] == [
        (100.0, 101.0, 0.3, 0.3, "v2x"), (101.0, 102.0, 0.4, 0.3, "v2x")]
    assert fmap.segments[0].confidence == pytest.approx(0.6321, abs=1e-4)
    assert fmap.segments[1].valid_until_s > time.time() + 3600
    samples = fmap.sample([99.0, 100.5, 101.5])
    assert samples[0, 1:].tolist() == [0.3, 0.4] and samples[1, 1:].tolist() == [0.3, 0.3]
    assert np.isnan(samples[:, 0]).all()  # unknown before the patch: NaN


def test_update_subscription_delivers_changed_cells(cloud: InProcessService) -> None:
    updates: list[MapBody] = []
    with cloud.client("veh-1") as follower, cloud.client("veh-2") as reporter:
        view = follower.fetch_view("A1", 0.0, 500.0)
        follower.subscribe_updates("A1", updates.append)
        time.sleep(0.2)  # let the subscription propagate to the router
        reporter.upload("A1", 200.0, 201.0, "both", mu=0.2, confidence=1.0)
        reporter.upload("A1", 200.5, 201.0, "right", mu=0.6, confidence=1.0)
        wait_for(lambda: len(updates) == 2)
    first, second = updates
    assert (first.road, first.start_m, first.end_m, first.seq) == ("A1", 200.0, 201.0, 1)
    assert [(r.start_m, r.end_m, r.mu) for r in first.left] == [(200.0, 201.0, 0.2)]
    assert second.seq == 2 and [(r.start_m, r.mu) for r in second.right] == [(200.5, 0.4)]
    assert view.apply(first) and view.apply(second) and not view.apply(first)
    fmap = view.friction_map()
    assert [(s.start_m, s.end_m, s.mu_left, s.mu_right) for s in fmap.segments] == [
        (200.0, 200.5, 0.2, 0.2), (200.5, 201.0, 0.2, 0.4)]


def obs(**changes: Any) -> bytes:
    body = {"schema": "traction.friction.obs", "version": 1, "vehicle_id": "veh-1",
            "seq": 1, "stamp_s": time.time(), "road": "A1", "start_m": 10.0, "end_m": 11.0,
            "side": "left", "mu": 0.5, "confidence": 0.9, **changes}
    return json.dumps(body).encode()


def test_every_kind_of_bad_payload_is_refused_and_counted(cloud: InProcessService) -> None:
    now = time.time()
    cases = [
        (b"{\"schema\": ", "malformed"),
        (obs(pad="x" * MAX_OBSERVATION_BYTES), "oversized"),
        (obs(mu=3.0), "out_of_range"),
        (obs().replace(b'"mu": 0.5', b'"mu": NaN'), "non_finite"),
        (obs(stamp_s=now - 3600.0), "stale"),
        (obs(stamp_s=now + 3600.0), "future"),
        (obs(version=99), "unsupported_version"),
        (obs(road="B7"), "key_mismatch"),
        (obs(vehicle_id="veh-9"), "key_mismatch"),
    ]
    with cloud.client("veh-1") as vehicle:
        for payload, expected in cases:
            ack = vehicle.send_raw("A1", payload)
            assert ack["accepted"] is False and ack["reason"] == expected, (expected, ack)
        good = obs(seq=5)
        assert vehicle.send_raw("A1", good) == {"accepted": True, "update_seq": 1}
        replay = vehicle.send_raw("A1", good)
        older = vehicle.send_raw("A1", obs(seq=4))
        assert (replay["reason"], older["reason"]) == ("replayed", "replayed")
        # fire-and-forget puts are refused and counted the same way
        vehicle.send_raw("A1", b"\x00garbage", acknowledged=False)
        vehicle.send_raw("A1", obs(seq=6, confidence=-1.0), acknowledged=False)
        wait_for(lambda: cloud.service.refused["out_of_range"] == 2)
        stats = vehicle.stats("svc-t")
        # and the service keeps serving
        assert vehicle.submit("A1", 10.0, 11.0, "left", mu=0.5, confidence=0.9)["accepted"]
        assert len(vehicle.fetch_map("A1", 0.0, 20.0, one_sided="copy").segments) == 1
    assert stats["refused"] == {
        "malformed": 2, "oversized": 1, "unsupported_version": 1, "missing_field": 0,
        "unknown_field": 0, "bad_type": 0, "non_finite": 1, "out_of_range": 2,
        "key_mismatch": 2, "stale": 1, "future": 1, "replayed": 2}
    assert (stats["accepted_total"], stats["accepted_since_start"]) == (1, 1)


def test_bad_map_queries_get_an_error_reply(cloud: InProcessService) -> None:
    with cloud.client("veh-1") as vehicle:
        for start, end, reason in [(50.0, 10.0, "out_of_range"), (0.0, 1e5, "out_of_range"),
                                   (-5.0, 10.0, "out_of_range")]:
            with pytest.raises(CloudRequestError, match=reason):
                vehicle.fetch_map("A1", start, end)
        replies = list(vehicle.session.get("traction/friction/A1/map?start_m=abc;end_m=3",
                                           timeout=2.0))
        assert len(replies) == 1 and replies[0].err is not None
        assert json.loads(replies[0].err.payload.to_bytes())["reason"] == "bad_type"
        assert vehicle.fetch_map("A1", 0.0, 10.0).segments == ()


def test_the_bridges_uploads_carry_the_time_they_were_measured(cloud) -> None:
    """Observations queued while the link was down go out later, stamped when the wheels
    measured them: one an hour old is refused as stale by the service, one 5 s old is
    accepted (both would have been stamped as new had the upload time been sent)."""
    from cloud_helpers import wait_for
    from traction_control.estimation.observations import Observation as CellObservation
    from traction_control.nodes.v2x_link import CloudLink, LinkSettings
    now = time.time()
    link = CloudLink(cloud.client, LinkSettings(road="A1", retry_period_s=0.1))
    link.upload([CellObservation(1.0, 1.25, "left", 0.3, 0.8, now - 3600.0),
                 CellObservation(1.25, 1.5, "left", 0.3, 0.8, now - 5.0)])
    link.start()
    try:
        wait_for(lambda: link.snapshot().counters.get("uploads_done", 0) == 2, 20.0)
        counters = link.snapshot().counters
        assert (counters.get("uploads_refused"), counters.get("uploads_accepted")) == (1, 1)
        assert {k: n for k, n in cloud.service.refused.items() if n} == {"stale": 1}
    finally:
        link.close()
