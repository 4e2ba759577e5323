"""Observation and map payloads: every refusal reason, and valid round trips."""

from __future__ import annotations

import json
from typing import Any

import pytest

from traction_control.cloud.errors import PayloadError
from traction_control.cloud.schema import (MAX_BODY_BYTES, MAX_OBSERVATION_BYTES, MapBody,
                                           Observation, SideRun, check_freshness,
                                           parse_map_body, parse_observation)

GOOD: dict[str, Any] = {"schema": "traction.friction.obs", "version": 1, "vehicle_id": "veh-1",
                        "seq": 7, "stamp_s": 1.7e9, "road": "A1", "start_m": 10.0,
                        "end_m": 11.5, "side": "both", "mu": 0.3, "confidence": 0.8}


def encode(**changes: Any) -> bytes:
    body = {**GOOD, **changes}
    return json.dumps({k: v for k, v in body.items() if v is not ...}).encode()


def reason(payload: bytes) -> str:
    with pytest.raises(PayloadError) as info:
        parse_observation(payload)
    return info.value.reason


def test_valid_observation_round_trips() -> None:
    obs = parse_observation(encode())
    assert obs == Observation("veh-1", 7, 1.7e9, "A1", 10.0, 11.5, "both", 0.3, 0.8)
    assert parse_observation(obs.to_json()) == obs


@pytest.mark.parametrize(("payload", "expected"), [
    (b"{not json", "malformed"),
    (b"\xff\xfe", "malformed"),
    (b"[1, 2]", "malformed"),
    (b"[" * 100000, "oversized"),
    (b" " * (MAX_OBSERVATION_BYTES + 1), "oversized"),
    (encode(version=2), "unsupported_version"),
    (encode(schema="traction.friction.map"), "unsupported_version"),
    (encode(version=True), "unsupported_version"),
    (encode(mu=...), "missing_field"),
    (encode(extra=1), "unknown_field"),
    (encode(mu="0.3"), "bad_type"),
    (encode(seq=7.0), "bad_type"),
    (encode(confidence=True), "bad_type"),
    (encode(mu=1.6), "out_of_range"),
    (encode(mu=-0.01), "out_of_range"),
    (encode(confidence=0.0), "out_of_range"),
    (encode(confidence=1.01), "out_of_range"),
    (encode(start_m=12.0), "out_of_range"),
    (encode(end_m=100.0), "out_of_range"),
    (encode(start_m=-1.0), "out_of_range"),
    (encode(side="middle"), "out_of_range"),
    (encode(seq=-1), "out_of_range"),
    (encode(road="A1/../x"), "out_of_range"),
    (encode(vehicle_id="*"), "out_of_range"),
    (encode().replace(b'"mu": 0.3', b'"mu": NaN'), "non_finite"),
    (encode().replace(b'"mu": 0.3', b'"mu": Infinity'), "non_finite"),
    (encode().replace(b'"start_m": 10.0', b'"start_m": 1e999'), "non_finite"),
    # an integer past the largest double (float() raises OverflowError)
    (encode().replace(b'"start_m": 10.0', b'"start_m": 1' + b"0" * 400), "non_finite"),
])
def test_bad_observation_is_refused_with_its_reason(payload: bytes, expected: str) -> None:
    assert reason(payload) == expected


def test_freshness_refuses_stale_and_future() -> None:
    obs = parse_observation(encode(stamp_s=1000.0))
    check_freshness(obs, now_s=1500.0, max_age_s=600.0, max_skew_s=30.0)
    with pytest.raises(PayloadError, match="stale"):
        check_freshness(obs, now_s=1700.0, max_age_s=600.0, max_skew_s=30.0)
    with pytest.raises(PayloadError, match="future"):
        check_freshness(obs, now_s=960.0, max_age_s=600.0, max_skew_s=30.0)


def test_to_json_refuses_to_send_out_of_range() -> None:
    with pytest.raises(PayloadError, match="out_of_range"):
        Observation("veh-1", 1, 1.7e9, "A1", 0.0, 1.0, "left", 2.0, 0.5).to_json()


def body(left: tuple[SideRun, ...]) -> MapBody:
    return MapBody(kind="map", service_id="svc", road="A1", seq=3, issued_s=1.7e9, cell_m=0.25,
                   start_m=0.0, end_m=10.0, left=left, right=())


def test_map_body_round_trips_and_refuses_overlap() -> None:
    run = SideRun(1.0, 2.0, 0.3, 0.6, 1, 1.7e9, 1.8e9)
    good = body((run,))
    assert parse_map_body(good.to_json(), kind="map") == good
    overlapping = body((run, SideRun(1.5, 3.0, 0.3, 0.6, 1, 1.7e9, 1.8e9)))
    with pytest.raises(PayloadError, match="out_of_range"):
        parse_map_body(overlapping.to_json(), kind="map")
    with pytest.raises(PayloadError, match="unsupported_version"):
        parse_map_body(good.to_json(), kind="update")
    outside = body((SideRun(9.0, 11.0, 0.3, 0.6, 1, 1.7e9, 1.8e9),))
    with pytest.raises(PayloadError, match="out_of_range"):
        parse_map_body(outside.to_json(), kind="map")
    # an integer past Python's 4300-digit conversion limit (json.loads raises ValueError)
    huge = good.to_json().replace(b'"seq"', b'"n": 1' + b"0" * 5000 + b', "seq"', 1)
    with pytest.raises(PayloadError, match="malformed"):
        parse_map_body(huge, kind="map")


def test_the_densest_map_over_the_longest_span_fits_the_body_limit() -> None:
    """A run of its own in every 0.25 m cell of both wheel tracks over MAX_MAP_SPAN_M,
    signed: the client takes it (and builds its friction map from the 20 000 runs)."""
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey
    from traction_control.cloud.mapping import RoadView
    from traction_control.cloud.schema import MAX_MAP_SPAN_M
    from traction_control.cloud.signing import Signer, Verifier
    cells = int(MAX_MAP_SPAN_M / 0.25)
    runs = tuple(SideRun(0.25 * i, 0.25 * (i + 1), round(0.3 + 0.0001 * i, 4), 0.8765, 12,
                         1.7e9 + i, 1.8e9 + i) for i in range(cells))
    dense = MapBody(kind="map", service_id="svc-1", road="A1", seq=2**40, issued_s=1.7e9,
                    cell_m=0.25, start_m=0.0, end_m=MAX_MAP_SPAN_M, left=runs, right=runs)
    key = Ed25519PrivateKey.generate()
    envelope = Signer(key).sign(dense.to_json())
    body_bytes = Verifier([key.public_key()]).open(envelope)
    assert len(body_bytes) <= MAX_BODY_BYTES
    parsed = parse_map_body(body_bytes, kind="map")
    assert len(RoadView(parsed).friction_map().segments) == cells
