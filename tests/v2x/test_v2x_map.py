"""The verified cloud map reaches the preview through v2x_bridge, and live updates follow it.

A real service process (loopback) seeded like step-mu: mu 1.0 on [0, 1) m, 0.3 on [1, 50) m.
The bridge (a Zenoh client) fetches, verifies and publishes it; friction_map_server, with no
file map, previews it for the states a probe publishes at 50 Hz (the vehicle rolling at
2 m/s). Then another vehicle's observation changes [20, 21) m and the update arrives.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
from traction_msgs.msg import FrictionEstimate, FrictionPreview
from v2x_helpers import OK, ROAD, SERVICE_ID, start_v2x_nodes, wait_connected, wait_for

from traction_control.nodes import qos, topics

SPEED_MPS = 2.0


def test_the_verified_cloud_map_is_previewed_and_updates_follow(
        service, group, probe, node_executables: Path, repo: Path, domain_env: dict,
        tmp_path: Path) -> None:
    service.seed([(0.0, 1.0, 1.0), (1.0, 50.0, 0.3)])
    start_v2x_nodes(group, node_executables, repo, domain_env, tmp_path,
                    bridge=service.bridge_params())
    started = time.monotonic()
    maps = wait_for(lambda: probe.messages(topics.V2X_FRICTION_MAP), 30.0, "the V2X map")
    first = maps[0]
    assert first.verified and first.road_id == ROAD and first.source == f"cloud {SERVICE_ID}"
    assert [(s.start, s.end, s.mu_left, s.mu_right) for s in first.segments] == \
        [(0.0, 1.0, 1.0, 1.0), (1.0, 50.0, 0.3, 0.3)]
    assert all(math.isclose(s.confidence, 1.0 - math.exp(-1.0), rel_tol=1e-3)
               for s in first.segments)  # one observation of weight 1 per cell
    assert math.isnan(first.default_mu)
    print(f"\nbridge start -> first verified map {time.monotonic() - started:.2f} s")

    wait_connected(probe)
    probe.drive(lambda t: (min(SPEED_MPS * t, 0.6), SPEED_MPS))  # waits at 0.6 m, 2 m/s
    wait_for(lambda: [p for p in probe.messages(topics.FRICTION_PREVIEW)
                      if p.mode == FrictionPreview.MODE_PREVIEW], 20.0, "a preview")
    time.sleep(0.5)
    previews = [p for p in probe.messages(topics.FRICTION_PREVIEW)
                if p.mode == FrictionPreview.MODE_PREVIEW and p.distance[0] >= 0.55]
    assert previews, "no preview at 0.6 m"
    p = previews[-1]
    distance, mu = np.array(p.distance), np.array(p.mu_right)
    # the patch is seen coming: mu 1.0 under the wheels, 0.3 where the horizon passes 1.0 m
    np.testing.assert_array_equal(mu, np.where(distance >= 1.0, 0.3, 1.0))
    assert p.mu_now_right == 1.0 and (distance >= 1.0).any() and p.reason == ""
    status = probe.messages(topics.V2X_STATUS)[-1]
    assert status.link_up and status.map_held and status.map_start == 0.0
    assert status.map_end >= 100.0 and status.detail == "" and status.maps_rejected == 0
    server = probe.status("friction_map_server")
    assert server is not None and server[0] == OK and server[2]["link"] == "up"
    assert server[2]["v2x_map"].startswith(f"v2x cloud {SERVICE_ID}")
    assert probe.messages(topics.FRICTION_MAP)[-1].source.startswith("v2x cloud")
    # the bridge hears the on-board estimates: a reliable reader, so their writer is
    # reliable in realtime too, where the rest of the control chain is best effort
    wait_for(lambda: float(probe.value("v2x_bridge", f"rate {topics.FRICTION_ESTIMATE}",
                                       "0")) > 10.0, 10.0, "the bridge to hear the estimates")

    seen = len(probe.messages(topics.V2X_FRICTION_MAP))
    with service.client("veh-other") as other:  # another vehicle feels 0.9 on [20, 21) m
        submitted = time.monotonic()
        assert other.submit(ROAD, 20.0, 21.0, "both", mu=0.9, confidence=1.0)["accepted"]

    def updated():
        for received, msg in probe.timed(topics.V2X_FRICTION_MAP)[seen:]:
            for s in msg.segments:
                if s.start <= 20.5 < s.end and s.mu_right != 0.3:
                    return received, msg, s
        return None
    received, msg, segment = wait_for(updated, 10.0, "the update")
    assert msg.verified and msg.version > first.version
    assert segment.mu_left == segment.mu_right
    assert math.isclose(segment.mu_right, 0.6, abs_tol=1e-3)  # (0.3 + 0.9) / 2, equal weights
    print(f"observation accepted -> updated map on /v2x/friction_map {received - submitted:.3f} s")

    garbage = probe.node.create_publisher(FrictionEstimate, topics.FRICTION_ESTIMATE,
                                          qos.CONTROL)
    garbage.publish(FrictionEstimate(position=math.nan, speed=2.0))  # a broken estimator
    wait_for(lambda: int(probe.value("v2x_bridge", f"rejected {topics.FRICTION_ESTIMATE}",
                                     "0")) >= 1, 10.0, "the malformed estimate to be counted")
    assert group.processes["v2x_bridge"].running() and probe.status("v2x_bridge")[0] == OK
