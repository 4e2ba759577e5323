"""Signed maps: the client never returns an unsigned, wrongly signed or stale map."""

from __future__ import annotations

import json
import time
from typing import Callable, Iterator

import pytest
import zenoh
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

from cloud_helpers import client_for, free_port, wait_for
from traction_control.cloud.errors import MapRejectedError, SignatureError
from traction_control.cloud.schema import MapBody, SideRun
from traction_control.cloud.signing import Signer, Verifier
from traction_control.cloud.zenoh_config import insecure_config

TRUSTED = Ed25519PrivateKey.generate()
OTHER = Ed25519PrivateKey.generate()


def body(*, kind: str = "map", issued_s: float | None = None, seq: int = 1,
         mu: float = 0.3) -> MapBody:
    run = SideRun(1.0, 2.0, mu, 0.6, 1, time.time(), time.time() + 600)
    return MapBody(kind=kind, service_id="svc-x", road="A1", seq=seq,
                   issued_s=time.time() if issued_s is None else issued_s, cell_m=0.25,
                   start_m=0.0, end_m=10.0, left=(run,), right=(run,))


def test_verifier_accepts_only_trusted_intact_envelopes() -> None:
    verifier = Verifier([TRUSTED.public_key()])
    raw = body().to_json()
    assert verifier.open(Signer(TRUSTED).sign(raw)) == raw
    with pytest.raises(SignatureError, match="not a trusted key"):
        verifier.open(Signer(OTHER).sign(raw))
    with pytest.raises(SignatureError, match="unsigned"):
        verifier.open(raw)
    env = json.loads(Signer(TRUSTED).sign(raw))
    env["body"] = env["body"].replace("0.3", "0.9")  # tampered mu
    with pytest.raises(SignatureError, match="does not verify"):
        verifier.open(json.dumps(env).encode())
    forged = {**json.loads(Signer(OTHER).sign(raw)), "key_id": env["key_id"]}
    with pytest.raises(SignatureError, match="does not verify"):
        verifier.open(json.dumps(forged).encode())
    # a trusted key id (public) with a signature that is not ASCII: refused, before any check
    bad_sig = {**env, "sig": "\u00e9" * 8}
    with pytest.raises(SignatureError, match="sig is not base64"):
        verifier.open(json.dumps(bad_sig).encode())
    huge = json.dumps(env).encode().replace(b'"key_id"', b'"n": 1' + b"0" * 5000 + b', "key_id"')
    with pytest.raises(SignatureError, match="unsigned or malformed envelope"):
        verifier.open(huge)


@pytest.fixture
def fake_service() -> Iterator[tuple[str, Callable[[bytes], None], zenoh.Session]]:
    """A router whose map queryable replies with whatever the test sets."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    session = zenoh.open(insecure_config(mode="router", listen=[endpoint]))
    reply = [b""]

    def on_query(query: zenoh.Query) -> None:
        query.reply(query.key_expr, reply[0])

    queryable = session.declare_queryable("traction/friction/A1/map", on_query)

    def set_reply(payload: bytes) -> None:
        reply[0] = payload

    yield endpoint, set_reply, session
    queryable.undeclare()
    session.close()


def non_ascii_signature() -> bytes:
    """A trusted key id (public) with a sig that is not base64 text at all."""
    env = json.loads(Signer(TRUSTED).sign(body().to_json()))
    return json.dumps({**env, "sig": "\u00e9" * 8}).encode()


def tampered() -> bytes:
    env = json.loads(Signer(TRUSTED).sign(body().to_json()))
    env["body"] = env["body"].replace('"mu":0.3', '"mu":0.9')
    return json.dumps(env).encode()


@pytest.mark.parametrize(("make_reply", "reason"), [
    (lambda: body().to_json(), "signature"),                          # unsigned
    (lambda: Signer(OTHER).sign(body().to_json()), "signature"),      # signed by another key
    (tampered, "signature"),                                          # body changed after signing
    (non_ascii_signature, "signature"),                               # sig not even base64
    (lambda: Signer(TRUSTED).sign(body(issued_s=time.time() - 3600).to_json()), "stale"),
    (lambda: Signer(TRUSTED).sign(body(kind="update").to_json()), "unsupported_version"),
    (lambda: Signer(TRUSTED).sign(b'{"schema": "traction.friction.map", "version": 1}'),
     "missing_field"),
])
def test_client_rejects_bad_maps(fake_service: tuple[str, Callable[[bytes], None], zenoh.Session],
                                 make_reply: Callable[[], bytes], reason: str) -> None:
    endpoint, set_reply, _ = fake_service
    set_reply(make_reply())
    with client_for(endpoint, "veh-1", TRUSTED) as vehicle:
        with pytest.raises(MapRejectedError, match=reason):
            vehicle.fetch_map("A1", 0.0, 10.0)
        assert vehicle.rejected == {reason: 1}
        set_reply(Signer(TRUSTED).sign(body().to_json()))  # the genuine map is accepted
        fmap = vehicle.fetch_map("A1", 0.0, 10.0)
    assert [(s.start_m, s.end_m, s.mu_left) for s in fmap.segments] == [(1.0, 2.0, 0.3)]


def test_client_drops_forged_and_replayed_updates(
        fake_service: tuple[str, Callable[[bytes], None], zenoh.Session]) -> None:
    endpoint, _, session = fake_service
    accepted: list[MapBody] = []
    rejected: list[str] = []
    with client_for(endpoint, "veh-1", TRUSTED) as vehicle:
        vehicle.subscribe_updates("A1", accepted.append, rejected.append)
        time.sleep(0.2)
        key = "traction/friction/A1/updates"
        genuine = Signer(TRUSTED).sign(body(kind="update", seq=5).to_json())
        session.put(key, Signer(OTHER).sign(body(kind="update", seq=6, mu=1.2).to_json()))
        session.put(key, body(kind="update", seq=7, mu=1.2).to_json())
        session.put(key, genuine)
        session.put(key, genuine)  # replay
        wait_for(lambda: len(accepted) + len(rejected) == 4)
    assert [(b.seq, b.left[0].mu) for b in accepted] == [(5, 0.3)]
    assert [r.split(":")[0] for r in rejected] == ["signature", "signature", "replayed"]


def test_an_older_map_is_refused_and_a_restarted_services_updates_count_again(
        fake_service: tuple[str, Callable[[bytes], None], zenoh.Session]) -> None:
    endpoint, set_reply, session = fake_service
    now = time.time()
    accepted: list[MapBody] = []
    rejected: list[str] = []
    with client_for(endpoint, "veh-1", TRUSTED) as vehicle:
        vehicle.subscribe_updates("A1", accepted.append, rejected.append)
        time.sleep(0.2)
        set_reply(Signer(TRUSTED).sign(body(issued_s=now - 1.0, seq=40).to_json()))
        assert vehicle.fetch_body("A1", 0.0, 10.0).seq == 40
        key = "traction/friction/A1/updates"
        session.put(key, Signer(TRUSTED).sign(body(kind="update", seq=41).to_json()))
        wait_for(lambda: len(accepted) == 1)
        # a map signed 20 s earlier (within the 60 s age limit): a replay, refused
        set_reply(Signer(TRUSTED).sign(body(issued_s=now - 20.0, seq=30, mu=0.9).to_json()))
        with pytest.raises(MapRejectedError, match="replayed"):
            vehicle.fetch_body("A1", 0.0, 10.0)
        # the service restarted with an empty store: a newer map with a low number ...
        set_reply(Signer(TRUSTED).sign(body(issued_s=now, seq=2).to_json()))
        assert vehicle.fetch_body("A1", 0.0, 10.0).seq == 2
        # ... and its next update is taken, not refused as replayed against seq 41
        session.put(key, Signer(TRUSTED).sign(body(kind="update", seq=3).to_json()))
        wait_for(lambda: len(accepted) == 2)
    assert [b.seq for b in accepted] == [41, 3] and rejected == []
    assert vehicle.rejected == {"replayed": 1}


def test_the_bridges_link_outlives_a_refused_map_and_takes_the_next_good_one(
        fake_service: tuple[str, Callable[[bytes], None], zenoh.Session]) -> None:
    """The link's worker thread fetches a malformed map (refused and counted), retries,
    and holds the genuine one once the service sends it; it never stops."""
    from traction_control.nodes.v2x_link import CloudLink, LinkSettings
    endpoint, set_reply, _ = fake_service
    set_reply(non_ascii_signature())
    link = CloudLink(lambda: client_for(endpoint, "veh-1", TRUSTED),
                     LinkSettings(road="A1", retry_period_s=0.1))
    link.start()
    try:
        link.want(0.0, 10.0, 10.0)
        wait_for(lambda: link.snapshot().counters.get("fetch_failures", 0) >= 2, 20.0)
        snap = link.snapshot()
        assert snap.friction_map is None and snap.rejected.get("signature", 0) >= 2
        assert "signature" in snap.detail and link._thread.is_alive()
        set_reply(Signer(TRUSTED).sign(body().to_json()))
        wait_for(lambda: link.snapshot().friction_map is not None, 20.0)
        snap = link.snapshot()
        assert [(s.start_m, s.end_m, s.mu_left) for s in snap.friction_map.segments] == [
            (1.0, 2.0, 0.3)]
        assert snap.link_up and snap.detail == "" and snap.counters.get("worker_errors", 0) == 0
    finally:
        link.close()


def test_secrets_are_written_readable_by_their_owner_only(tmp_path) -> None:
    """Created with mode 0600 (never readable by others, not even between the write and a
    chmod); an existing file readable by everyone gets 0600 before the secret is in it."""
    import stat
    from traction_control.cloud.signing import write_key_pair, write_private
    private, public = tmp_path / "k.key", tmp_path / "k.pub"
    write_key_pair(private, public)
    assert stat.S_IMODE(private.stat().st_mode) == 0o600
    old = tmp_path / "users.txt"
    old.write_text("old")
    old.chmod(0o644)
    write_private(old, b"user:secret\n")
    assert stat.S_IMODE(old.stat().st_mode) == 0o600 and old.read_bytes() == b"user:secret\n"


def test_an_update_heard_while_the_map_is_fetched_is_not_lost() -> None:
    """The service publishes update 42 while it answers the query with map 41 (issued
    before the update): the link holds the map with the update applied."""
    from traction_control.nodes.v2x_link import CloudLink, LinkSettings
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    session = zenoh.open(insecure_config(mode="router", listen=[endpoint]))
    issued = time.time()

    def on_query(query: zenoh.Query) -> None:
        session.put("traction/friction/A1/updates",
                    Signer(TRUSTED).sign(body(kind="update", seq=42, mu=0.9).to_json()))
        time.sleep(0.3)  # the update reaches the vehicle before the map does
        query.reply(query.key_expr, Signer(TRUSTED).sign(body(issued_s=issued, seq=41)
                                                         .to_json()))
    queryable = session.declare_queryable("traction/friction/A1/map", on_query)
    link = CloudLink(lambda: client_for(endpoint, "veh-1", TRUSTED),
                     LinkSettings(road="A1", retry_period_s=0.1))
    try:
        link.want(0.0, 10.0, 10.0)
        link.start()
        wait_for(lambda: link.snapshot().friction_map is not None, 20.0)
        snap = link.snapshot()
        assert snap.map_seq == 42
        assert [(s.start_m, s.end_m, s.mu_left) for s in snap.friction_map.segments] == [
            (1.0, 2.0, 0.9)]
    finally:
        link.close()
        queryable.undeclare()
        session.close()
