"""A map the wheels contradict refuses the preview for that stretch; what they felt is uploaded.

The cloud says the step-mu step is at 3 m; the road has it at 1 m. The probe replays the state
estimates of an in-process NMPC run of step-mu at up to 200 Hz, each once the previous one's
preview is back (as in the lockstep graph), so friction_map_server's
on-board estimator sees the wheels on mu 0.3 where the map says 1.0: preview refused ("map
contradicted by the wheels") with mu now from the estimate, and back to preview once the
wheels agree with the map again (beyond 3 m plus distrust_length_m). Then the bridge's
~/upload sends the observations and the service's map moves toward what the wheels felt.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from traction_msgs.msg import FrictionPreview
from v2x_helpers import ROAD, start_v2x_nodes, wait_connected, wait_for

from traction_control.nodes import convert, topics
from traction_control.sim.experiment import Setup, run
from traction_control.sim.scenario import load_scenario

CONTRADICTED = "map contradicted by the wheels"


def _settled(probe) -> list | None:
    """The previews once none arrived for 0.5 s."""
    timed = probe.timed(topics.FRICTION_PREVIEW)
    if timed and time.monotonic() - timed[-1][0] > 0.5:
        return [m for _, m in timed]
    return None


@pytest.fixture(scope="module")
def nmpc_states() -> list:
    """The state estimates of an in-process NMPC run of step-mu, as messages."""
    states = []
    run(Setup.load(), load_scenario("step-mu"), "nmpc",
        on_step=lambda out: states.append(out.state))
    return [convert.vehicle_state_msg(s, k + 1) for k, s in enumerate(states)]


def test_contradicted_map_refuses_the_stretch_then_preview_returns_and_uploads_teach_the_cloud(
        service, group, probe, node_executables: Path, repo: Path, domain_env: dict,
        tmp_path: Path, nmpc_states: list) -> None:
    service.seed([(0.0, 3.0, 1.0), (3.0, 50.0, 0.3)])
    start_v2x_nodes(group, node_executables, repo, domain_env, tmp_path,
                    bridge={**service.bridge_params(), "upload_period_s": 3600.0},
                    map_server={"distrust_length_m": 1.0, "lockstep": True})  # queue, not drop
    wait_connected(probe)
    wait_for(lambda: probe.value("friction_map_server", "v2x_map") != "none", 20.0, "the map")
    probe.replay(nmpc_states, step_s=0.005, answered_on=topics.FRICTION_PREVIEW)
    previews = wait_for(lambda: _settled(probe), 20.0, "the previews to stop")
    assert len(previews) == len(nmpc_states)  # one per state, none lost or doubled
    by_stamp = {convert.nanoseconds(m.header.stamp): m.position for m in nmpc_states}
    position = np.array([by_stamp[convert.nanoseconds(p.source_stamp)] for p in previews])
    refused = np.array([p.mode == FrictionPreview.MODE_FALLBACK for p in previews])
    reasons = {p.reason for p in previews if p.mode == FrictionPreview.MODE_FALLBACK}
    assert reasons == {CONTRADICTED}, reasons
    assert not refused[position < 1.0].any()  # the map is right up to the real step
    first, last = position[refused].min(), position[refused].max()
    assert 1.0 <= first < 1.5 and 2.5 < last < 4.5, (first, last)
    assert not refused[position > 4.5].any() and (position > 4.5).sum() > 20  # preview is back
    fallback = [p for p in previews if p.mode == FrictionPreview.MODE_FALLBACK]
    mu_now = np.array([p.mu_now_right for p in fallback])
    assert abs(np.median(mu_now) - 0.3) < 0.05  # mu now from the wheels, not the map's 1.0
    assert all(np.all(np.array(p.mu_right) == p.mu_now_right) for p in fallback)  # current mu
    assert int(probe.value("friction_map_server", "contradictions")) >= 10
    assert int(probe.value("friction_map_server", "preview_refusals")) >= 1
    estimates = probe.messages(topics.FRICTION_ESTIMATE)
    assert len(estimates) >= 0.9 * len(nmpc_states)

    reply = probe.trigger(topics.V2X_UPLOAD_SERVICE)
    queued = int(reply.message.split()[1])
    assert reply.success and queued >= 10, reply.message
    wait_for(lambda: int(probe.value("v2x_bridge", "uploads_done", "0")) >= queued, 20.0,
             "the uploads")
    assert int(probe.value("v2x_bridge", "uploads_accepted")) == queued
    with service.client("reader") as reader:
        learned = reader.fetch_map(ROAD, 0.0, 50.0)
    mu_at_2m = learned.sample(2.0)[:, 0]
    assert np.all(mu_at_2m < 0.85), mu_at_2m  # was 1.0; the wheels felt 0.3
    print(f"\nrefused from {first:.2f} m to {last:.2f} m ({refused.sum()} of {len(previews)} "
          f"previews), median mu now {np.median(mu_now):.3f}; uploaded {queued} observations, "
          f"the cloud's mu at 2 m {mu_at_2m[0]:.3f} / {mu_at_2m[1]:.3f}")
