"""Messages <-> core objects, converted once, at the edge of every node.

Every number crosses the graph as float64, unchanged. Times cross as ``builtin_interfaces/Time``
(integer nanoseconds): :func:`seconds` returns the double nearest to the stamp, which is within
one unit in the last place of the plant's own ``steps * dt`` (the metrics of a lockstep run
agree with the in-process loop to about 1e-13, far inside the 6 significant digits required).
Array fields are filled with :func:`doubles`: the array's bytes, not its elements one by one
(a message's setter iterates over a numpy array: 3.7 us for 51 values, against 0.4 us).
"""

from __future__ import annotations

import array
import math

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import TwistWithCovarianceStamped
from sensor_msgs.msg import Imu, NavSatFix, NavSatStatus
from traction_msgs.msg import (ControllerDebug, DriverRequest, FrictionMap as FrictionMapMsg,
                               FrictionPreview as FrictionPreviewMsg, FrictionSegment as SegmentMsg,
                               PowertrainState, PredictedState as PredictedStateMsg,
                               TorqueCommand as TorqueCommandMsg, VehicleState as VehicleStateMsg,
                               WheelSpeeds)

from traction_control.control.command import MODES, SOLVER_STATUSES, TorqueCommand
from traction_control.control.predictor import PredictedState
from traction_control.estimation.gnss import GnssReading
from traction_control.estimation.gnss_speed import GnssVelocityReading
from traction_control.estimation.speed import SensorSample
from traction_control.estimation.state import VehicleState
from traction_control.friction.map import FrictionMap, FrictionSegment
from traction_control.friction.preview import FrictionPreview
from traction_control.model.internal import U, X
from traction_control.nodes import wire

BODY_FRAME = "base_link"
NS_PER_S = 1_000_000_000

# The message constants, by the core's names (control.command.MODES / SOLVER_STATUSES).
COMMAND_MODE = {"passive": TorqueCommandMsg.MODE_PASSIVE, "nmpc": TorqueCommandMsg.MODE_NMPC,
                "preview": TorqueCommandMsg.MODE_PREVIEW,
                "preview-nocomp": TorqueCommandMsg.MODE_PREVIEW_NOCOMP,
                "passthrough": TorqueCommandMsg.MODE_PASSTHROUGH,
                "fallback": TorqueCommandMsg.MODE_FALLBACK,
                "map-fallback": TorqueCommandMsg.MODE_MAP_FALLBACK}
SOLVER_STATUS = {"ok": TorqueCommandMsg.SOLVER_OK, "failed": TorqueCommandMsg.SOLVER_FAILED,
                 "not_run": TorqueCommandMsg.SOLVER_NOT_RUN}
MODE_NAME = {v: k for k, v in COMMAND_MODE.items()}
STATUS_NAME = {v: k for k, v in SOLVER_STATUS.items()}
assert set(COMMAND_MODE) == set(MODES) and set(SOLVER_STATUS) == set(SOLVER_STATUSES)


def doubles(values: np.ndarray) -> array.array[float]:
    """``values`` as the ``array.array('d')`` a float64[] field holds, copied as bytes."""
    return array.array("d", np.ascontiguousarray(values, dtype=np.float64).tobytes())


# ------------------------------------------------------------------------------ time
_new_time = wire.codec_for(Time).new  # built at import, not at a node's first sample


def stamp(time_s: float) -> Time:
    """``builtin_interfaces/Time`` of ``time_s`` [s] (rounded to the nanosecond)."""
    t = _new_time()
    t.sec, t.nanosec = divmod(round(time_s * NS_PER_S), NS_PER_S)
    return t


def nanoseconds(t: Time) -> int:
    """A stamp as integer nanoseconds (the key inputs are matched by)."""
    return t.sec * NS_PER_S + t.nanosec


def seconds(t: Time) -> float:
    """A stamp in seconds: the double nearest to its nanoseconds."""
    return nanoseconds(t) / NS_PER_S


# ------------------------------------------------------------------------------ sensors
def wheel_speeds_msg(sample: SensorSample, sequence: int) -> WheelSpeeds:
    """The wheel-speed part of a sensor sample."""
    msg = wire.new(WheelSpeeds)
    msg.header.stamp = stamp(sample.time_s)
    msg.header.frame_id = BODY_FRAME
    msg.sequence = sequence
    msg.omega_fl, msg.omega_fr, msg.omega_rl, msg.omega_rr = (float(w) for w in sample.omega)
    return msg


def imu_msg(sample: SensorSample, accel_noise_std_mps2: float) -> Imu:
    """The longitudinal accelerometer as ``sensor_msgs/Imu`` (x forward, REP 103).

    Orientation and angular velocity are not measured: their covariance's first element is
    -1, as sensor_msgs defines. The acceleration variance is the sensor model's.
    """
    msg = wire.new(Imu)
    msg.header.stamp = stamp(sample.time_s)
    msg.header.frame_id = BODY_FRAME
    msg.linear_acceleration.x = float(sample.accel_mps2)
    msg.orientation_covariance[0] = -1.0
    msg.angular_velocity_covariance[0] = -1.0
    msg.linear_acceleration_covariance[0] = accel_noise_std_mps2**2
    return msg


GNSS_FRAME = "gnss"
"""frame_id of the receiver's fixes."""


def nav_sat_fix_msg(reading: GnssReading) -> NavSatFix:
    """A receiver's fix as ``sensor_msgs/NavSatFix``: stamped with the time it is valid at,
    the east and north variances on the diagonal of the ENU covariance
    (``COVARIANCE_TYPE_DIAGONAL_KNOWN``, or ``UNKNOWN`` when NaN). The receiver model has no
    altitude: NaN, as NavSatFix asks, with a NaN variance."""
    msg = wire.new(NavSatFix)
    msg.header.stamp = stamp(reading.time_s)
    msg.header.frame_id = GNSS_FRAME
    msg.status.status = NavSatStatus.STATUS_FIX if reading.has_fix else NavSatStatus.STATUS_NO_FIX
    msg.status.service = NavSatStatus.SERVICE_GPS
    msg.latitude, msg.longitude, msg.altitude = (float(reading.latitude_deg),
                                                 float(reading.longitude_deg), math.nan)
    known = math.isfinite(reading.var_east_m2) and math.isfinite(reading.var_north_m2)
    msg.position_covariance[0] = reading.var_east_m2
    msg.position_covariance[4] = reading.var_north_m2
    msg.position_covariance[8] = math.nan
    msg.position_covariance_type = (NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN if known
                                    else NavSatFix.COVARIANCE_TYPE_UNKNOWN)
    return msg


def gnss_reading(msg: NavSatFix) -> GnssReading:
    """The fix in a ``sensor_msgs/NavSatFix``: a status below ``STATUS_FIX`` is no fix, an
    ``UNKNOWN`` covariance gives NaN variances (the estimator's default is used), and a
    ``KNOWN`` one its east-north covariance too (row-major ENU: element 1)."""
    kind = msg.position_covariance_type
    known = kind != NavSatFix.COVARIANCE_TYPE_UNKNOWN
    cov = msg.position_covariance
    return GnssReading(time_s=seconds(msg.header.stamp), latitude_deg=float(msg.latitude),
                       longitude_deg=float(msg.longitude),
                       var_east_m2=float(cov[0]) if known else math.nan,
                       var_north_m2=float(cov[4]) if known else math.nan,
                       has_fix=msg.status.status >= NavSatStatus.STATUS_FIX,
                       cov_east_north_m2=(float(cov[1]) if kind == NavSatFix.COVARIANCE_TYPE_KNOWN
                                          else 0.0))


def gnss_velocity_msg(reading: GnssVelocityReading) -> TwistWithCovarianceStamped:
    """A receiver's velocity over ground as ``geometry_msgs/TwistWithCovarianceStamped``:
    stamped with the time it is valid at, linear x east and y north (ENU, as NavSatFix's
    covariance), their variances at [0] and [7] and covariance at [1] and [6]; the rest is
    not measured (variance -1 on the diagonal, as sensor_msgs marks an unmeasured
    quantity)."""
    msg = wire.new(TwistWithCovarianceStamped)
    msg.header.stamp = stamp(reading.time_s)
    msg.header.frame_id = GNSS_FRAME
    linear = msg.twist.twist.linear
    linear.x, linear.y = float(reading.east_mps), float(reading.north_mps)
    cov = msg.twist.covariance
    for i in (14, 21, 28, 35):
        cov[i] = -1.0
    cov[0], cov[7] = reading.var_east_m2s2, reading.var_north_m2s2
    cov[1] = cov[6] = reading.cov_east_north_m2s2
    return msg


def gnss_velocity(msg: TwistWithCovarianceStamped) -> GnssVelocityReading:
    """The velocity in a ``TwistWithCovarianceStamped`` (x east, y north); a variance below
    0 (unmeasured) becomes NaN, and then the east-north covariance (element 1) is 0."""
    cov = msg.twist.covariance
    def variance(value: float) -> float:
        return float(value) if value >= 0.0 else math.nan
    linear = msg.twist.twist.linear
    measured = cov[0] >= 0.0 and cov[7] >= 0.0
    return GnssVelocityReading(seconds(msg.header.stamp), float(linear.x), float(linear.y),
                               variance(cov[0]), variance(cov[7]),
                               float(cov[1]) if measured else 0.0)


def powertrain_msg(sample: SensorSample, motor_speed_radps: float,
                   sequence: int) -> PowertrainState:
    """The measured motor torque [N m] and speed [rad/s]."""
    msg = wire.new(PowertrainState)
    msg.header.stamp = stamp(sample.time_s)
    msg.sequence = sequence
    msg.motor_torque = float(sample.motor_torque_nm)
    msg.motor_speed = float(motor_speed_radps)
    return msg


def sensor_sample(wheels: WheelSpeeds, imu: Imu, powertrain: PowertrainState) -> SensorSample:
    """One :class:`SensorSample` from the three sensor messages of one instant."""
    return SensorSample(
        time_s=seconds(wheels.header.stamp),
        omega=np.array([wheels.omega_fl, wheels.omega_fr, wheels.omega_rl, wheels.omega_rr]),
        accel_mps2=float(imu.linear_acceleration.x), motor_torque_nm=float(powertrain.motor_torque))


def finite_sensor(msg: WheelSpeeds | Imu | PowertrainState) -> bool:
    """True when the fields the estimator uses are finite."""
    values: tuple[float, ...]
    if isinstance(msg, WheelSpeeds):
        values = (msg.omega_fl, msg.omega_fr, msg.omega_rl, msg.omega_rr)
    elif isinstance(msg, Imu):
        values = (msg.linear_acceleration.x,)
    else:
        values = (msg.motor_torque, msg.motor_speed)
    return all(math.isfinite(v) for v in values)


def driver_msg(time_s: float, torque_nm: float, pedal: float, sequence: int) -> DriverRequest:
    """The driver's request T_m,F,driver [N m] at ``time_s`` [s]."""
    msg = wire.new(DriverRequest)
    msg.header.stamp = stamp(time_s)
    msg.sequence = sequence
    msg.torque = float(torque_nm)
    msg.pedal = float(pedal)
    return msg


def valid_driver_torque(msg: DriverRequest) -> bool:
    """A request traction control can act on: finite, not negative, pedal in [0, 1]."""
    return (math.isfinite(msg.torque) and msg.torque >= 0.0 and math.isfinite(msg.pedal)
            and 0.0 <= msg.pedal <= 1.0)


# ------------------------------------------------------------------------------ state
_STATE_FIELDS = (("speed", "speed_mps"), ("position", "position_m"),
                 ("acceleration", "accel_mps2"), ("omega_fl", "omega_fl"),
                 ("omega_fr", "omega_fr"), ("slip_speed_fl", "slip_speed_fl"),
                 ("slip_speed_fr", "slip_speed_fr"), ("slip_ratio_fl", "slip_ratio_fl"),
                 ("slip_ratio_fr", "slip_ratio_fr"), ("fz_fl", "fz_fl"), ("fz_fr", "fz_fr"),
                 ("motor_torque", "motor_torque_nm"))


def vehicle_state_msg(state: VehicleState, sequence: int) -> VehicleStateMsg:
    """The estimate as a message stamped with its sample time."""
    msg = wire.new(VehicleStateMsg)
    msg.header.stamp = stamp(state.time_s)
    msg.header.frame_id = BODY_FRAME
    msg.sequence = sequence
    for field, attribute in _STATE_FIELDS:
        setattr(msg, field, float(getattr(state, attribute)))
    return msg


def vehicle_state(msg: VehicleStateMsg) -> VehicleState:
    """The estimate from its message."""
    values = {attribute: float(getattr(msg, field)) for field, attribute in _STATE_FIELDS}
    return VehicleState(time_s=seconds(msg.header.stamp), **values)


# ------------------------------------------------------------------------------ preview
def preview_msg(preview: FrictionPreview, source: Time, sequence: int, *, mode: int,
                reason: str = "") -> FrictionPreviewMsg:
    """The preview (eq. 18-21) sampled for the state stamped ``source``."""
    msg = wire.new(FrictionPreviewMsg)
    msg.header.stamp = source
    msg.source_stamp = source
    msg.sequence = sequence
    msg.distance = doubles(preview.distances_m)
    msg.mu_left, msg.mu_right = doubles(preview.mu[0]), doubles(preview.mu[1])
    msg.sigma_ref_left = doubles(preview.sigma_ref[0])
    msg.sigma_ref_right = doubles(preview.sigma_ref[1])
    msg.mu_now_left, msg.mu_now_right = (float(v) for v in preview.mu_now)
    msg.sigma_ref_now_left, msg.sigma_ref_now_right = (float(v) for v in preview.sigma_ref_now)
    msg.dt_delay = float(preview.dt_delay)
    msg.dx_delay = float(preview.dx_delay)
    msg.mode = mode
    msg.reason = reason
    return msg


def _preview_arrays(msg: FrictionPreviewMsg) -> tuple[array.array[float], ...]:
    """The five float64[] fields, in the order of :func:`_preview_grid`'s rows."""
    return (msg.distance, msg.mu_left, msg.mu_right, msg.sigma_ref_left, msg.sigma_ref_right)


def _preview_grid(msg: FrictionPreviewMsg, arrays: tuple[array.array[float], ...]
                  ) -> tuple[np.ndarray, FrictionPreview]:
    """``arrays`` (of equal length) as the rows of one array (one copy of their bytes), and
    the preview that views them."""
    grid = np.frombuffer(b"".join(arrays), dtype=np.float64).reshape(5, -1).copy()
    return grid, FrictionPreview(
        distances_m=grid[0], mu=grid[1:3], sigma_ref=grid[3:5],
        mu_now=np.array([msg.mu_now_left, msg.mu_now_right]),
        sigma_ref_now=np.array([msg.sigma_ref_now_left, msg.sigma_ref_now_right]),
        dt_delay=float(msg.dt_delay), dx_delay=float(msg.dx_delay),
        preview=msg.mode == FrictionPreviewMsg.MODE_PREVIEW)


def friction_preview(msg: FrictionPreviewMsg) -> FrictionPreview:
    """The preview from its message (``preview`` is True only in MODE_PREVIEW).

    Raises:
        ValueError: its arrays differ in length.
    """
    arrays = _preview_arrays(msg)
    if any(len(a) != len(arrays[0]) for a in arrays):
        raise ValueError(f"preview arrays of {[len(a) for a in arrays]} points differ")
    return _preview_grid(msg, arrays)[1]


def checked_preview(msg: FrictionPreviewMsg, points: int) -> tuple[FrictionPreview | None, str]:
    """The preview from its message and '', or None and why it cannot be used.

    Args:
        points: N + 1, the number of horizon points every array must have.
    """
    arrays = _preview_arrays(msg)
    if any(len(a) != points for a in arrays):
        return None, f"arrays of {[len(a) for a in arrays]} points, expected {points}"
    grid, preview = _preview_grid(msg, arrays)
    scalars = (msg.mu_now_left, msg.mu_now_right, msg.sigma_ref_now_left,
               msg.sigma_ref_now_right, preview.dt_delay, preview.dx_delay)
    if not (all(map(math.isfinite, scalars)) and np.isfinite(grid).all()):
        return None, "non-finite value"
    return preview, ""


# ------------------------------------------------------------------------------ prediction
def predicted_msg(predicted: PredictedState, sequence: int,
                  state: VehicleStateMsg) -> PredictedStateMsg:
    """x_in at t + dt_delay (eq. 21) for the estimate ``state`` (its message, which
    travels with it and stamps it)."""
    msg = wire.new(PredictedStateMsg)
    msg.header.stamp = state.header.stamp
    msg.source_stamp = state.header.stamp
    msg.sequence = sequence
    x = predicted.x_phys
    msg.torque = float(x[X.torque])
    msg.omega_fl, msg.omega_fr = float(x[X.omega_fl]), float(x[X.omega_fr])
    msg.slip_speed_fl, msg.slip_speed_fr = float(x[X.slip_speed_fl]), float(x[X.slip_speed_fr])
    msg.e_int_increment_fl, msg.e_int_increment_fr = (float(v) for v in predicted.e_int_increment)
    msg.dt_delay = float(predicted.dt_delay)
    msg.dx_delay = float(predicted.dx_delay)
    msg.state = state
    return msg


def predicted_state(msg: PredictedStateMsg) -> PredictedState:
    """The prediction from its message."""
    x = np.empty(5)
    x[X.torque], x[X.omega_fl], x[X.omega_fr] = msg.torque, msg.omega_fl, msg.omega_fr
    x[X.slip_speed_fl], x[X.slip_speed_fr] = msg.slip_speed_fl, msg.slip_speed_fr
    return PredictedState(
        source_time_s=seconds(msg.source_stamp), x_phys=x,
        e_int_increment=np.array([msg.e_int_increment_fl, msg.e_int_increment_fr]),
        dt_delay=float(msg.dt_delay), dx_delay=float(msg.dx_delay),
        speed_mps=float(msg.state.speed), position_m=float(msg.state.position))


# ------------------------------------------------------------------------------ command
def command_msg(command: TorqueCommand, source: Time, sequence: int,
                state: VehicleState | None = None,
                preview: FrictionPreview | None = None) -> TorqueCommandMsg:
    """The controller's decision for the state stamped ``source``, with the estimate's speed
    and distance and the reference slip now it was computed for (NaN without them)."""
    msg = wire.new(TorqueCommandMsg)
    msg.state_speed = msg.state_position = msg.sigma_ref_fl = msg.sigma_ref_fr = math.nan
    if state is not None:
        msg.state_speed, msg.state_position = float(state.speed_mps), float(state.position_m)
    if preview is not None:
        msg.sigma_ref_fl = float(preview.sigma_ref_now[0])
        msg.sigma_ref_fr = float(preview.sigma_ref_now[1])
    msg.header.stamp = source
    msg.source_stamp = source
    msg.sequence = sequence
    msg.torque_mod = float(command.torque_mod)
    msg.torque_driver = float(command.torque_driver)
    msg.mode = COMMAND_MODE[command.mode]
    msg.solver_status = SOLVER_STATUS[command.solver_status]
    msg.solve_time = float(command.solve_time_s)
    msg.solver_failures = int(command.solver_failures)
    return msg


def torque_command(msg: TorqueCommandMsg) -> TorqueCommand:
    """The decision from its message (mode and status as the core names them)."""
    return TorqueCommand(time_s=seconds(msg.source_stamp), torque_mod=float(msg.torque_mod),
                         torque_driver=float(msg.torque_driver),
                         mode=MODE_NAME.get(msg.mode, "passthrough"),
                         solver_status=STATUS_NAME.get(msg.solver_status, "not_run"),
                         solve_time_s=float(msg.solve_time),
                         solver_failures=int(msg.solver_failures))


def command_problem(msg: TorqueCommandMsg) -> str:
    """Why the plant must not apply a command ('' when it may)."""
    if not (math.isfinite(msg.torque_mod) and math.isfinite(msg.torque_driver)):
        return "non-finite torque"
    if msg.torque_mod < 0.0:
        return f"torque_mod={msg.torque_mod} < 0"
    if msg.mode not in MODE_NAME or msg.solver_status not in STATUS_NAME:
        return f"unknown mode {msg.mode} or solver status {msg.solver_status}"
    return ""


def debug_msg(command: TorqueCommand, step_s: float, source: Time, sequence: int,
              sigma_ref: np.ndarray, slip_ratio: np.ndarray) -> ControllerDebug:
    """The NMPC's plan over the horizon (empty arrays when there is none).

    Args:
        step_s: T_s [s].
        sigma_ref: reference slip (2, N+1) the plan was computed for [-].
        slip_ratio: predicted slip ratios (2, N+1) of the plan [-].
    """
    msg = ControllerDebug()
    msg.header.stamp = source
    msg.sequence = sequence
    if command.plan_states is not None and command.plan_controls is not None:
        xs, us = command.plan_states, command.plan_controls
        n = us.shape[0]
        msg.time = doubles(step_s * np.arange(n + 1, dtype=float))
        msg.torque_mod = doubles(np.append(us[:, U.torque_mod], us[-1, U.torque_mod]))
        msg.torque = doubles(xs[:, X.torque])
        msg.slip_ratio_fl, msg.slip_ratio_fr = doubles(slip_ratio[0]), doubles(slip_ratio[1])
        msg.sigma_ref_fl = doubles(sigma_ref[0, :n + 1])
        msg.sigma_ref_fr = doubles(sigma_ref[1, :n + 1])
        msg.eps_fl = doubles(np.append(us[:, U.eps_fl], us[-1, U.eps_fl]))
        msg.eps_fr = doubles(np.append(us[:, U.eps_fr], us[-1, U.eps_fr]))
    msg.cost = math.nan
    return msg


# ------------------------------------------------------------------------------ maps
def friction_map_msg(fmap: FrictionMap, *, road_id: str, source: str, version: int,
                     now: Time) -> FrictionMapMsg:
    """A map as ``traction_msgs/FrictionMap`` (segments valid for ever have a zero time)."""
    msg = FrictionMapMsg()
    msg.header.stamp = now
    msg.road_id = road_id
    msg.default_mu = fmap.default_mu
    msg.source = source
    msg.version = version
    msg.issued = now
    msg.verified = False
    for seg in fmap.segments:
        m = SegmentMsg(start=seg.start_m, end=seg.end_m, mu_left=seg.mu_left,
                       mu_right=seg.mu_right, confidence=seg.confidence, source=seg.source)
        if math.isfinite(seg.valid_until_s):
            m.valid_until = stamp(seg.valid_until_s)
        msg.segments.append(m)
    return msg


def friction_map(msg: FrictionMapMsg) -> FrictionMap:
    """A map from its message.

    Raises:
        FrictionMapError: naming the segment and field that is malformed.
    """
    segments = [FrictionSegment(
        start_m=s.start, end_m=s.end, mu_left=s.mu_left, mu_right=s.mu_right,
        confidence=s.confidence, source=s.source or msg.source,
        valid_until_s=seconds(s.valid_until) if nanoseconds(s.valid_until) else math.inf)
        for s in msg.segments]
    return FrictionMap(segments, default_mu=msg.default_mu)
