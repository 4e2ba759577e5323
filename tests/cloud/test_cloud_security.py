"""TLS + user/password + ACL on loopback, with the repository's own JSON5 configs.

Shows that (a) a vehicle with the right credentials can query maps, follow updates and
put observations; (b) a vehicle's puts on the map/updates keys (and on another
vehicle's observation key) are dropped by the router and never reach subscribers;
(c) wrong credentials, no credentials, plain TCP or a foreign CA cannot connect.
"""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path
from typing import Iterator

import pytest
import zenoh

from cloud_helpers import CLI, ServiceProcess, connect_retry, free_port, wait_for
from traction_control.cloud.cli import ZENOH_DIR
from traction_control.cloud.client import ClientSettings, FrictionCloudClient
from traction_control.cloud.errors import CloudConnectionError, CloudRequestError
from traction_control.cloud.make_certs import make_certs
from traction_control.cloud.schema import MapBody
from traction_control.cloud.signing import load_public_key
from traction_control.cloud.zenoh_config import load_config, open_session


@pytest.fixture(scope="module")
def secure_cloud(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, str]]:
    """Certificates made by `cloud certs`, and a service with TLS, usrpwd and ACL."""
    tmp = tmp_path_factory.mktemp("secure")
    certs = tmp / "certs"
    made = subprocess.run([*CLI, "certs", "--out", str(certs), "--services", "svc-s",
                           "--vehicles", "veh-1,veh-2"], capture_output=True, text=True,
                          check=False)
    assert made.returncode == 0, made.stderr
    endpoint = f"tls/127.0.0.1:{free_port()}"
    service = ServiceProcess(["serve", "--certs-dir", str(certs), "--listen", endpoint,
                              "--db", str(tmp / "friction.sqlite"), "--service-id", "svc-s"],
                             tmp / "service.log")
    service.wait_log("ready")
    yield certs, endpoint
    assert service.stop() == 0


def config(certs: Path, endpoint: str, credentials: str | None, *,
           user: str | None = None, password: str | None = None) -> zenoh.Config:
    cfg = load_config(ZENOH_DIR / "vehicle.json5", certs_dir=certs, connect=[endpoint],
                      credentials=certs / "credentials" / f"{credentials}.json"
                      if credentials else None)
    cfg.insert_json5("connect/timeout_ms", "1000")
    if user is not None:
        cfg.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
        cfg.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    return cfg


def vehicle(certs: Path, endpoint: str, name: str) -> FrictionCloudClient:
    settings = ClientSettings(vehicle_id=name, query_timeout_s=1.0,
                              trusted_keys=(load_public_key(certs / "map_signing.pub"),))
    return connect_retry(lambda: FrictionCloudClient.connect(config(certs, endpoint, name),
                                                             settings))


def test_authorised_vehicle_queries_follows_and_uploads(secure_cloud: tuple[Path, str]) -> None:
    certs, endpoint = secure_cloud
    updates: list[MapBody] = []
    with vehicle(certs, endpoint, "veh-1") as v1, vehicle(certs, endpoint, "veh-2") as v2:
        v2.subscribe_updates("A1", updates.append)
        time.sleep(0.3)
        assert v1.submit("A1", 30.0, 31.0, "both", mu=0.35, confidence=1.0)["accepted"]
        v1.upload("A1", 31.0, 32.0, "both", mu=0.35, confidence=1.0)  # plain put
        wait_for(lambda: len(updates) == 2)
        fmap = v2.fetch_map("A1", 0.0, 100.0)
    assert [(s.start_m, s.end_m, s.mu_left) for s in fmap.segments] == [(30.0, 32.0, 0.35)]
    assert [(u.start_m, u.end_m) for u in updates] == [(30.0, 31.0), (31.0, 32.0)]


def test_vehicle_cannot_write_maps_updates_or_in_another_name(
        secure_cloud: tuple[Path, str]) -> None:
    certs, endpoint = secure_cloud
    seen: dict[str, list[bytes]] = {"map": [], "updates": []}
    with vehicle(certs, endpoint, "veh-1") as v1, vehicle(certs, endpoint, "veh-2") as v2:
        subs = [v2.session.declare_subscriber(f"traction/friction/B2/{leaf}",
                                              lambda s, leaf=leaf: seen[leaf].append(
                                                  s.payload.to_bytes()))
                for leaf in ("map", "updates")]
        rogue_queryable = v1.session.declare_queryable(
            "traction/friction/B2/map", lambda q: q.reply(q.key_expr, b"ROGUE MAP"))
        time.sleep(0.3)
        v1.session.put("traction/friction/B2/updates", b"ROGUE UPDATE")
        v1.session.put("traction/friction/B2/map", b"ROGUE MAP")
        # veh-1 putting (or asking to commit) an observation in veh-2's name
        forged = v1.observation("B2", 1.0, 2.0, "both", mu=0.1, confidence=1.0)
        forged = type(forged)(**{**forged.__dict__, "vehicle_id": "veh-2"})
        v1.session.put("traction/friction/B2/obs/veh-2", forged.to_json())
        with pytest.raises(CloudRequestError, match="no acknowledgement"):
            v1._query_ack("traction/friction/B2/obs/veh-2", forged.to_json())
        # control: a genuine observation makes the service put a genuine update
        assert v2.submit("B2", 1.0, 2.0, "both", mu=0.6, confidence=1.0)["accepted"]
        wait_for(lambda: len(seen["updates"]) == 1)
        time.sleep(0.3)
        replies = list(v2.session.get("traction/friction/B2/map?start_m=0;end_m=5",
                                      timeout=1.0))
        fmap = v2.fetch_map("B2", 0.0, 5.0)
        for sub in subs:
            sub.undeclare()
        rogue_queryable.undeclare()
    assert seen["map"] == []                       # the rogue map put reached nobody
    assert len(seen["updates"]) == 1 and b"ROGUE" not in seen["updates"][0]
    assert json.loads(seen["updates"][0])["schema"] == "traction.friction.signed"
    assert [r.ok.payload.to_bytes()[:40] for r in replies if r.ok is not None] != [] and \
        all(b"ROGUE" not in r.ok.payload.to_bytes() for r in replies if r.ok is not None)
    assert [(s.start_m, s.end_m, s.mu_left, s.mu_right) for s in fmap.segments] == [
        (1.0, 2.0, 0.6, 0.6)]                      # the forged mu=0.1 was never fused


def test_operator_reads_stats_vehicle_does_not(secure_cloud: tuple[Path, str]) -> None:
    certs, endpoint = secure_cloud
    operator = open_session(config(certs, endpoint, "svc-s"), "operator")
    try:
        replies = list(operator.get("traction/service/svc-s/stats", timeout=1.0))
        stats = json.loads(replies[0].ok.payload.to_bytes())
    finally:
        operator.close()
    assert stats["service_id"] == "svc-s" and stats["accepted_total"] >= 0
    with vehicle(certs, endpoint, "veh-1") as v1, \
            pytest.raises(CloudRequestError, match="no stats"):
        v1.stats("svc-s")


def test_wrong_credentials_cannot_connect(secure_cloud: tuple[Path, str],
                                          tmp_path: Path) -> None:
    certs, endpoint = secure_cloud
    password = json.loads((certs / "credentials" / "veh-1.json").read_text())["password"]
    attempts = {
        "wrong password": config(certs, endpoint, None, user="veh-1", password=password + "x"),
        "unknown user": config(certs, endpoint, None, user="veh-99", password=password),
        "no credentials": config(certs, endpoint, None),
    }
    foreign = make_certs(tmp_path / "foreign", vehicles=("veh-1",))
    attempts["foreign CA"] = config(foreign["ca.pem"].parent, endpoint, "veh-1")
    plain = zenoh.Config.from_json5(json.dumps({
        "mode": "client", "connect": {"endpoints": [endpoint.replace("tls/", "tcp/")],
                                      "timeout_ms": 1000},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"auth": {"usrpwd": {"user": "veh-1", "password": password}}}}))
    attempts["plain TCP"] = plain
    for what, cfg in attempts.items():
        with pytest.raises(CloudConnectionError):
            session = open_session(cfg, what)
            session.close()


def test_secure_mesh_two_shards_behind_an_acl_router(tmp_path: Path,
                                                     processes: list[ServiceProcess]) -> None:
    """Vehicles reach two services (TLS, login) through a router that enforces the ACL."""
    certs = tmp_path / "certs"
    make_certs(certs, services=("svc-a", "svc-b"), vehicles=("veh-1",))
    hub = f"tls/127.0.0.1:{free_port()}"
    processes.append(ServiceProcess(["router", "--certs-dir", str(certs), "--listen", hub],
                                    tmp_path / "hub.log"))
    for name, road in (("svc-a", "A1"), ("svc-b", "B7")):
        processes.append(ServiceProcess(
            ["serve", "--certs-dir", str(certs), "--upstream-only", "--connect", hub,
             "--db", str(tmp_path / f"{name}.sqlite"), "--service-id", name, "--roads", road],
            tmp_path / f"{name}.log"))
    for proc in processes:
        proc.wait_log("ready")
    with vehicle(certs, hub, "veh-1") as v1:
        for road, mu in (("A1", 0.2), ("B7", 0.9)):
            deadline = time.monotonic() + 10.0
            while True:  # each service may still be joining the mesh
                try:
                    ack = v1.submit(road, 1.0, 2.0, "both", mu=mu, confidence=1.0)
                    break
                except CloudRequestError:
                    assert time.monotonic() < deadline, f"no service for {road} joined"
            assert ack["accepted"]
        a1, b7 = v1.fetch_body("A1", 0.0, 5.0), v1.fetch_body("B7", 0.0, 5.0)
        with pytest.raises(CloudRequestError, match="no stats"):
            v1.stats("svc-a")
    assert [(a1.service_id, a1.left[0].mu), (b7.service_id, b7.left[0].mu)] == [
        ("svc-a", 0.2), ("svc-b", 0.9)]
