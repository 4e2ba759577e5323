"""``friction_map_server``: holds the friction map and publishes the controller's preview.

Wraps :class:`~traction_control.friction.preview.PreviewSampler` (eq. 18-21). The map comes
from a file now (``map_file``, or the scenario's controller map) and from V2X later
(``/v2x/friction_map``, latched); the map in use is republished on ``/friction/map``.
"""

from __future__ import annotations

import sys
from typing import Sequence

import numpy as np
from rclpy.node import Node
from traction_msgs.msg import FrictionMap as FrictionMapMsg
from traction_msgs.msg import FrictionPreview as FrictionPreviewMsg
from traction_msgs.msg import VehicleState

from traction_control.control.reference_slip import ReferenceSlipMap
from traction_control.errors import FrictionMapError
from traction_control.friction.map import FrictionMap
from traction_control.friction.preview import PreviewSampler
from traction_control.nodes import convert, qos, topics
from traction_control.nodes.context import load_context
from traction_control.nodes.diagnostics import OK, WARN, Diagnostics, InputWatch
from traction_control.nodes.params import COMMON, INPUT_TIMEOUT, ParameterTable, ParamSpec
from traction_control.params import load_yaml
from traction_control.sim.stack import compensated_delay

MAP_FILE = ParamSpec("map_file", "", "YAML friction map (default_mu, segments as in a "
                     "scenario's road); '' = the scenario's controller map")
MAP_MAX_AGE = ParamSpec("map_max_age_s", 0.0, "a V2X map issued longer ago than this is stale "
                        "and the preview falls back to mu now [s]; 0 = never stale",
                        limits=(0.0, 86400.0), live=True)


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
    """Samples mu and sigma_ref along the horizon for every state estimate.

    Subscribes /vehicle/state and /v2x/friction_map (transient local); publishes
    /traction/friction_preview and /friction/map (transient local). In non-preview
    configurations, and when the map is missing or stale (MODE_FALLBACK), every point
    carries mu under the wheels now.
    """

    PARAMETERS = COMMON + (INPUT_TIMEOUT, MAP_FILE, MAP_MAX_AGE)

    def __init__(self) -> None:
        super().__init__("friction_map_server")
        self.params = ParameterTable(self, self.PARAMETERS)
        context = load_context(self.params)
        settings = context.controller
        self.uses_preview = context.configuration in ("preview", "preview-nocomp")
        self.dt_delay = compensated_delay(context.configuration, context.vehicle)
        self.sampler = PreviewSampler(ReferenceSlipMap(context.vehicle.tire,
                                                       settings.reference_slip),
                                      settings.horizon.horizon_steps, settings.horizon.step_s)
        path = str(self.params["map_file"])
        self.map = load_map_file(path) if path else context.controller_map
        self.map_source = path or (f"scenario {context.scenario.name}" if context.scenario else "")
        self.map_issued_ns: int | None = None  # None: a file map, never stale
        self.version = 0
        self.sequence = 0
        self.diag = Diagnostics(self, self.params["diagnostics_period_s"],
                                extra=lambda: {"map": self.map_source,
                                               "map_version": str(self.version)})
        self.watch = self.diag.watch = InputWatch(self, {"state": self.params["input_timeout_s"]})
        control = qos.control_profile(bool(self.params["lockstep"]))
        self.preview_pub = self.diag.endpoint(self.create_publisher(
            FrictionPreviewMsg, topics.FRICTION_PREVIEW, control))
        self.map_pub = self.diag.endpoint(self.create_publisher(
            FrictionMapMsg, topics.FRICTION_MAP, qos.LATCHED))
        self.diag.endpoint(self.create_subscription(VehicleState, topics.VEHICLE_STATE,
                                                    self.on_state, control))
        self.diag.endpoint(self.create_subscription(FrictionMapMsg, topics.V2X_FRICTION_MAP,
                                                    self.on_v2x_map, qos.LATCHED))
        self.publish_map()
        self.diag.values.update(ready="true", state="running")
        self.diag.set_status(OK if self.map is not None else WARN,
                             "ready" if self.map is not None else "no friction map")

    def publish_map(self) -> None:
        """Publish the map in use (latched)."""
        if self.map is None:
            return
        self.version += 1
        self.map_pub.publish(convert.friction_map_msg(
            self.map, road_id="scenario", source=self.map_source, version=self.version,
            now=self.get_clock().now().to_msg()))

    def on_v2x_map(self, msg: FrictionMapMsg) -> None:
        """Replace the map with a valid V2X map; refuse a malformed one."""
        self.diag.tick(topics.V2X_FRICTION_MAP)
        try:
            self.map = convert.friction_map(msg)
        except FrictionMapError as exc:
            self.diag.reject(topics.V2X_FRICTION_MAP, str(exc))
            return
        self.map_source = f"v2x {msg.source} v{msg.version}"
        self.map_issued_ns = convert.nanoseconds(msg.issued)
        self.publish_map()

    def map_problem(self) -> str:
        """Why the map cannot be previewed ('' when it can)."""
        if self.map is None:
            return "no friction map"
        max_age = float(self.params["map_max_age_s"])
        if self.map_issued_ns is not None and max_age > 0.0:
            age = (self.get_clock().now().nanoseconds - self.map_issued_ns) * 1e-9
            if age > max_age:
                return f"map issued {age:.1f} s ago (> map_max_age_s={max_age})"
        return ""

    def on_state(self, msg: VehicleState) -> None:
        """Sample the preview for one state estimate and publish it."""
        self.diag.tick(topics.VEHICLE_STATE)
        state = convert.vehicle_state(msg)
        if not state.is_finite():
            self.diag.reject(topics.VEHICLE_STATE, "non-finite value")
            return
        self.watch.received("state")
        problem = self.map_problem()
        fmap = self.map if self.map is not None else FrictionMap([])
        preview = self.sampler.sample(fmap, state.position_m, state.speed_mps,
                                      np.array([state.fz_fl, state.fz_fr]),
                                      preview=self.uses_preview and not problem,
                                      dt_delay=self.dt_delay)
        if problem:
            mode = FrictionPreviewMsg.MODE_FALLBACK
        else:
            mode = (FrictionPreviewMsg.MODE_PREVIEW if self.uses_preview
                    else FrictionPreviewMsg.MODE_CURRENT)
        self.diag.set_status(WARN if problem else OK, problem or "running")
        self.sequence += 1
        self.preview_pub.publish(convert.preview_msg(preview, msg.header.stamp, self.sequence,
                                                     mode=mode, reason=problem))
        self.diag.tick(topics.FRICTION_PREVIEW)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run traction_control friction_map_server``."""
    from traction_control.nodes.runtime import run_node
    return run_node(FrictionMapServer, "friction_map_server", args)


if __name__ == "__main__":
    sys.exit(main())
