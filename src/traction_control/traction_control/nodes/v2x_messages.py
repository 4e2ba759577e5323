"""V2X messages <-> core objects: on-board estimates, the bridge's heartbeat, cloud maps.

Like :mod:`.convert`, every number crosses unchanged (float64); this module holds the
conversions only the V2X pieces (``friction_map_server``, ``v2x_bridge``) need.
"""

from __future__ import annotations

import dataclasses
import math

from builtin_interfaces.msg import Time
from std_msgs.msg import Header
from traction_msgs.msg import FrictionEstimate as FrictionEstimateMsg
from traction_msgs.msg import FrictionMap as FrictionMapMsg
from traction_msgs.msg import V2xStatus

from traction_control.estimation.friction_estimator import FrictionEstimate
from traction_control.friction.map import FrictionMap
from traction_control.friction.preview import FrictionPreview
from traction_control.nodes import convert


@dataclasses.dataclass(frozen=True)
class EstimateSample:
    """One step of on-board estimation as the uploader needs it (see ObservationBuilder.add).

    Attributes:
        estimates: left and right front wheel estimates.
        slip_ratio: measured slip ratio per side [-].
        sigma_ref: slip-ratio reference under the wheels now per side [-].
        mu_assumed: friction the controller assumed under the wheels now per side [-].
        speed_mps: vehicle speed V [m/s].
    """

    estimates: tuple[FrictionEstimate, FrictionEstimate]
    slip_ratio: tuple[float, float]
    sigma_ref: tuple[float, float]
    mu_assumed: tuple[float, float]
    speed_mps: float


def estimate_msg(estimates: tuple[FrictionEstimate, FrictionEstimate], speed_mps: float,
                 preview: FrictionPreview, source: Time, sequence: int) -> FrictionEstimateMsg:
    """The two wheels' estimates with what the controller assumed, for the state ``source``."""
    left, right = estimates
    msg = FrictionEstimateMsg()
    msg.header.stamp = source
    msg.sequence = sequence
    msg.position = float(left.position_m)
    msg.speed = float(speed_mps)
    msg.mu_left, msg.mu_right = float(left.mu), float(right.mu)
    msg.confidence_left, msg.confidence_right = float(left.confidence), float(right.confidence)
    msg.mu_used_left, msg.mu_used_right = float(left.mu_used), float(right.mu_used)
    msg.slip_ratio_left, msg.slip_ratio_right = float(left.slip_ratio), float(right.slip_ratio)
    msg.sigma_ref_left, msg.sigma_ref_right = (float(v) for v in preview.sigma_ref_now)
    msg.mu_assumed_left, msg.mu_assumed_right = (float(v) for v in preview.mu_now)
    return msg


def estimate_sample(msg: FrictionEstimateMsg) -> EstimateSample:
    """The estimates from their message (NaN mu stays NaN: "nothing can be told")."""
    time_s = convert.seconds(msg.header.stamp)
    estimates = tuple(FrictionEstimate(time_s=time_s, position_m=float(msg.position),
                                       mu_used=float(used), mu=float(mu),
                                       confidence=float(conf), slip_ratio=float(slip))
                      for mu, conf, used, slip in (
                          (msg.mu_left, msg.confidence_left, msg.mu_used_left,
                           msg.slip_ratio_left),
                          (msg.mu_right, msg.confidence_right, msg.mu_used_right,
                           msg.slip_ratio_right)))
    return EstimateSample(estimates=(estimates[0], estimates[1]),
                          slip_ratio=(float(msg.slip_ratio_left), float(msg.slip_ratio_right)),
                          sigma_ref=(float(msg.sigma_ref_left), float(msg.sigma_ref_right)),
                          mu_assumed=(float(msg.mu_assumed_left), float(msg.mu_assumed_right)),
                          speed_mps=float(msg.speed))


def estimate_problem(msg: FrictionEstimateMsg) -> str:
    """Why an estimate message cannot be used ('' when it can; a NaN mu is allowed)."""
    finite = (msg.position, msg.speed, msg.confidence_left, msg.confidence_right,
              msg.slip_ratio_left, msg.slip_ratio_right, msg.sigma_ref_left, msg.sigma_ref_right,
              msg.mu_assumed_left, msg.mu_assumed_right)
    if not all(math.isfinite(v) for v in finite):
        return "non-finite position, speed, confidence, slip or reference"
    if not all(0.0 <= c <= 1.0 for c in (msg.confidence_left, msg.confidence_right)):
        return (f"confidence ({msg.confidence_left}, {msg.confidence_right}) outside [0, 1]")
    return ""


def cloud_map_msg(fmap: FrictionMap, *, road_id: str, source: str, version: int,
                  issued_s: float, now: Time) -> FrictionMapMsg:
    """A verified cloud map as ``/v2x/friction_map`` (``issued``: the service's UNIX time)."""
    msg = convert.friction_map_msg(fmap, road_id=road_id, source=source, version=version,
                                   now=now)
    msg.issued = convert.stamp(issued_s)
    msg.verified = True
    return msg


def status_msg(*, sequence: int, now: Time, link_up: bool, road_id: str, map_held: bool,
               map_version: int, map_age_s: float, map_range_m: tuple[float, float],
               maps_rejected: int, observations_accepted: int, detail: str) -> V2xStatus:
    """The bridge's heartbeat (``map_age_s`` NaN when no map is held) [s, m]."""
    return V2xStatus(header=Header(stamp=now), sequence=sequence, link_up=link_up,
                     road_id=road_id, map_held=map_held, map_version=int(map_version),
                     map_age=float(map_age_s),
                     map_start=float(map_range_m[0]), map_end=float(map_range_m[1]),
                     maps_rejected=int(min(maps_rejected, 2**32 - 1)),
                     observations_accepted=int(min(observations_accepted, 2**32 - 1)),
                     detail=detail[:200])

