"""``state_estimator``: vehicle speed, distance, slip speeds and ratios from the sensors.

Wraps :class:`~traction_control.estimation.speed.SpeedEstimator` (Kalman filter of V fusing the
undriven rear wheels with the longitudinal accelerometer; S, eq. 9-10, front loads) and its
GNSS aiding of S (:mod:`~traction_control.estimation.gnss`), when fixes come.
"""

from __future__ import annotations

import functools
import sys
from typing import Sequence

from rclpy.node import Node
from geometry_msgs.msg import TwistWithCovarianceStamped
from sensor_msgs.msg import Imu, NavSatFix
from traction_msgs.msg import PowertrainState, VehicleState, WheelSpeeds

from traction_control.estimation.speed import SpeedEstimator, gnss_counters_to_report
from traction_control.nodes import convert, qos, topics, wire
from traction_control.nodes.context import load_context
from traction_control.nodes.diagnostics import OK, Diagnostics, InputWatch
from traction_control.nodes.matching import StampMatcher
from traction_control.nodes.params import COMMON, INPUT_TIMEOUT, ParameterTable

SENSORS = ("wheels", "imu", "powertrain")


class StateEstimator(Node):
    """Estimates V, S, acceleration, slip and loads from wheel speeds, IMU and motor torque.

    Subscribes /vehicle/wheel_speeds, /vehicle/imu, /powertrain/state (sensor QoS), joined by
    stamp; publishes /vehicle/state. A sample with a non-finite value or a stamp that does not
    advance is refused by the filter, counted and not published. Fixes on /vehicle/gnss/fix
    (sensor_msgs/NavSatFix, optional) are matched to the road (the road_file parameter's, the
    scenario's geometry, or config/road.yaml) near the estimate of S and correct it; a
    refused fix (no fix, non-finite, off the road, an outlier) is counted by reason.
    Velocities on /vehicle/gnss/velocity (geometry_msgs/TwistWithCovarianceStamped, x east,
    y north) judge the wheels and measure V.
    """

    PARAMETERS = COMMON + (INPUT_TIMEOUT,)

    def __init__(self) -> None:
        super().__init__("state_estimator")
        self.params = ParameterTable(self, self.PARAMETERS)
        context = load_context(self.params)
        self.estimator = SpeedEstimator(context.vehicle, context.estimator,
                                        context.initial_speed_mps)
        self.matcher = StampMatcher(SENSORS)
        self.sequence = 0
        self.road = context.road
        self.diag = Diagnostics(self, self.params["diagnostics_period_s"], extra=self.report)
        self.watch = self.diag.watch = InputWatch(self, {name: self.params["input_timeout_s"]
                                            for name in SENSORS})
        sensor_qos = qos.sensor_profile(bool(self.params["lockstep"]))
        control = qos.control_profile(bool(self.params["lockstep"]))
        self.publisher = self.diag.endpoint(
            wire.publisher(self, VehicleState, topics.VEHICLE_STATE, control))
        for name, msg_type, topic in (("wheels", WheelSpeeds, topics.WHEEL_SPEEDS),
                                      ("imu", Imu, topics.IMU),
                                      ("powertrain", PowertrainState, topics.POWERTRAIN_STATE)):
            self.diag.subscribe(msg_type, topic, functools.partial(self.on_sensor, name, topic),
                                sensor_qos)
        self.diag.subscribe(NavSatFix, topics.GNSS_FIX, self.on_fix, sensor_qos)
        self.diag.subscribe(TwistWithCovarianceStamped, topics.GNSS_VELOCITY, self.on_velocity,
                            sensor_qos)
        self.diag.values.update(ready="true", state="running")
        self.diag.set_status(OK, "ready")

    def report(self) -> dict[str, str]:
        """Counters for /diagnostics."""
        return {"dropped_incomplete_samples": str(self.matcher.dropped),
                "refused_samples": str(self.estimator.rejected),
                **gnss_counters_to_report(self.estimator.gnss_counters())}

    def on_fix(self, msg: NavSatFix) -> None:
        """A GNSS fix: matched to the road and queued (it acts at its stamp plus the
        estimator's apply delay)."""
        self.diag.tick(topics.GNSS_FIX)
        reason = self.estimator.add_reading(convert.gnss_reading(msg), self.road)
        if reason is not None:
            self.diag.reject(topics.GNSS_FIX, reason)

    def on_velocity(self, msg: TwistWithCovarianceStamped) -> None:
        """A GNSS velocity: its speed along the road, queued as a fix is."""
        self.diag.tick(topics.GNSS_VELOCITY)
        reason = self.estimator.add_velocity(convert.gnss_velocity(msg), self.road)
        if reason is not None:
            self.diag.reject(topics.GNSS_VELOCITY, reason)

    def on_sensor(self, name: str, topic: str, msg: WheelSpeeds | Imu | PowertrainState) -> None:
        """Join the three sensor messages of one stamp; estimate when all are there."""
        if not self.diag.accept(topic, convert.finite_sensor(msg), name):
            return
        complete = self.matcher.put(name, convert.nanoseconds(msg.header.stamp), msg)
        if complete is None:
            return
        sample = convert.sensor_sample(complete["wheels"], complete["imu"], complete["powertrain"])
        state = self.estimator.update(sample)
        if state is None:
            self.diag.reject("sensor sample", "non-finite value or stamp not advancing")
            return
        self.sequence += 1
        self.publisher.publish(wire.encoded(convert.vehicle_state_msg(state, self.sequence)))
        self.diag.tick(topics.VEHICLE_STATE)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run traction_control state_estimator``."""
    from traction_control.nodes.runtime import run_node
    return run_node(StateEstimator, "state_estimator", args)


if __name__ == "__main__":
    sys.exit(main())
