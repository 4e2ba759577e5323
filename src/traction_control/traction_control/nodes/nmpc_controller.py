"""``nmpc_controller``: the traction controller in one of the four configurations.

Wraps :class:`~traction_control.control.nmpc.TractionController` (OCP eq. 22-24, compiled RTI),
which guarantees 0 <= T_mod <= max(T_driver, 0) for every input. Around it this node keeps
the same guarantee for missing inputs: when its inputs go stale it passes the driver's torque
through (never more), and an invalid driver request counts as a request for no torque.
"""

from __future__ import annotations

import collections
import sys
from typing import Any, Sequence

import numpy as np
from rclpy.node import Node
from traction_msgs.msg import (ControllerDebug, DriverRequest, FrictionPreview, PredictedState,
                               TorqueCommand)

from traction_control.control.command import TorqueCommand as CoreCommand
from traction_control.control.command import admissible_driver_torque
from traction_control.control.nmpc import TractionController
from traction_control.cpu_latency import (MAX_US, CpuLatencyError, CpuLatencyRequest,
                                          held_report)
from traction_control.model.internal import X, slip_ratio
from traction_control.nodes import convert, qos, topics, wire
from traction_control.nodes.context import load_context
from traction_control.nodes.diagnostics import OK, WARN, Diagnostics, InputWatch, now_ns
from traction_control.nodes.matching import StampMatcher
from traction_control.nodes.params import COMMON, INPUT_TIMEOUT, ParameterTable, ParamSpec
from traction_control.nodes.timing import sorted_percentile

PUBLISH_DEBUG = ParamSpec("publish_debug", True, "publish the plan on /traction/controller_debug")
CPU_WAKEUP_LATENCY = ParamSpec(
    "cpu_wakeup_latency_us", -1, "hold this CPU wake-up latency limit [us] while the node runs "
    "(Linux PM QoS, /dev/cpu_dma_latency, needs write access; system-wide, so it speeds up "
    "every node's wake-ups); 0 keeps idle CPUs polling; -1 leaves the system's setting",
    limits=(-1, MAX_US))


class NmpcController(Node):
    """Decides the motor torque command T_mod from state, prediction, preview and driver.

    Subscribes /traction/predicted_state (which carries the state estimate it was predicted
    from), /traction/friction_preview and /driver/torque_request; publishes
    /powertrain/torque_command and /traction/controller_debug. Lockstep: the three inputs of
    one stamp are joined exactly. Realtime: prediction and preview are joined by stamp, with
    the latest driver request. Inputs stale for longer than ``input_timeout_s``: the
    driver's torque is passed through (MODE_PASSTHROUGH). Each command is published before
    the solver's preparation for the next step is posted (RTI's split); the solver is warmed
    up by one step and a reset before the first input.
    """

    PARAMETERS = COMMON + (INPUT_TIMEOUT, PUBLISH_DEBUG, CPU_WAKEUP_LATENCY)

    def __init__(self) -> None:
        super().__init__("nmpc_controller")
        self.params = ParameterTable(self, self.PARAMETERS)
        context = load_context(self.params)
        self.settings = context.controller
        self.lockstep = bool(self.params["lockstep"])
        self.diag = Diagnostics(self, self.params["diagnostics_period_s"], extra=self.timings)
        self.diag.values["state"] = "building the solver"
        self.cpu_latency, self.cpu_latency_problem = self.request_cpu_latency()
        self.controller = TractionController(context.vehicle, self.settings, context.configuration)
        self.controller.warm_up()  # one step and a reset: the first command not late
        self.points = self.settings.horizon.horizon_steps + 1
        names = ("predicted", "preview") + (("driver",) if self.lockstep else ())
        self.matcher = StampMatcher(names)
        self.driver_torque = 0.0      # latest admissible request [N m] (realtime)
        self.last_step_ns: int | None = None  # node clock of the last controller step [ns]
        self.first_driver_ns: int | None = None  # node clock of the first driver request [ns]
        self.solve_ms: collections.deque[float] = collections.deque(maxlen=400)
        self.modes: collections.Counter[str] = collections.Counter()
        self.sequence = 0
        timeout = self.params["input_timeout_s"]
        self.watch = self.diag.watch = InputWatch(self, {n: timeout for n in
                                            ("predicted", "preview", "driver")})
        control = qos.control_profile(self.lockstep)
        self.command_pub = self.diag.endpoint(
            wire.publisher(self, TorqueCommand, topics.TORQUE_COMMAND, control))
        self.debug_pub = self.diag.endpoint(
            self.create_publisher(ControllerDebug, topics.CONTROLLER_DEBUG, control))
        for msg_type, topic, callback in (
                (DriverRequest, topics.DRIVER_REQUEST, self.on_driver),
                (FrictionPreview, topics.FRICTION_PREVIEW, self.on_preview),
                (PredictedState, topics.PREDICTED_STATE, self.on_predicted)):
            self.diag.subscribe(msg_type, topic, callback, control)
        self.diag.timer(timeout / 2.0, "watchdog", self.watchdog)
        self.diag.values.update(ready="true", state="running",
                                configuration=context.configuration)
        self.diag.set_status(OK, "ready")

    # ------------------------------------------------------------------ inputs
    def on_driver(self, msg: DriverRequest) -> None:
        """The driver's request; an invalid one (NaN, negative) counts as 0 N m."""
        self.diag.tick(topics.DRIVER_REQUEST)
        valid = convert.valid_driver_torque(msg)
        if not valid:
            self.diag.reject(topics.DRIVER_REQUEST,
                             f"torque={msg.torque}, pedal={msg.pedal}: treated as 0 N m")
        self.watch.received("driver")
        if self.first_driver_ns is None:
            self.first_driver_ns = now_ns(self)
        self.driver_torque = admissible_driver_torque(msg.torque) if valid else 0.0
        # lockstep: offered even while stale, or a controller whose inputs went stale
        # would never complete a set again and pass the torque through to the end
        stepped = self.lockstep and valid and self.offer("driver", msg.header.stamp,
                                                         float(msg.torque))
        if not stepped and self.inputs_stale():
            self.pass_through(msg.header.stamp)

    def on_preview(self, msg: FrictionPreview) -> None:
        """A friction preview (joined with its state)."""
        preview, problem = convert.checked_preview(msg, self.points)
        if self.diag.accept_unless(topics.FRICTION_PREVIEW, problem, "preview"):
            self.offer("preview", msg.source_stamp, preview)

    def on_predicted(self, msg: PredictedState) -> None:
        """A delay-compensated state with the estimate it came from (joined with its
        preview)."""
        predicted, state = convert.predicted_state(msg), convert.vehicle_state(msg.state)
        if not self.diag.accept(topics.PREDICTED_STATE,
                                predicted.is_finite() and state.is_finite(), "predicted"):
            return
        self.offer("predicted", msg.source_stamp, (state, predicted))

    def offer(self, name: str, stamp: Any, value: Any) -> bool:
        """Step the controller once every input of one stamp is there; True when it did."""
        complete = self.matcher.put(name, convert.nanoseconds(stamp), value)
        if complete is None:
            return False
        torque_driver = complete["driver"] if self.lockstep else self.fresh_driver_torque()
        state, predicted = complete["predicted"]
        command = self.controller.step(state, predicted, complete["preview"], torque_driver)
        self.last_step_ns = now_ns(self)
        self.publish(command, stamp, state, complete["preview"])
        self.controller.prepare()  # RTI: the next step's preparation once the command is out
        # the plan is built only for someone (volatile QoS: unmatched, it reaches nobody)
        if self.params["publish_debug"] and self.debug_pub.get_subscription_count() > 0:
            self.publish_debug(command, stamp, complete["preview"].sigma_ref)
        return True

    def fresh_driver_torque(self) -> float:
        """The latest driver request, or 0 N m when it is stale [N m]."""
        if self.watch.age_s("driver") > self.params["input_timeout_s"]:
            return 0.0
        return self.driver_torque

    # ------------------------------------------------------------------ outputs
    def publish(self, command: CoreCommand, stamp: Any, state: Any = None,
                preview: Any = None) -> None:
        """Publish a command (with the state and preview it was computed for, when there
        are) and note it for the diagnostics."""
        self.sequence += 1
        self.command_pub.publish(wire.encoded(convert.command_msg(command, stamp, self.sequence,
                                                                  state, preview)))
        self.diag.tick(topics.TORQUE_COMMAND)
        self.modes[command.mode] += 1
        if command.solver_status != "not_run":
            self.solve_ms.append(command.solve_time_s * 1e3)

    def publish_debug(self, command: CoreCommand, stamp: Any, sigma_ref: np.ndarray) -> None:
        """Publish the plan over the horizon."""
        model = self.controller.model
        xs = command.plan_states
        slip = np.zeros((2, 0))
        if xs is not None:
            slip = np.vstack([
                slip_ratio(xs[:, X.slip_speed_fl], xs[:, X.omega_fl], model.radius,
                           model.v_ctrl, np.sqrt),
                slip_ratio(xs[:, X.slip_speed_fr], xs[:, X.omega_fr], model.radius,
                           model.v_ctrl, np.sqrt)])
        self.debug_pub.publish(convert.debug_msg(command, self.settings.horizon.step_s, stamp,
                                                 self.sequence, sigma_ref, slip))
        self.diag.tick(topics.CONTROLLER_DEBUG)

    def inputs_stale(self) -> bool:
        """True when the controller has not stepped for longer than ``input_timeout_s``
        (node clock) since its last step, or since the first driver request."""
        reference = self.last_step_ns if self.last_step_ns is not None else self.first_driver_ns
        if reference is None:
            return False
        timeout_ns = self.params["input_timeout_s"] * 1e9
        return now_ns(self) - reference > timeout_ns

    def pass_through(self, stamp: Any) -> None:
        """Inputs stale: pass the driver's (admissible) torque through, never more."""
        torque = self.fresh_driver_torque()
        self.publish(CoreCommand(convert.seconds(stamp), torque, torque, "passthrough", "not_run",
                                 solver_failures=self.controller.failures), stamp)
        self.diag.count("passthrough_stale_inputs")

    def watchdog(self) -> None:
        """Report whether the controller is stepping or passing the driver's torque through."""
        if self.inputs_stale():
            stale = ",".join(self.watch.stale()) or "no complete input set"
            self.diag.set_status(WARN, f"passthrough: stale inputs: {stale}")
        elif self.cpu_latency_problem:
            self.diag.set_status(WARN, f"running; {self.cpu_latency_problem}")
        else:
            self.diag.set_status(OK, "running")

    def request_cpu_latency(self) -> tuple[CpuLatencyRequest | None, str]:
        """Hold ``cpu_wakeup_latency_us`` if set; returns the request and why it was refused
        ('' when held or not asked for). A refusal is logged and reported, not fatal."""
        limit = int(self.params["cpu_wakeup_latency_us"])
        if limit < 0:
            self.diag.values["cpu_wakeup_latency"] = "not requested"
            return None, ""
        try:
            request = CpuLatencyRequest(limit)
        except CpuLatencyError as exc:
            self.get_logger().warning(str(exc))
            self.diag.values["cpu_wakeup_latency"] = f"refused: {exc}"
            return None, str(exc)
        self.diag.values["cpu_wakeup_latency"] = held_report(limit)
        return request, ""

    def destroy_node(self) -> None:
        """Withdraw the CPU wake-up latency request with the node."""
        if self.cpu_latency is not None:
            self.cpu_latency.close()
        super().destroy_node()

    def timings(self) -> dict[str, str]:
        """Solve times [ms] and mode counts for the diagnostics."""
        out = {f"mode {k}": str(v) for k, v in self.modes.items()}
        out["solver_failures"] = str(self.controller.failures)
        if self.solve_ms:
            ms = sorted(self.solve_ms)
            out.update(solve_ms_p50=f"{sorted_percentile(ms, 50):.3f}",
                       solve_ms_p99=f"{sorted_percentile(ms, 99):.3f}",
                       solve_ms_max=f"{ms[-1]:.3f}")
        return out


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run traction_control nmpc_controller``."""
    from traction_control.nodes.runtime import run_node
    return run_node(NmpcController, "nmpc_controller", args)


if __name__ == "__main__":
    sys.exit(main())
