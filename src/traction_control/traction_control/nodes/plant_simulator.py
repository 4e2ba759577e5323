"""``plant_simulator``: the vehicle, its sensors and the driver, closing the loop over ROS.

Wraps :class:`~traction_control.model.plant.Plant`, :class:`~traction_control.sim.sensors.Sensors`
and the scenario's driver, stepped as the in-process loop steps them: per control step, sample
the sensors, compute the driver's request, publish, then integrate over T_s with the command
held (zero-order hold). The plant owns the simulated time and publishes ``/clock``.

* lockstep: after publishing step k it waits for the command of step k, then integrates;
  deterministic and independent of machine speed. No command within ``lockstep_wait_s``
  (wall clock): the driver's torque is applied for that step.
* realtime: a wall-clock timer at T_s publishes each sample on the tick; the interval after
  it is integrated when its command arrives, the held command acting until the arrival
  (actuation latency to 0.5 ms), or at the next tick with the held command if it did not
  come (a deadline miss). No command for ``command_timeout_s``: the driver's torque is
  applied (revert).

At the end of the scenario it writes ``trace.csv``, ``timing.csv`` (one row per sample:
when it went out and how long its command took; in lockstep that is the step's chain) and
``run.json`` (counters, timing) into ``output_dir``; stopped before the end, it writes the
same for the samples so far, with ``"state": "interrupted"``.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from geometry_msgs.msg import TwistWithCovarianceStamped
from sensor_msgs.msg import Imu, NavSatFix
from std_srvs.srv import Trigger
from traction_msgs.msg import (DriverRequest, GroundTruth, PowertrainState, TorqueCommand,
                               WheelSpeeds)

from traction_control.control.reference_slip import ReferenceSlipMap
from traction_control.errors import ConfigError
from traction_control.model.plant import Plant
from traction_control.nodes import convert, qos, topics, wire
from traction_control.nodes.context import load_context
from traction_control.nodes.actuation import ActuationInterval
from traction_control.nodes.diagnostics import OK, WARN, Diagnostics
from traction_control.nodes.ground_truth import ground_truth_msg
from traction_control.nodes.params import COMMON, ParameterTable, ParamSpec
from traction_control.nodes.recording import TraceRecorder
from traction_control.nodes.timing import RECENT_SAMPLES, TimingStats
from traction_control.sim.loop import PLANT_STEP_S
from traction_control.sim.sensors import Sensors

PARAMETERS = COMMON + (
    ParamSpec("command_timeout_s", 0.05, "realtime: no command for this long (wall clock) and "
              "the plant applies the driver's torque [s]", limits=(0.001, 10.0), live=True),
    ParamSpec("lockstep_wait_s", 2.0, "lockstep: wall time to wait for each step's command "
              "before applying the driver's torque [s]", limits=(0.01, 600.0), live=True),
    ParamSpec("autostart", True, "start the scenario once the graph is connected (false: "
              "wait for the ~/start service)"),
    ParamSpec("start_delay_s", 1.0, "autostart: wall time between connection and start [s]",
              limits=(0.0, 60.0)),
    ParamSpec("duration_s", 0.0, "simulated time [s]; 0 = the scenario's", limits=(0.0, 3600.0)),
    ParamSpec("output_dir", "", "directory for trace.csv and run.json at the end; '' = none"),
)


LOCKSTEP_TIMING_KEYS = ("latency_ms_p50", "latency_ms_p99", "latency_ms_max")


class PlantSimulator(Node):
    """Simulates the vehicle for the stack: sensors and driver out, torque command in.

    Publishes /clock, /vehicle/wheel_speeds, /vehicle/imu, /powertrain/state (sensor QoS),
    /driver/torque_request, /sim/ground_truth (for bags and reports); subscribes
    /powertrain/torque_command (whose message also carries the estimate and the reference
    it was computed for: the trace's stack columns). Service ~/start (std_srvs/Trigger)
    starts the scenario. A non-finite or negative command is refused and counted; a command
    above the driver's current request is clamped to it and counted.
    """

    PARAMETERS = PARAMETERS

    def __init__(self) -> None:
        super().__init__("plant_simulator")
        self.params = ParameterTable(self, self.PARAMETERS)
        context = load_context(self.params)
        if context.scenario is None:
            raise ConfigError("plant_simulator: parameter scenario='' : the simulator needs a "
                              "scenario (a name in config/scenarios or a YAML path)")
        self.scenario = context.scenario
        self.vehicle = context.vehicle
        self.lockstep = bool(self.params["lockstep"])
        self.step_s = context.controller.horizon.step_s
        self.substeps = int(round(self.step_s / PLANT_STEP_S))
        duration = float(self.params["duration_s"]) or self.scenario.duration_s
        self.steps = int(round(duration / self.step_s))
        self.plant = Plant(self.vehicle, self.scenario.road, PLANT_STEP_S,
                           self.scenario.initial_speed_mps)
        self.sensors = Sensors(self.scenario.sensors(context.sensors), self.scenario.seed,
                               context.road if self.scenario.gnss is not None else None)
        self.recorder = TraceRecorder(ReferenceSlipMap(self.vehicle.tire,
                                                       context.controller.reference_slip))
        self.timing = TimingStats(self.step_s)
        self.k = 0                       # samples published
        self.state = "waiting"           # waiting, running, finished
        self.sample_ns: int | None = None     # stamp of the last sample [ns]
        self.torque_driver = 0.0         # driver's request at the last sample [N m]
        self.wait_started = 0.0          # lockstep: monotonic time the wait began [s]
        self.interval = ActuationInterval(self.substeps, PLANT_STEP_S)  # realtime
        self.last_command_at: float | None = None  # monotonic time of the last command [s]
        self.torque_source = "controller"
        self.reverted_at: float | None = None
        self.solver_failures = 0
        self.sequence = 0
        self.connected_at: float | None = None
        self.started_at = 0.0
        self.diag = Diagnostics(self, self.params["diagnostics_period_s"], extra=self.report)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        sensor_qos = qos.sensor_profile(self.lockstep)
        control = qos.control_profile(self.lockstep)
        self.clock_pub = self.diag.endpoint(wire.publisher(self, ClockMsg, topics.CLOCK,
                                                           qos.CLOCK))
        self.wheels_pub = self.diag.endpoint(
            wire.publisher(self, WheelSpeeds, topics.WHEEL_SPEEDS, sensor_qos))
        self.imu_pub = self.diag.endpoint(wire.publisher(self, Imu, topics.IMU, sensor_qos))
        self.powertrain_pub = self.diag.endpoint(
            wire.publisher(self, PowertrainState, topics.POWERTRAIN_STATE, sensor_qos))
        self.gnss_pub = self.diag.endpoint(
            wire.publisher(self, NavSatFix, topics.GNSS_FIX, sensor_qos))
        self.gnss_velocity_pub = self.diag.endpoint(wire.publisher(
            self, TwistWithCovarianceStamped, topics.GNSS_VELOCITY, sensor_qos))
        self.driver_pub = self.diag.endpoint(
            wire.publisher(self, DriverRequest, topics.DRIVER_REQUEST, control))
        self.truth_pub = self.diag.endpoint(self.create_publisher(GroundTruth,
                                                                  topics.GROUND_TRUTH,
                                                                  qos.RECORDED))
        self.diag.subscribe(TorqueCommand, topics.TORQUE_COMMAND, self.on_command, control)
        self.create_service(Trigger, "~/start", self.on_start)
        if self.lockstep:
            self.diag.timer(0.02, "lockstep_watchdog", self.lockstep_watchdog, steady)
        else:
            self.tick_timer = self.diag.timer(self.step_s, "tick", self.realtime_tick, steady,
                                              autostart=False)
        if self.params["autostart"]:
            self.autostart_timer = self.create_timer(0.1, self.check_autostart, clock=steady)
        self.diag.values.update(ready="true", state=self.state, steps=str(self.steps),
                                mode="lockstep" if self.lockstep else "realtime")
        self.diag.set_status(OK, "ready, waiting for start")

    # ------------------------------------------------------------------ start
    def on_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """Service ~/start: begin the scenario (once)."""
        response.success = self.start()
        response.message = "started" if response.success else f"already {self.state}"
        return response

    def check_autostart(self) -> None:
        """Start once every endpoint is matched, ``start_delay_s`` later."""
        if self.state != "waiting":
            self.autostart_timer.cancel()
            return
        connected = (all(p.get_subscription_count() > 0 for p in
                         (self.wheels_pub, self.imu_pub, self.powertrain_pub, self.driver_pub))
                     and self.count_publishers(topics.TORQUE_COMMAND) > 0)
        if not connected:
            self.connected_at = None
        elif self.connected_at is None:
            self.connected_at = time.monotonic()
        elif time.monotonic() - self.connected_at >= self.params["start_delay_s"]:
            self.start()

    def start(self) -> bool:
        """Publish the first sample and begin stepping; False if already started."""
        if self.state != "waiting":
            return False
        self.state = "running"
        self.diag.values["state"] = self.state
        self.diag.set_status(OK, "running")
        self.started_at = time.monotonic()
        self.publish_sample()
        if not self.lockstep:
            self.interval.open(time.monotonic())
            self.tick_timer.reset()
        return True

    # ------------------------------------------------------------------ the loop
    def publish_sample(self) -> None:
        """Sample sensors and driver at the current time and publish them (step k)."""
        plant, pt = self.plant, self.vehicle.powertrain
        time_s = plant.time_s
        clock = wire.new(ClockMsg)
        clock.clock = convert.stamp(time_s)
        self.clock_pub.publish(wire.encoded(clock))
        sample = self.sensors.sample(plant)
        motor_speed = pt.gear_ratio * 0.5 * (plant.omega[0] + plant.omega[1])
        self.torque_driver = self.scenario.driver.torque_request(time_s, motor_speed, pt)
        plant.set_brake(self.scenario.driver.brake_at(time_s))  # held until the next sample
        self.sample_ns = convert.nanoseconds(convert.stamp(time_s))
        self.sequence += 1
        accel_std = self.sensors.settings.accelerometer.noise_std_mps2
        self.wheels_pub.publish(wire.encoded(convert.wheel_speeds_msg(sample, self.sequence)))
        self.imu_pub.publish(wire.encoded(convert.imu_msg(sample, accel_std)))
        self.powertrain_pub.publish(wire.encoded(convert.powertrain_msg(sample, motor_speed,
                                                                        self.sequence)))
        self.driver_pub.publish(wire.encoded(convert.driver_msg(
            time_s, self.torque_driver, self.scenario.driver.pedal_at(time_s), self.sequence)))
        for report in self.sensors.gnss_reports(plant):  # a scenario with a receiver
            self.gnss_pub.publish(wire.encoded(convert.nav_sat_fix_msg(report.position)))
            self.gnss_velocity_pub.publish(wire.encoded(convert.gnss_velocity_msg(
                report.velocity)))
            self.diag.tick(topics.GNSS_FIX)
            self.diag.tick(topics.GNSS_VELOCITY)
        # the truth after the samples are out (the estimator works meanwhile); no reply
        # can come before it is noted: callbacks run once this method has returned
        truth = self.recorder.truth(self.sample_ns, plant)
        if self.truth_pub.get_subscription_count() > 0:  # volatile: unmatched, to nobody
            self.truth_pub.publish(ground_truth_msg(truth, convert.stamp(time_s), self.sequence))
            self.diag.tick(topics.GROUND_TRUTH)
        self.timing.published(self.sample_ns)
        self.wait_started = time.monotonic()
        self.k += 1
        for topic in (topics.CLOCK, topics.WHEEL_SPEEDS, topics.IMU, topics.POWERTRAIN_STATE,
                      topics.DRIVER_REQUEST):
            self.diag.tick(topic)

    def integrate(self, torque_nm: float) -> None:
        """Hold ``torque_nm`` over one control step."""
        self.integrate_substeps(self.substeps, torque_nm)

    def integrate_substeps(self, count: int, torque_nm: float) -> None:
        """Hold ``torque_nm`` over ``count`` plant sub-steps (as the in-process loop does)."""
        if count > 0:
            self.plant.advance(torque_nm, count)

    def advance(self, torque_nm: float) -> None:
        """Integrate one step, then publish the next sample or finish."""
        self.integrate(torque_nm)
        if self.k >= self.steps:
            self.finish()
        else:
            self.publish_sample()

    def revert(self) -> float:
        """Apply the driver's torque (no command): record it, report it; returns it [N m]."""
        if self.torque_source != "driver":
            self.torque_source = "driver"
            self.reverted_at = time.monotonic()
            self.diag.values["reverted_at_monotonic_s"] = repr(self.reverted_at)
            self.diag.set_status(WARN, "no torque command: applying the driver's torque")
        self.diag.count("steps_driver_torque")
        if self.sample_ns is not None:
            self.recorder.applied(self.sample_ns, self.torque_driver, self.torque_driver)
        return self.torque_driver

    def use_controller(self) -> None:
        """A command arrived in time: report the controller as the torque source."""
        if self.torque_source != "controller":
            self.torque_source = "controller"
            self.diag.set_status(OK, "running")

    def lockstep_watchdog(self) -> None:
        """Lockstep: no command within ``lockstep_wait_s``: the driver's torque for this step."""
        if self.state == "running" \
                and time.monotonic() - self.wait_started > self.params["lockstep_wait_s"]:
            self.diag.count("command_timeouts")
            self.timing.applied(self.sample_ns, False)
            self.advance(self.revert())

    def realtime_tick(self) -> None:
        """Realtime: close the interval if its command never came, then publish the next
        sample (sensors go out on the tick; the interval is integrated when its command
        arrives, see on_command)."""
        if self.state != "running":
            return
        now = time.monotonic()
        self.timing.tick(now)
        if not self.interval.done:  # deadline miss: no command for the last sample in T_s
            self.timing.applied(self.sample_ns, False)
            if self.last_command_at is None \
                    or now - self.last_command_at > self.params["command_timeout_s"]:
                self.interval.override(self.revert())
            self.interval.close(self.integrate_substeps)
        if self.k >= self.steps:
            self.finish()
            return
        self.publish_sample()
        self.interval.open(time.monotonic())

    def finish(self) -> None:
        """End of the scenario: write the trace and the run summary."""
        self.state = "finished"
        if not self.lockstep:
            self.tick_timer.cancel()
        wall = self.write_outputs()
        self.diag.values["state"] = self.state
        self.diag.set_status(OK, f"finished {self.steps} steps in {wall:.2f} s")
        self.diag.publish()

    def destroy_node(self) -> None:
        """Stopped (Ctrl-C, SIGTERM) before the scenario's end: write what was run so far,
        ``"state": "interrupted"`` in run.json, then leave ROS."""
        if self.state == "running":
            self.state = "interrupted"
            self.write_outputs()
        super().destroy_node()

    def write_outputs(self) -> float:
        """Write trace.csv, timing.csv and run.json of the samples so far into
        ``output_dir`` (nothing when it is empty); returns the wall time since start [s]."""
        wall = time.monotonic() - self.started_at
        summary = {"scenario": self.scenario.name, "mode": self.diag.values["mode"],
                   "state": self.state, "steps": self.steps, "steps_published": self.k,
                   "step_s": self.step_s, "sim_time_s": self.plant.time_s, "wall_time_s": wall,
                   "realtime_factor": self.plant.time_s / wall if wall > 0 else math.nan,
                   "solver_failures": self.solver_failures,
                   "antilock_cycles": self.plant.antilock.cycles,
                   **dict(self.diag.counters), **self.recorder.missing(),
                   **self.timing_summary()}
        out = str(self.params["output_dir"])
        if out:
            Path(out).mkdir(parents=True, exist_ok=True)
            self.recorder.trace().write_csv(Path(out) / "trace.csv")
            self.timing.write_csv(Path(out) / "timing.csv")
            with open(Path(out) / "run.json", "w", encoding="utf-8") as stream:
                json.dump(summary, stream, indent=2)
        return wall

    # ------------------------------------------------------------------ inputs
    def on_command(self, msg: TorqueCommand) -> None:
        """A torque command: apply it (lockstep: the one of the waiting step)."""
        now = time.monotonic()
        self.diag.tick(topics.TORQUE_COMMAND)
        problem = convert.command_problem(msg)
        if problem:
            self.diag.reject(topics.TORQUE_COMMAND, problem)
            return
        stamp_ns = convert.nanoseconds(msg.source_stamp)
        command = convert.torque_command(msg)
        self.solver_failures = max(self.solver_failures, command.solver_failures)
        self.recorder.command(stamp_ns, command)
        self.recorder.command_basis(stamp_ns, msg.state_speed, msg.state_position,
                                    (msg.sigma_ref_fl, msg.sigma_ref_fr))
        self.timing.command(stamp_ns, now)
        torque = command.torque_mod
        if torque > self.torque_driver:
            self.diag.count("commands_clamped_to_driver")
            torque = self.torque_driver
        if not self.lockstep:
            self.last_command_at = now
            on_time = not self.interval.done and stamp_ns == self.sample_ns
            self.interval.change(now, torque)
            if on_time:  # the command for the open interval: integrate it now
                self.timing.applied(self.sample_ns, True)
                self.use_controller()
                self.interval.close(self.integrate_substeps)
            return
        if self.state != "running" or stamp_ns != self.sample_ns:
            self.diag.count("commands_not_for_this_step")
            return
        self.timing.applied(self.sample_ns, True)
        self.use_controller()
        self.advance(torque)

    def timing_summary(self) -> dict[str, Any]:
        """The run's timing: latency percentiles (in lockstep: each step's chain, from its
        sample going out to its command), and in realtime also jitter, deadline misses and
        when the first sample went out (the origin of timing.csv's ``tick_s``)."""
        summary = self.timing.summary()
        if self.lockstep:  # no ticks: the plant waits for each command
            return {k: summary[k] for k in LOCKSTEP_TIMING_KEYS}
        return {**summary, "first_sample_monotonic_s": self.timing.first_published_s()}

    def report(self) -> dict[str, Any]:
        """Progress and timing for the diagnostics; in realtime the latency and jitter of
        the last :data:`~traction_control.nodes.timing.RECENT_SAMPLES` samples (the whole
        run's are in run.json at the end), the counts since the start."""
        out = {"step": str(self.k), "sim_time_s": f"{self.plant.time_s:.4f}",
               "torque_source": self.torque_source}
        if not self.lockstep:
            out["timing_window_samples"] = str(RECENT_SAMPLES)
            out.update({k: f"{v:.6g}" if isinstance(v, float) else str(v)
                        for k, v in self.timing.summary(recent=True).items()})
        return out


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run traction_control plant_simulator``."""
    from traction_control.nodes.runtime import run_node
    return run_node(PlantSimulator, "plant_simulator", args)


if __name__ == "__main__":
    sys.exit(main())
