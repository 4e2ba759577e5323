"""Unsigned and wrongly signed maps never reach the controller (its preview).

A rogue Zenoh session answers the map queries and puts updates with a grippy road
(mu 1.5 everywhere): unsigned, signed with a key the vehicle does not trust, and a genuine
envelope whose body was changed after signing. A rogue ROS participant also publishes an
unverified map on /v2x/friction_map. The preview is the only way friction reaches
nmpc_controller, so it is what is checked: it never carries the forged mu.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import zenoh
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey
from traction_msgs.msg import FrictionMap, FrictionPreview, FrictionSegment
from v2x_helpers import (ROAD, SERVICE_ID, CloudService, free_port, start_v2x_nodes,
                         wait_connected, wait_for)

from traction_control.cloud import keys
from traction_control.cloud.schema import MapBody, SideRun
from traction_control.cloud.signing import Signer, load_private_key
from traction_control.cloud.zenoh_config import insecure_config
from traction_control.nodes import qos, topics

FORGED_MU = 1.5


def _body(kind: str, start_m: float, end_m: float) -> MapBody:
    run = SideRun(start_m, end_m, FORGED_MU, 0.99, 50, time.time(), time.time() + 3600.0)
    return MapBody(kind=kind, service_id=SERVICE_ID, road=ROAD, seq=10**9 + int(time.time()),
                   issued_s=time.time(), cell_m=0.25, start_m=start_m, end_m=end_m,
                   left=(run,), right=(run,))


def _forgeries(kind: str, start_m: float, end_m: float, genuine: Signer,
               rogue: Signer) -> list[bytes]:
    """Unsigned, signed by an untrusted key, and a genuine signature over another body."""
    body = _body(kind, start_m, end_m).to_json()
    envelope = json.loads(genuine.sign(b'{"a harmless":"body"}'))
    envelope["body"] = body.decode()
    return [body, rogue.sign(body), json.dumps(envelope).encode()]


class Rogue:
    """A Zenoh session that answers map queries and puts updates with forged maps."""

    def __init__(self, config: zenoh.Config, genuine: Signer) -> None:
        self.session = zenoh.open(config)
        self.genuine, self.rogue = genuine, Signer(Ed25519PrivateKey.generate())
        self.answered = 0
        self.queryable = self.session.declare_queryable(keys.map_key(ROAD), self._answer)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._put_updates, daemon=True)
        self._thread.start()

    def _answer(self, query: zenoh.Query) -> None:
        start, end = (float(query.parameters.get(n)) for n in ("start_m", "end_m"))
        for payload in _forgeries("map", start, end, self.genuine, self.rogue):
            query.reply(query.key_expr, payload)
        self.answered += 1

    def _put_updates(self) -> None:
        while not self._stop.wait(0.2):
            for payload in _forgeries("update", 0.0, 50.0, self.genuine, self.rogue):
                self.session.put(keys.updates_key(ROAD), payload)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.queryable.undeclare()
        self.session.close()


def _max_mu(previews: list[FrictionPreview]) -> float:
    return max((max(max(p.mu_left), max(p.mu_right), p.mu_now_left, p.mu_now_right)
                for p in previews), default=0.0)


def test_forged_maps_are_refused_and_only_the_signed_map_is_previewed(
        service, group, probe, node_executables: Path, repo: Path, domain_env: dict,
        tmp_path: Path) -> None:
    service.seed([(0.0, 1.0, 1.0), (1.0, 50.0, 0.3)])
    genuine = Signer(load_private_key(service.key))  # its signatures, over other bodies
    rogue = Rogue(insecure_config(mode="client", connect=[service.endpoint]), genuine)
    try:
        unverified = probe.node.create_publisher(FrictionMap, topics.V2X_FRICTION_MAP,
                                                 qos.LATCHED)
        start_v2x_nodes(group, node_executables, repo, domain_env, tmp_path,
                        bridge=service.bridge_params())
        wait_connected(probe)
        probe.drive(lambda t: (min(2.0 * t, 0.6), 2.0))
        wait_for(lambda: any(p.mode == FrictionPreview.MODE_PREVIEW
                             for p in probe.messages(topics.FRICTION_PREVIEW)), 30.0, "a preview")
        unverified.publish(FrictionMap(road_id=ROAD, source="rogue", version=99, verified=False,
                                       default_mu=FORGED_MU, segments=[FrictionSegment(
                                           start=0.0, end=100.0, mu_left=FORGED_MU,
                                           mu_right=FORGED_MU, confidence=1.0)]))
        wait_for(lambda: int(probe.value("v2x_bridge", "rejected signature", "0")) >= 6, 10.0,
                 "the forged updates to be refused")
        wait_for(lambda: int(probe.value("friction_map_server",
                                         f"rejected {topics.V2X_FRICTION_MAP}", "0")) >= 1,
                 10.0, "the unverified ROS map to be refused")
        time.sleep(1.0)  # more forged updates, more previews
    finally:
        rogue.close()
    assert rogue.answered >= 1  # the bridge's query reached the rogue, too
    bridge_maps = [m for m in probe.messages(topics.V2X_FRICTION_MAP) if m.source != "rogue"]
    assert bridge_maps and all(m.verified and m.source == f"cloud {SERVICE_ID}"
                               for m in bridge_maps)
    assert max(max((s.mu_left, s.mu_right)) for m in bridge_maps for s in m.segments) == 1.0
    previews = probe.messages(topics.FRICTION_PREVIEW)
    assert len(previews) > 50 and _max_mu(previews) == 1.0  # never the forged 1.5
    assert any(0.3 in p.mu_right for p in previews if p.mode == FrictionPreview.MODE_PREVIEW)
    assert int(probe.value("v2x_bridge", "maps_rejected")) >= 6
    print(f"\nrefused by the bridge: {probe.value('v2x_bridge', 'maps_rejected')} "
          f"(signature {probe.value('v2x_bridge', 'rejected signature')}); previews "
          f"{len(previews)}, max mu {_max_mu(previews)}")


def test_with_only_forged_maps_there_is_no_map_and_no_preview(
        group, probe, node_executables: Path, repo: Path, domain_env: dict,
        tmp_path: Path) -> None:
    trusted = CloudService(tmp_path / "keys")  # keys only: the real service never runs
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    rogue = Rogue(insecure_config(mode="router", listen=[endpoint]),
                  Signer(load_private_key(trusted.key)))
    try:
        start_v2x_nodes(group, node_executables, repo, domain_env, tmp_path, bridge={
            **trusted.bridge_params(), "connect": endpoint, "retry_period_s": 0.2})
        wait_connected(probe)
        probe.drive(lambda t: (min(2.0 * t, 0.6), 2.0))
        wait_for(lambda: int(probe.value("v2x_bridge", "fetch_failures", "0")) >= 3, 20.0,
                 "three refused fetches")
        wait_for(lambda: len(probe.messages(topics.FRICTION_PREVIEW)) > 50, 10.0, "previews")
    finally:
        rogue.close()
    assert probe.messages(topics.V2X_FRICTION_MAP) == []
    previews = probe.messages(topics.FRICTION_PREVIEW)
    assert all(p.mode == FrictionPreview.MODE_FALLBACK and p.reason == "no V2X map yet"
               for p in previews)
    assert _max_mu(previews) == 1.0  # unknown_mu under the wheels, never the forged 1.5
    status = probe.messages(topics.V2X_STATUS)[-1]
    assert status.link_up and not status.map_held and status.maps_rejected >= 9
    assert "every reply was rejected" in status.detail
