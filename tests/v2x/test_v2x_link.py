"""A lost link ends in non-preview mode within its timeout; preview returns with the link.

The cloud service process is killed (SIGKILL: its TCP links drop), later restarted on the
same endpoint with the same store and key; then the bridge process itself is killed (its
heartbeat stops). Times are measured from the kill to the first preview in fallback, as
the probe receives them; ``link_timeout_s`` is friction_map_server's default, 1 s.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

from traction_msgs.msg import FrictionPreview
from v2x_helpers import OK, WARN, start_v2x_nodes, wait_connected, wait_for

from traction_control.nodes import topics

LINK_TIMEOUT_S = 1.0
HEARTBEAT_S = 0.1


def _first(probe, since: float, mode: int, reason: str = "") -> float | None:
    """Receipt time of the first preview after ``since`` in ``mode`` with ``reason`` in it."""
    for received, p in probe.timed(topics.FRICTION_PREVIEW):
        if received > since and p.mode == mode and reason in p.reason:
            return received
    return None


def test_link_loss_refuses_the_preview_within_the_timeout_and_recovery_restores_it(
        service, group, probe, node_executables: Path, repo: Path, domain_env: dict,
        tmp_path: Path) -> None:
    service.seed([(0.0, 1.0, 1.0), (1.0, 50.0, 0.3)])
    start_v2x_nodes(group, node_executables, repo, domain_env, tmp_path,
                    bridge={**service.bridge_params(), "retry_period_s": 0.2})
    wait_connected(probe)
    probe.drive(lambda t: (min(2.0 * t, 0.6), 2.0))
    wait_for(lambda: _first(probe, 0.0, FrictionPreview.MODE_PREVIEW), 30.0, "preview")

    killed = time.monotonic()
    service.kill()
    down = wait_for(lambda: _first(probe, killed, FrictionPreview.MODE_FALLBACK,
                                   "V2X link down"), 5.0, "fallback after the service died")
    # no preview between the last heartbeat and the timeout, fallback at it
    assert LINK_TIMEOUT_S - 2 * HEARTBEAT_S < down - killed <= LINK_TIMEOUT_S + 0.5, \
        down - killed
    reported = [s for t, s in probe.timed(topics.V2X_STATUS) if t > killed and not s.link_up]
    assert reported and "no router" in reported[0].detail
    wait_for(lambda: (probe.status("friction_map_server") or (0, "", {}))[:2]
             == (WARN, "V2X link down"), 5.0, "WARN on /diagnostics")
    assert probe.value("friction_map_server", "preview") == "refused: V2X link down"

    restarted = time.monotonic()
    service.start()
    back = wait_for(lambda: _first(probe, restarted, FrictionPreview.MODE_PREVIEW), 20.0,
                    "preview after the service came back")
    wait_for(lambda: (probe.status("friction_map_server") or (1, "", {}))[:2]
             == (OK, "running"), 5.0, "OK on /diagnostics")
    wait_for(lambda: int(probe.value("v2x_bridge", "fetches", "0")) >= 2, 5.0,
             "the map fetched again after the outage (updates may have been missed)")
    assert int(probe.value("friction_map_server", "preview_refusals")) == 1

    bridge_killed = time.monotonic()
    group.kill("v2x_bridge", signal.SIGKILL)
    silent = wait_for(lambda: _first(probe, bridge_killed, FrictionPreview.MODE_FALLBACK,
                                     "V2X link down"), 5.0, "fallback after the bridge died")
    assert silent - bridge_killed <= LINK_TIMEOUT_S + 0.5, silent - bridge_killed
    print(f"\nservice killed -> fallback {down - killed:.3f} s; service restarted -> preview "
          f"{back - restarted:.3f} s; bridge killed -> fallback {silent - bridge_killed:.3f} s")
