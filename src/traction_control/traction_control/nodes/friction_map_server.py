"""``friction_map_server``: which friction the controller may trust, sampled along the horizon.

Wraps the core :class:`~traction_control.friction.arbiter.FrictionArbiter` (the rules the
in-process loop uses: V2X map over the file map, map validity, link timeout, contradiction
with the wheels) and :class:`~traction_control.friction.preview.PreviewSampler` (eq. 18-21).
Its inputs: the file map (``map_file``, or the scenario's controller map), the V2X map
(``/v2x/friction_map``, latched, from ``v2x_bridge``), the bridge's heartbeat
(``/v2x/status``) and, with ``v2x_enabled``, the on-board friction estimate
(:class:`~traction_control.estimation.friction_estimator.FrictionEstimator`, run here on
every ``/vehicle/state`` and published on ``/friction/estimate`` for the bridge to upload).
The merged map in use is republished on ``/friction/map`` whenever it changes.

Times (map receipt, heartbeats, estimates) are on the node's clock: sim time in lockstep,
as the in-process loop's arbiter runs on the sample time. Without ``v2x_enabled`` nothing
is estimated, and the file-only preview is exactly the in-process loop's.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from typing import Sequence

import numpy as np
from rclpy.node import Node
from traction_msgs.msg import FrictionEstimate as FrictionEstimateMsg
from traction_msgs.msg import FrictionMap as FrictionMapMsg
from traction_msgs.msg import FrictionPreview as FrictionPreviewMsg
from traction_msgs.msg import V2xStatus, VehicleState

from traction_control.control.nmpc import make_model
from traction_control.control.reference_slip import ReferenceSlipMap
from traction_control.errors import FrictionMapError
from traction_control.estimation.friction_estimator import FrictionEstimator
from traction_control.friction.arbiter import (DEFAULT_SETTINGS, ArbiterSettings, Arbitration,
                                               FrictionArbiter)
from traction_control.friction.map import FrictionMap
from traction_control.friction.preview import PreviewSampler
from traction_control.nodes import convert, qos, topics, v2x_messages, wire
from traction_control.nodes.context import load_context
from traction_control.nodes.diagnostics import OK, WARN, Diagnostics, InputWatch, now_ns
from traction_control.nodes.params import COMMON, INPUT_TIMEOUT, ParameterTable, ParamSpec
from traction_control.params import load_yaml
from traction_control.sim.stack import compensated_delay

MAP_FILE = ParamSpec("map_file", "", "YAML friction map (default_mu, segments as in a "
                     "scenario's road); '' = the scenario's controller map (see scenario_map)")
SCENARIO_MAP = ParamSpec("scenario_map", True, "with map_file '': the scenario's controller "
                         "map is the file map (false: no file map, V2X only)")
V2X_ENABLED = ParamSpec("v2x_enabled", False, "a v2x_bridge is part of the set-up: the "
                        "preview needs its verified map and its link heartbeat (/v2x/status); "
                        "the on-board friction estimator runs (contradictions, "
                        "/friction/estimate for uploading)")
MAP_MAX_AGE = ParamSpec("map_max_age_s", 0.0, "a V2X map received longer ago than this (node "
                        "clock) is stale: its stretch falls back to the file map and, with "
                        "v2x_enabled, the preview is refused [s]; 0 = never stale",
                        limits=(0.0, 86400.0), live=True)
LINK_TIMEOUT = ParamSpec("link_timeout_s", 1.0, "v2x_enabled: no /v2x/status with link_up for "
                         "this long (node clock) and the link is down, the preview refused [s]",
                         limits=(0.01, 600.0), live=True)
CONTRADICTION_MU = ParamSpec("contradiction_mu", 0.15, "v2x_enabled: a confident on-board "
                             "estimate this far from the map under the wheel contradicts it [-]",
                             limits=(0.01, 1.5), live=True)
DISTRUST_LENGTH = ParamSpec("distrust_length_m", 20.0, "road ahead distrusted (preview refused) "
                            "after a contradiction [m]", limits=(0.0, 1e4), live=True)


def load_map_file(path: str) -> FrictionMap:
    """A map from a YAML file with ``segments`` and optionally ``default_mu``.

    Raises:
        ConfigError / FrictionMapError: naming the file and the malformed field.
    """
    data = load_yaml(path)
    if not isinstance(data, dict) or "segments" not in data:
        raise FrictionMapError(f"{path}: expected a mapping with 'segments' (and 'default_mu')")
    return FrictionMap.from_dicts(data["segments"], default_mu=float(data.get("default_mu", "nan")),
                                  where=path)


class FrictionMapServer(Node):
    """Arbitrates the friction sources and samples mu and sigma_ref for every state estimate.

    Subscribes /vehicle/state, /v2x/friction_map (transient local) and /v2x/status;
    publishes /traction/friction_preview, /friction/map (transient local) and, with
    v2x_enabled, /friction/estimate. The preview is refused (MODE_FALLBACK, the reason in
    the message and on /diagnostics; the controller then reports map-fallback) while there
    is no map, the V2X map is stale, the link is down or the wheels contradict the map
    ahead; it returns to MODE_PREVIEW when good data returns. With v2x_enabled an
    unverified V2X map is refused and counted.
    """

    PARAMETERS = COMMON + (INPUT_TIMEOUT, MAP_FILE, SCENARIO_MAP, V2X_ENABLED, MAP_MAX_AGE,
                           LINK_TIMEOUT, CONTRADICTION_MU, DISTRUST_LENGTH)

    def __init__(self) -> None:
        super().__init__("friction_map_server")
        self.params = ParameterTable(self, self.PARAMETERS)
        context = load_context(self.params)
        settings = context.controller
        self.uses_preview = context.configuration in ("preview", "preview-nocomp")
        self.dt_delay = compensated_delay(context.configuration, context.vehicle)
        self.reach_s = settings.horizon.horizon_s + self.dt_delay  # as VehicleStack
        self.sampler = PreviewSampler(ReferenceSlipMap(context.vehicle.tire,
                                                       settings.reference_slip),
                                      settings.horizon.horizon_steps, settings.horizon.step_s)
        path = str(self.params["map_file"])
        file_map, self.file_source = None, "none"
        if path:
            file_map, self.file_source = load_map_file(path), path
        elif self.params["scenario_map"] and context.scenario is not None:
            file_map, self.file_source = context.controller_map, f"scenario {context.scenario.name}"
        self.v2x_enabled = bool(self.params["v2x_enabled"])
        # the link's silence on the wall clock, as the bridge's heartbeat (the node may run
        # on simulated time, faster than real time)
        self.arbiter = FrictionArbiter(self.arbiter_settings(), file_map=file_map,
                                       v2x_expected=self.v2x_enabled, link_clock=time.monotonic)
        self.estimator = (FrictionEstimator(make_model(context.vehicle, settings),
                                            context.vehicle.tire) if self.v2x_enabled else None)
        self.v2x_source = ""          # "v2x <issuer> v<version>" of the last V2X map accepted
        self.v2x_received_s = math.nan  # node clock when it arrived [s]
        self.link_detail = "no heartbeat yet"
        self.position_m = 0.0         # last state's S [m]
        self.map_key: tuple[str, str] | None = None  # what /friction/map last showed
        self.refused = ""             # reason the preview is refused now ('' = allowed)
        self.version = 0
        self.sequence = 0
        self.diag = Diagnostics(self, self.params["diagnostics_period_s"], extra=self.report)
        self.watch = self.diag.watch = InputWatch(self, {"state": self.params["input_timeout_s"]})
        control = qos.control_profile(bool(self.params["lockstep"]))
        self.preview_pub = self.diag.endpoint(wire.publisher(
            self, FrictionPreviewMsg, topics.FRICTION_PREVIEW, control))
        self.map_pub = self.diag.endpoint(self.create_publisher(
            FrictionMapMsg, topics.FRICTION_MAP, qos.LATCHED))
        self.estimate_pub = None
        if self.v2x_enabled:
            self.estimate_pub = self.diag.endpoint(self.create_publisher(
                FrictionEstimateMsg, topics.FRICTION_ESTIMATE, qos.CONTROL))
        self.diag.subscribe(VehicleState, topics.VEHICLE_STATE, self.on_state, control)
        self.diag.endpoint(self.create_subscription(FrictionMapMsg, topics.V2X_FRICTION_MAP,
                                                    self.on_v2x_map, qos.LATCHED))
        self.diag.endpoint(self.create_subscription(V2xStatus, topics.V2X_STATUS,
                                                    self.on_status, qos.CONTROL))
        self.publish_map(self.arbitrate(reach_m=0.0))
        self.diag.values.update(ready="true", state="running")
        ready = file_map is not None or self.v2x_enabled
        self.diag.set_status(OK if ready else WARN, "ready" if ready else "no friction map")

    # ------------------------------------------------------------------ arbitration
    def arbiter_settings(self) -> ArbiterSettings:
        """The arbiter's thresholds from the (live) parameters."""
        max_age = float(self.params["map_max_age_s"])
        return dataclasses.replace(
            DEFAULT_SETTINGS, map_validity_s=max_age if max_age > 0.0 else math.inf,
            link_timeout_s=float(self.params["link_timeout_s"]),
            contradiction_mu=float(self.params["contradiction_mu"]),
            distrust_length_m=float(self.params["distrust_length_m"]))

    def now_s(self) -> float:
        """The node's clock [s] (sim time under use_sim_time)."""
        return now_ns(self) * 1e-9

    def arbitrate(self, reach_m: float) -> Arbitration:
        """The arbiter's answer at the last position, with the current thresholds."""
        settings = self.arbiter_settings()
        if settings != self.arbiter.settings:
            self.arbiter.settings = settings
        return self.arbiter.arbitrate(self.now_s(), self.position_m, reach_m)

    def problem(self, arbitration: Arbitration) -> str:
        """Why mu ahead may not be used ('' when it may)."""
        if self.arbiter.file_map is None and not self.v2x_source and not self.v2x_enabled:
            return "no friction map"
        return arbitration.reason

    # ------------------------------------------------------------------ inputs
    def on_v2x_map(self, msg: FrictionMapMsg) -> None:
        """Take a valid V2X map; refuse a malformed (or, with v2x_enabled, unverified) one."""
        self.diag.tick(topics.V2X_FRICTION_MAP)
        if self.v2x_enabled and not msg.verified:
            self.diag.reject(topics.V2X_FRICTION_MAP, f"map v{msg.version} from {msg.source!r} "
                             "is not verified (the bridge checks its signature)")
            return
        try:
            fmap = convert.friction_map(msg)
        except FrictionMapError as exc:
            self.diag.reject(topics.V2X_FRICTION_MAP, str(exc))
            return
        self.v2x_received_s = self.now_s()
        self.arbiter.set_v2x_map(fmap, self.v2x_received_s)
        self.v2x_source = f"v2x {msg.source} v{msg.version}"
        self.map_key = None  # a new map: show it
        self.publish_map(self.arbitrate(reach_m=0.0))

    def on_status(self, msg: V2xStatus) -> None:
        """The bridge's heartbeat: the link is alive while it says so."""
        self.diag.tick(topics.V2X_STATUS)
        if msg.link_up:
            self.arbiter.heard_from_link(self.now_s())
        self.link_detail = "up" if msg.link_up else f"down: {msg.detail or 'no router'}"

    def on_state(self, msg: VehicleState) -> None:
        """Arbitrate, sample the preview for one state estimate and publish it."""
        state = convert.vehicle_state(msg)
        if not self.diag.accept(topics.VEHICLE_STATE, state.is_finite(), "state"):
            return
        self.position_m = state.position_m
        estimates = self.estimator.update(state) if self.estimator is not None else None
        if estimates is not None:
            self.arbiter.observe(self.now_s(), state.position_m,
                                 (estimates[0].mu, estimates[1].mu),
                                 (estimates[0].confidence, estimates[1].confidence))
        arbitration = self.arbitrate(reach_m=max(state.speed_mps, 0.0) * self.reach_s)
        problem = self.problem(arbitration)
        preview = self.sampler.sample(arbitration.friction_map, state.position_m, state.speed_mps,
                                      np.array([state.fz_fl, state.fz_fr]),
                                      preview=self.uses_preview and not problem,
                                      dt_delay=self.dt_delay,
                                      mu_now=arbitration.mu_now if problem else None)
        if problem:
            mode = FrictionPreviewMsg.MODE_FALLBACK
        else:
            mode = (FrictionPreviewMsg.MODE_PREVIEW if self.uses_preview
                    else FrictionPreviewMsg.MODE_CURRENT)
        self.note_refusal(problem)
        self.sequence += 1
        self.preview_pub.publish(wire.encoded(convert.preview_msg(
            preview, msg.header.stamp, self.sequence, mode=mode, reason=problem)))
        self.diag.tick(topics.FRICTION_PREVIEW)
        if estimates is not None and self.estimate_pub is not None:
            self.estimate_pub.publish(v2x_messages.estimate_msg(
                estimates, state.speed_mps, preview, msg.header.stamp, self.sequence))
            self.diag.tick(topics.FRICTION_ESTIMATE)
        self.publish_map(arbitration)

    # ------------------------------------------------------------------ outputs
    def note_refusal(self, problem: str) -> None:
        """Count and log changes between preview allowed and refused; set the status."""
        if problem and problem != self.refused:
            self.diag.count("preview_refusals")
            self.get_logger().warning(f"preview refused: {problem}")
        elif self.refused and not problem:
            self.get_logger().info("preview allowed again")
        if problem:
            self.diag.count("steps_refused")
        self.refused = problem
        self.diag.set_status(WARN if problem else OK, problem or "running")

    def publish_map(self, arbitration: Arbitration) -> None:
        """Publish the merged map in use (latched) when it differs from the last one shown."""
        v2x = arbitration.source in ("v2x", "mixed")
        key = (arbitration.source, self.v2x_source if v2x else "")
        if key == self.map_key or (arbitration.source == "none" and self.map_key is None
                                   and not self.v2x_source):
            return
        self.map_key = key
        self.version += 1
        source = self.v2x_source if v2x else self.file_source
        self.map_pub.publish(convert.friction_map_msg(
            arbitration.friction_map, road_id="scenario", source=source, version=self.version,
            now=self.get_clock().now().to_msg()))

    def report(self) -> dict[str, str]:
        """Key/values for /diagnostics: map in use, link, V2X map age, preview, contradictions."""
        age = self.now_s() - self.v2x_received_s
        return {"map": self.v2x_source if self.map_key and self.map_key[1] else self.file_source,
                "map_version": str(self.version),
                "v2x_map": self.v2x_source or "none",
                "v2x_map_age_s": f"{age:.3f}" if math.isfinite(age) else "",
                "link": self.link_detail if self.v2x_enabled else "not used",
                "preview": f"refused: {self.refused}" if self.refused else "allowed",
                "contradictions": str(self.arbiter.contradictions)}


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run traction_control friction_map_server``."""
    from traction_control.nodes.runtime import run_node
    return run_node(FrictionMapServer, "friction_map_server", args)


if __name__ == "__main__":
    sys.exit(main())
