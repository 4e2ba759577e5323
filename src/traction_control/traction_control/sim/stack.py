"""The vehicle-side stack in one object: estimator -> preview -> predictor -> NMPC.

The ROS graph runs these same blocks, one per node, in this order; the in-process
loop calls them directly. Both therefore give the same numbers. (Without a delay to
integrate over, the predictor uses no friction, and the graph's predictor runs beside the
map server instead of after it: the same numbers.)
"""

from __future__ import annotations

import dataclasses

import numpy as np

from traction_control.control.command import TorqueCommand
from traction_control.control.nmpc import TractionController
from traction_control.control.predictor import DelayPredictor, PredictedState, delay_steps
from traction_control.control.reference_slip import ReferenceSlipMap
from traction_control.control.settings import ControllerSettings
from traction_control.estimation.friction_estimator import FrictionEstimate, FrictionEstimator
from traction_control.estimation.speed import EstimatorSettings, SensorSample, SpeedEstimator
from traction_control.estimation.state import VehicleState
from traction_control.friction.arbiter import Arbitration, FrictionArbiter
from traction_control.friction.map import FrictionMap
from traction_control.friction.preview import FrictionPreview, PreviewSampler
from traction_control.params import VehicleParams


def compensated_delay(configuration: str, vehicle: VehicleParams) -> float:
    """The delay a configuration compensates [s]: the powertrain's for ``preview``, else 0."""
    return vehicle.powertrain.delay_s if configuration == "preview" else 0.0


def predicts_over_delay(configuration: str, vehicle: VehicleParams,
                        settings: ControllerSettings) -> bool:
    """Whether the predictor integrates over a delay (at least one integration step of
    ``settings``); only then does it need the friction under the wheels now
    (:attr:`DelayPredictor.needs_friction`), and so the preview."""
    return delay_steps(compensated_delay(configuration, vehicle),
                       settings.horizon.integration_step_s) > 0


@dataclasses.dataclass(frozen=True)
class StackOutput:
    """Everything one control step produced."""

    state: VehicleState
    preview: FrictionPreview
    predicted: PredictedState
    command: TorqueCommand
    estimates: tuple[FrictionEstimate, FrictionEstimate] | None = None
    arbitration: Arbitration | None = None


class VehicleStack:
    """Estimator, friction preview, delay predictor and controller for one configuration.

    Args:
        vehicle: vehicle parameters (as the controller knows them).
        settings: controller settings.
        configuration: passive, nmpc, preview or preview-nocomp.
        friction_map: the map the controller is given.
        estimator_settings: Kalman filter noise model.
        initial_speed_mps: V at the first sample.
        controller: reuse a built controller (its OCP/solver), reset here.
        arbiter: when given, the friction comes from it (V2X and file maps policed
            against the on-board estimate, see :mod:`traction_control.friction.arbiter`)
            instead of ``friction_map`` alone, and the on-board friction estimator runs.
    """

    def __init__(self, vehicle: VehicleParams, settings: ControllerSettings, configuration: str,
                 friction_map: FrictionMap, estimator_settings: EstimatorSettings,
                 initial_speed_mps: float = 0.0,
                 controller: TractionController | None = None,
                 arbiter: FrictionArbiter | None = None) -> None:
        self.vehicle = vehicle
        self.settings = settings
        self.friction_map = friction_map
        self.estimator = SpeedEstimator(vehicle, estimator_settings, initial_speed_mps)
        if controller is None:
            controller = TractionController(vehicle, settings, configuration)
        controller.reset()
        self.controller = controller
        hz = settings.horizon
        self.sampler = PreviewSampler(ReferenceSlipMap(vehicle.tire, settings.reference_slip),
                                      hz.horizon_steps, hz.step_s)
        self.dt_delay = compensated_delay(configuration, vehicle)
        self.predictor = DelayPredictor(controller.model, self.dt_delay, hz.integration_step_s,
                                        settings.integrator)
        self.arbiter = arbiter
        self.friction_estimator = (FrictionEstimator(controller.model, vehicle.tire) if arbiter
                                   else None)
        self._reach_s = hz.horizon_s + self.dt_delay
        self._last_state: VehicleState | None = None

    def step(self, sample: SensorSample, torque_driver: float) -> StackOutput:
        """One control step from a sensor sample and the driver's request [N m]."""
        state = self.estimator.update(sample)
        if state is None:  # refused sample: act on the last good estimate
            state = self._last_state or self._standstill(sample.time_s)
        self._last_state = state
        estimates, arbitration = None, None
        if self.arbiter is not None:
            estimates, arbitration = self._arbitrate(state)
            preview = self.sampler.sample(
                arbitration.friction_map, state.position_m, state.speed_mps,
                np.array([state.fz_fl, state.fz_fr]),
                preview=self.controller.uses_preview and arbitration.preview_ok,
                dt_delay=self.dt_delay,
                mu_now=None if arbitration.preview_ok else arbitration.mu_now)
        else:
            preview = self.preview(state)
        predicted = self.predictor.predict(state, preview.mu_now, preview.sigma_ref_now)
        command = self.controller.step(state, predicted, preview, torque_driver)
        self.predictor.record_command(state.time_s, command.torque_mod)
        self.controller.prepare()  # the command is decided: the next step's preparation
        return StackOutput(state, preview, predicted, command, estimates, arbitration)

    def _arbitrate(self, state: VehicleState) -> tuple[tuple[FrictionEstimate, FrictionEstimate]
                                                       | None, Arbitration]:
        assert self.arbiter is not None and self.friction_estimator is not None
        estimates = self.friction_estimator.update(state)
        if estimates is not None:
            self.arbiter.observe(state.time_s, state.position_m,
                                 (estimates[0].mu, estimates[1].mu),
                                 (estimates[0].confidence, estimates[1].confidence))
        reach = max(state.speed_mps, 0.0) * self._reach_s
        return estimates, self.arbiter.arbitrate(state.time_s, state.position_m, reach)

    def preview(self, state: VehicleState) -> FrictionPreview:
        """The friction preview for ``state`` in this configuration's mode."""
        return self.sampler.sample(self.friction_map, state.position_m, state.speed_mps,
                                   np.array([state.fz_fl, state.fz_fr]),
                                   preview=self.controller.uses_preview, dt_delay=self.dt_delay)

    def _standstill(self, time_s: float) -> VehicleState:
        fz = self.vehicle.static_front_wheel_load_n
        return VehicleState(time_s, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, fz, fz, 0.0)
