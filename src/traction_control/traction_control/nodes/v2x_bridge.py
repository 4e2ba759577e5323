"""``v2x_bridge``: the vehicle's link to the friction cloud over Zenoh.

Connects to the cloud friction service as a Zenoh client (TLS and login by default:
``config/zenoh/vehicle.json5`` and the vehicle's credentials), keeps the verified map of the
road ahead (:class:`~traction_control.nodes.v2x_link.CloudLink`: from ``behind_m`` behind
the vehicle to ``lookahead_m`` beyond the horizon's reach at the current speed, followed by
live updates) and publishes it on ``/v2x/friction_map`` for ``friction_map_server``, with a
heartbeat on ``/v2x/status``. Every map and update is verified (Ed25519 signature against
``trusted_keys``, schema, road, range, age) by the client before it can be published; refused
ones are counted on ``/diagnostics`` and never published.

Uploads: the on-board estimates (``/friction/estimate``) are collected by the core
:class:`~traction_control.estimation.observations.ObservationBuilder`; every
``upload_period_s`` the cells the vehicle has left behind are submitted (acknowledged), and
all that remain on ``~/upload`` (std_srvs/Trigger) and when the node shuts down.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import zenoh
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger
from traction_msgs.msg import FrictionEstimate as FrictionEstimateMsg
from traction_msgs.msg import FrictionMap as FrictionMapMsg
from traction_msgs.msg import V2xStatus

from traction_control.cloud import keys
from traction_control.cloud.client import ClientSettings, FrictionCloudClient
from traction_control.cloud.schema import MAX_MAP_SPAN_M
from traction_control.cloud.signing import load_public_key
from traction_control.cloud.zenoh_config import insecure_config, load_config
from traction_control.estimation.observations import Observation, ObservationBuilder
from traction_control.friction.map import FrictionMap
from traction_control.nodes import qos, topics, v2x_messages
from traction_control.nodes.context import load_context
from traction_control.nodes.diagnostics import OK, WARN, Diagnostics
from traction_control.nodes.params import COMMON, NodeParameterError, ParameterTable, ParamSpec
from traction_control.nodes.v2x_link import CloudLink, LinkSettings
from traction_control.paths import config_dir
from traction_control.sim.stack import compensated_delay

ESTIMATES_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200,
                           reliability=ReliabilityPolicy.RELIABLE)
PARAMETERS = COMMON + (
    ParamSpec("vehicle_id", "veh-1", "this vehicle's identifier (its Zenoh user, in its "
              "observations' key)"),
    ParamSpec("road_id", "", "road to follow; '' = the scenario's name"),
    ParamSpec("zenoh_config", "", "Zenoh JSON5 client config; '' = config/zenoh/vehicle.json5"),
    ParamSpec("certs_dir", "", "keys and certificates; '' = certs/ beside the Zenoh config"),
    ParamSpec("credentials", "", "user/password JSON; '' = <certs_dir>/credentials/"
              "<vehicle_id>.json"),
    ParamSpec("trusted_keys", "", "comma-separated Ed25519 public keys (PEM) maps must be "
              "signed with; '' = <certs_dir>/map_signing.pub"),
    ParamSpec("connect", "", "comma-separated router endpoints; '' = the config's"),
    ParamSpec("insecure_loopback", False, "plain TCP, no login (tests and the demo on "
              "127.0.0.1 only; refused for any other endpoint)"),
    ParamSpec("lookahead_m", 100.0, "road fetched beyond the horizon's reach at the current "
              "speed; fetched again when less than this remains [m]", limits=(1.0, 2000.0)),
    ParamSpec("behind_m", 10.0, "road kept behind the vehicle [m]", limits=(0.0, 1000.0)),
    ParamSpec("refresh_period_s", 30.0, "the held map is fetched again this often (wall "
              "clock) [s]", limits=(0.5, 3600.0)),
    ParamSpec("heartbeat_period_s", 0.1, "/v2x/status period (wall clock) [s]",
              limits=(0.01, 5.0)),
    ParamSpec("query_timeout_s", 3.0, "a map query or acknowledged upload may take this long "
              "[s]", limits=(0.1, 60.0)),
    ParamSpec("max_map_age_s", 60.0, "maps and updates issued longer ago are refused [s]",
              limits=(1.0, 86400.0)),
    ParamSpec("retry_period_s", 1.0, "wait after a failed connect, fetch or upload [s]",
              limits=(0.1, 60.0)),
    ParamSpec("upload", True, "upload the vehicle's confident friction observations"),
    ParamSpec("upload_period_s", 5.0, "cells left behind are uploaded this often (wall "
              "clock) [s]", limits=(0.5, 3600.0)),
    ParamSpec("shutdown_upload_s", 5.0, "at shutdown, wait this long for the last uploads [s]",
              limits=(0.0, 60.0)),
)


def _paths(text: str) -> list[str]:
    return [item.strip() for item in text.split(",") if item.strip()]


class V2xBridge(Node):
    """Publishes the verified cloud map of the road ahead and uploads the vehicle's observations.

    Subscribes /friction/estimate; publishes /v2x/friction_map (transient local, verified=true)
    and /v2x/status (heartbeat: link_up, map age, counters); service ~/upload
    (std_srvs/Trigger) uploads every observation collected so far. A malformed estimate is
    refused and counted; a refused map or update is counted per reason (``rejected
    <reason>``) and never published.
    """

    PARAMETERS = PARAMETERS

    def __init__(self) -> None:
        super().__init__("v2x_bridge")
        self.params = ParameterTable(self, self.PARAMETERS)
        context = load_context(self.params)
        road = str(self.params["road_id"]) or (context.scenario.name if context.scenario else "")
        if not keys.ID_PATTERN.match(road):
            raise NodeParameterError(f"v2x_bridge: road_id={road!r} (or the scenario's name) "
                                     f"does not match {keys.ID_PATTERN.pattern}")
        self.road = road
        self.reach_s = (context.controller.horizon.horizon_s
                        + compensated_delay(context.configuration, context.vehicle))
        self.client_settings = ClientSettings(
            vehicle_id=str(self.params["vehicle_id"]),
            trusted_keys=tuple(load_public_key(p) for p in self.trusted_key_paths()),
            query_timeout_s=float(self.params["query_timeout_s"]),
            max_map_age_s=float(self.params["max_map_age_s"]))
        self.zenoh_config()  # refuse a bad configuration now, not in the worker
        self.link = CloudLink(self.connect, LinkSettings(
            road=road, refresh_period_s=float(self.params["refresh_period_s"]),
            retry_period_s=float(self.params["retry_period_s"])))
        self.builder = ObservationBuilder()
        self.position_m = 0.0
        self.speed_mps = 0.0
        self.published = (-1, math.inf)  # (link version, earliest valid_until [UNIX s]) shown
        self.sequence = 0
        self.snap = self.link.snapshot()
        self.diag = Diagnostics(self, self.params["diagnostics_period_s"], extra=self.report)
        self.map_pub = self.diag.endpoint(self.create_publisher(
            FrictionMapMsg, topics.V2X_FRICTION_MAP, qos.LATCHED))
        self.status_pub = self.diag.endpoint(self.create_publisher(
            V2xStatus, topics.V2X_STATUS, qos.CONTROL))
        self.diag.endpoint(self.create_subscription(
            FrictionEstimateMsg, topics.FRICTION_ESTIMATE, self.on_estimate, ESTIMATES_QOS))
        self.create_service(Trigger, "~/upload", self.on_upload)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(float(self.params["heartbeat_period_s"]), self.heartbeat, clock=steady)
        self.create_timer(float(self.params["upload_period_s"]), self.upload_behind, clock=steady)
        self.want_window()
        self.link.start()
        self.diag.values.update(ready="true", state="running", road=road)
        self.diag.set_status(WARN, "connecting to the friction cloud")

    # ------------------------------------------------------------------ configuration
    def zenoh_dir(self) -> Path:
        """Directory of the Zenoh config file."""
        path = str(self.params["zenoh_config"])
        return Path(path).parent if path else config_dir() / "zenoh"

    def certs_dir(self) -> Path:
        """Where the keys and credentials are."""
        return Path(str(self.params["certs_dir"]) or self.zenoh_dir() / "certs")

    def trusted_key_paths(self) -> list[str]:
        """The public keys maps may be signed with."""
        return _paths(str(self.params["trusted_keys"])) or [str(self.certs_dir()
                                                                / "map_signing.pub")]

    def zenoh_config(self) -> zenoh.Config:
        """A fresh Zenoh client config (TLS + login by default; insecure on loopback only).

        Raises:
            CloudConfigError: unreadable file, missing certificates, non-loopback insecure.
        """
        connect = _paths(str(self.params["connect"]))
        if self.params["insecure_loopback"]:
            return insecure_config(mode="client", connect=connect)
        path = str(self.params["zenoh_config"]) or str(self.zenoh_dir() / "vehicle.json5")
        credentials = (str(self.params["credentials"]) or str(
            self.certs_dir() / "credentials" / f"{self.params['vehicle_id']}.json"))
        return load_config(path, certs_dir=str(self.params["certs_dir"]) or None,
                           connect=connect or None, credentials=credentials)

    def connect(self) -> FrictionCloudClient:
        """Open a client session (called by the link's worker, retried on failure)."""
        return FrictionCloudClient.connect(self.zenoh_config(), self.client_settings)

    # ------------------------------------------------------------------ inputs
    def on_estimate(self, msg: FrictionEstimateMsg) -> None:
        """Collect one step's on-board estimates for the upload."""
        self.diag.tick(topics.FRICTION_ESTIMATE)
        problem = v2x_messages.estimate_problem(msg)
        if problem:
            self.diag.reject(topics.FRICTION_ESTIMATE, problem)
            return
        sample = v2x_messages.estimate_sample(msg)
        self.position_m, self.speed_mps = sample.estimates[0].position_m, sample.speed_mps
        if self.params["upload"]:
            # measured now, on the cloud's clock (the message's stamp may be simulated time)
            self.builder.add(sample.estimates, sample.slip_ratio, sample.sigma_ref,
                             sample.mu_assumed, sample.speed_mps, time.time())
        self.want_window()

    def want_window(self) -> None:
        """Ask the link for the road from behind the vehicle to beyond the horizon's reach."""
        lookahead = float(self.params["lookahead_m"])
        start = max(0.0, self.position_m - float(self.params["behind_m"]))
        needed = self.position_m + max(self.speed_mps, 0.0) * self.reach_s + lookahead
        self.link.want(start, needed, min(needed + lookahead, start + MAX_MAP_SPAN_M))

    # ------------------------------------------------------------------ uploads
    def queue_uploads(self, *, everything: bool) -> int:
        """Queue the observations not sent yet: the cells behind the vehicle (beyond the
        builder's fill-back reach), or ``everything``; the builder forgets the cells it
        reported (a cell the vehicle passes again is a new observation). Returns how many."""
        limit = math.inf if everything else (self.position_m - self.builder.onset_reach_m
                                             - self.builder.cell_m)
        new: list[Observation] = self.builder.take_before(limit)  # each cell reported once
        self.diag.count("observations_queued", len(new))
        return self.link.upload(new)

    def upload_behind(self) -> None:
        """Periodic upload of the cells left behind."""
        if self.params["upload"]:
            self.queue_uploads(everything=False)

    def on_upload(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        """``~/upload``: queue every observation collected so far."""
        if not self.params["upload"]:
            response.success, response.message = False, "upload is off (parameter upload)"
            return response
        queued = self.queue_uploads(everything=True)
        response.success = True
        response.message = f"queued {queued} observations ({self.link.pending()} pending)"
        return response

    # ------------------------------------------------------------------ outputs
    def heartbeat(self) -> None:
        """Publish a new map when the link has one, and the link's status."""
        snap = self.link.snapshot()
        now_wall = time.time()
        if snap.friction_map is not None and (snap.version != self.published[0]
                                              or now_wall >= self.published[1]):
            fmap = FrictionMap([s for s in snap.friction_map.segments
                                if s.valid_until_s > now_wall])
            expiry = min((s.valid_until_s for s in fmap.segments), default=math.inf)
            self.map_pub.publish(v2x_messages.cloud_map_msg(
                fmap, road_id=self.road, source=f"cloud {snap.service_id}",
                version=snap.map_seq, issued_s=snap.issued_s,
                now=self.get_clock().now().to_msg()))
            self.diag.tick(topics.V2X_FRICTION_MAP)
            self.published = (snap.version, expiry)
        age = time.monotonic() - snap.received_s
        self.sequence += 1
        self.status_pub.publish(v2x_messages.status_msg(
            sequence=self.sequence, now=self.get_clock().now().to_msg(), link_up=snap.link_up,
            road_id=self.road, map_held=snap.friction_map is not None, map_version=snap.map_seq,
            map_age_s=age, map_range_m=snap.window,
            maps_rejected=snap.counters.get("maps_rejected", 0),
            observations_accepted=snap.counters.get("uploads_accepted", 0),
            detail=snap.detail))
        self.diag.tick(topics.V2X_STATUS)
        if not snap.link_up:
            self.diag.set_status(WARN, f"link down: {snap.detail}")
        elif snap.friction_map is None:
            self.diag.set_status(WARN, f"no map yet: {snap.detail or 'fetching'}")
        else:
            self.diag.set_status(OK, "running")
        self.snap = snap

    def report(self) -> dict[str, str]:
        """Key/values for /diagnostics: link, map, rejections per reason, uploads."""
        snap = self.snap
        out = {"link": "up" if snap.link_up else f"down: {snap.detail}",
               "map": (f"v{snap.map_seq} {len(snap.friction_map.segments)} segments "
                       f"[{snap.window[0]:.1f}, {snap.window[1]:.1f}) m"
                       if snap.friction_map is not None else "none"),
               "map_age_s": f"{time.monotonic() - snap.received_s:.3f}",
               "observation_cells": str(self.builder.cell_count()),
               "detail": snap.detail}
        out.update({k: str(v) for k, v in snap.counters.items()})
        out.update({f"rejected {reason}": str(n) for reason, n in snap.rejected.items()})
        return out

    def destroy_node(self) -> None:
        """Upload what is left (up to ``shutdown_upload_s``), close the session."""
        if self.params["upload"]:
            self.queue_uploads(everything=True)
        self.link.close(flush_timeout_s=float(self.params["shutdown_upload_s"]))
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run traction_control v2x_bridge``."""
    from traction_control.nodes.runtime import run_node
    return run_node(V2xBridge, "v2x_bridge", args)


if __name__ == "__main__":
    sys.exit(main())
