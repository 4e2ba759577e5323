"""``state_predictor``: delay compensation, the state dt_delay ahead (eq. 21 and Sec. 3.2).

Wraps :class:`~traction_control.control.predictor.DelayPredictor`: it integrates the internal
model over the powertrain's pure delay from the current estimate with the torque commands
already sent, which it learns from ``/powertrain/torque_command``.
"""

from __future__ import annotations

import sys
from typing import Any, Sequence

from rclpy.node import Node
from traction_msgs.msg import FrictionPreview, PredictedState, TorqueCommand, VehicleState

from traction_control.control.nmpc import make_model
from traction_control.control.predictor import DelayPredictor
from traction_control.nodes import convert, qos, topics, wire
from traction_control.nodes.context import load_context
from traction_control.nodes.diagnostics import OK, Diagnostics, InputWatch
from traction_control.nodes.matching import CommandGate, StampMatcher
from traction_control.nodes.params import COMMON, INPUT_TIMEOUT, ParameterTable
from traction_control.sim.stack import compensated_delay


class StatePredictor(Node):
    """Predicts x_in at t + dt_delay for every state estimate and its preview.

    Subscribes /vehicle/state, /traction/friction_preview (joined by stamp; only with a
    delay to integrate over, since without one the prediction uses no friction and runs
    beside the map server) and /powertrain/torque_command; publishes
    /traction/predicted_state, which carries the estimate it was predicted from (the
    controller's only state input). In lockstep the
    prediction for step k waits for the command of step k-1 (as in the in-process loop),
    unless step k+1 arrives first or that command came already (:class:`CommandGate`).
    Non-finite inputs and commands whose stamp does not advance are refused and counted.
    """

    PARAMETERS = COMMON + (INPUT_TIMEOUT,)

    def __init__(self) -> None:
        super().__init__("state_predictor")
        self.params = ParameterTable(self, self.PARAMETERS)
        context = load_context(self.params)
        settings = context.controller
        self.lockstep = bool(self.params["lockstep"])
        self.predictor = DelayPredictor(make_model(context.vehicle, settings),
                                        compensated_delay(context.configuration, context.vehicle),
                                        settings.horizon.integration_step_s, settings.integrator)
        self.points = settings.horizon.horizon_steps + 1
        # without a delay there is nothing to integrate, and friction is not used: the
        # prediction then waits for the state alone, beside the map server, not after it
        self.inputs = ("state", "preview") if self.predictor.needs_friction else ("state",)
        self.matcher = StampMatcher(self.inputs)
        self.gate = CommandGate(self.lockstep, self.predict)
        self.sequence = 0
        self.diag = Diagnostics(self, self.params["diagnostics_period_s"], extra=lambda: {
            "dt_delay_s": repr(self.predictor.dt_delay),
            "inputs": ",".join(self.inputs),
            "dropped_incomplete_sets": str(self.matcher.dropped)})
        timeout = self.params["input_timeout_s"]
        self.watch = self.diag.watch = InputWatch(
            self, {name: timeout for name in (*self.inputs, "command")})
        control = qos.control_profile(self.lockstep)
        self.publisher = self.diag.endpoint(
            wire.publisher(self, PredictedState, topics.PREDICTED_STATE, control))
        self.diag.subscribe(TorqueCommand, topics.TORQUE_COMMAND, self.on_command, control)
        self.diag.subscribe(VehicleState, topics.VEHICLE_STATE, self.on_state, control)
        if "preview" in self.inputs:
            self.diag.subscribe(FrictionPreview, topics.FRICTION_PREVIEW, self.on_preview,
                                control)
        self.diag.values.update(ready="true", state="running")
        self.diag.set_status(OK, "ready")

    def on_state(self, msg: VehicleState) -> None:
        """Keep a state estimate until its preview is there (if one is needed)."""
        state = convert.vehicle_state(msg)
        if not self.diag.accept(topics.VEHICLE_STATE, state.is_finite(), "state"):
            return
        self.offer("state", convert.nanoseconds(msg.header.stamp), (state, msg))

    def on_preview(self, msg: FrictionPreview) -> None:
        """Keep a preview until its state is there."""
        preview, problem = convert.checked_preview(msg, self.points)
        if self.diag.accept_unless(topics.FRICTION_PREVIEW, problem, "preview"):
            self.offer("preview", convert.nanoseconds(msg.source_stamp), preview)

    def offer(self, name: str, stamp_ns: int, value: Any) -> None:
        """Predict once state and preview of one stamp are there (and, in lockstep, the
        previous step's command)."""
        complete = self.matcher.put(name, stamp_ns, value)
        if complete is not None:
            self.gate.ready(stamp_ns, complete)

    def on_command(self, msg: TorqueCommand) -> None:
        """Remember a command that was sent (it acts after the delay)."""
        self.diag.tick(topics.TORQUE_COMMAND)
        stamp_ns = convert.nanoseconds(msg.source_stamp)
        problem = convert.command_problem(msg)
        if not problem and stamp_ns <= self.gate.last_command_ns:
            problem = "stamp does not advance"
        if problem:
            self.diag.reject(topics.TORQUE_COMMAND, problem)
            return
        self.watch.received("command")
        self.predictor.record_command(convert.seconds(msg.source_stamp), float(msg.torque_mod))
        self.gate.command(stamp_ns)

    def predict(self, inputs: dict[str, Any]) -> None:
        """Predict and publish for one input set (the state, and its preview with a delay)."""
        state, state_msg = inputs["state"]
        preview = inputs.get("preview")
        predicted = (self.predictor.predict(state, preview.mu_now, preview.sigma_ref_now)
                     if preview is not None else self.predictor.predict(state))
        self.sequence += 1
        self.publisher.publish(wire.encoded(convert.predicted_msg(predicted, self.sequence,
                                                                  state_msg)))
        self.diag.tick(topics.PREDICTED_STATE)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run traction_control state_predictor``."""
    from traction_control.nodes.runtime import run_node
    return run_node(StatePredictor, "state_predictor", args)


if __name__ == "__main__":
    sys.exit(main())
