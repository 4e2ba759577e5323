"""The closed loop in one process: plant, sensors, driver and the vehicle stack.

Per control step k (t_k = k T_s): sample the sensors (and hand the estimator the GNSS
fixes and speeds reported now, matched to the road), compute the driver's request, run
the stack (estimator, preview, predictor, NMPC), record, then integrate the plant over
T_s with the command held (zero-order hold).
"""

from __future__ import annotations

import dataclasses
from typing import Callable


import numpy as np

from traction_control.analysis.trace import COLUMNS, Trace
from traction_control.control.command import MODES
from traction_control.control.nmpc import TractionController
from traction_control.control.reference_slip import ReferenceSlipMap
from traction_control.control.settings import ControllerSettings
from traction_control.estimation.road_frame import RoadFrame
from traction_control.estimation.speed import EstimatorSettings
from traction_control.friction.arbiter import FrictionArbiter
from traction_control.model.plant import Plant, true_slip_ratio
from traction_control.params import VehicleParams
from traction_control.sim.scenario import Scenario
from traction_control.sim.sensors import SensorSettings, Sensors
from traction_control.sim.stack import StackOutput, VehicleStack

PLANT_STEP_S = 5e-4


@dataclasses.dataclass
class RunResult:
    """A finished run: the trace, the controller's counters and, with a GNSS receiver, the
    estimator's (:meth:`~traction_control.estimation.speed.SpeedEstimator.gnss_counters`)."""

    trace: Trace
    solver_failures: int
    configuration: str
    scenario: Scenario
    gnss: dict[str, float | int | bool] | None = None


def trace_values(plant: Plant, out: StackOutput, reference: ReferenceSlipMap) -> tuple[float, ...]:
    """One trace row from the plant's truth and the stack's step, in the order of
    :data:`~traction_control.analysis.trace.COLUMNS` (see :func:`trace_row`)."""
    po = plant.outputs()
    radius = plant.radius_m
    omega = plant.omega
    slip = true_slip_ratio(omega, plant.speed_mps, radius).tolist()
    sref = reference(po.mu[:2], po.fz_n[:2]).tolist()
    w_fl, w_fr, w_rl, w_rr = omega.tolist()
    mu_fl, mu_fr = po.mu[:2].tolist()
    fz_fl, fz_fr = po.fz_n[:2].tolist()
    ctrl_fl, ctrl_fr = np.asarray(out.preview.sigma_ref_now, dtype=float).tolist()
    cmd = out.command
    return (plant.time_s, cmd.torque_driver, cmd.torque_mod, po.motor_torque_nm,
            plant.speed_mps, out.state.speed_mps, plant.position_m, out.state.position_m,
            po.accel_mps2, w_fl, w_fr, w_rl, w_rr, w_fl * radius, w_fr * radius,
            slip[0], slip[1], sref[0], sref[1], ctrl_fl, ctrl_fr, mu_fl, mu_fr, fz_fl, fz_fr,
            MODES.index(cmd.mode), {"ok": 1, "failed": 0}.get(cmd.solver_status, -1),
            cmd.solve_time_s * 1e3)


def trace_row(plant: Plant, out: StackOutput, reference: ReferenceSlipMap) -> dict[str, float]:
    """One trace row from the plant's truth and the stack's step, by column name."""
    return dict(zip(COLUMNS, trace_values(plant, out, reference), strict=True))


def run_closed_loop(base_vehicle: VehicleParams, settings: ControllerSettings, scenario: Scenario,
                    configuration: str, sensor_settings: SensorSettings,
                    estimator_settings: EstimatorSettings, *,
                    controller: TractionController | None = None,
                    progress: Callable[[float], None] | None = None,
                    arbiter: FrictionArbiter | None = None,
                    on_step: Callable[[StackOutput], None] | None = None,
                    road: RoadFrame | None = None) -> RunResult:
    """Run ``scenario`` with the controller in ``configuration``.

    Args:
        base_vehicle: the vehicle file; the scenario's powertrain overrides apply to the
            plant and to the controller alike (the paper matches tau in both).
        controller: reuse a built controller (same settings and vehicle tau).
        progress: called with the fraction done after every step.
        arbiter: friction from V2X/file maps policed by the on-board estimate (see
            :class:`~traction_control.sim.stack.VehicleStack`) instead of the scenario's map.
        on_step: called with every step's stack output.
        road: where the road is, for a scenario with a GNSS receiver (default: the
            scenario's ``geometry`` or config/road.yaml).
    """
    vehicle = scenario.vehicle(base_vehicle)
    plant = Plant(vehicle, scenario.road, PLANT_STEP_S, scenario.initial_speed_mps)
    receiver_road = (road or scenario.road_frame()) if scenario.gnss is not None else None
    sensors = Sensors(scenario.sensors(sensor_settings), scenario.seed, receiver_road)
    stack = VehicleStack(vehicle, settings, configuration, scenario.controller_map,
                         estimator_settings, scenario.initial_speed_mps, controller, arbiter)
    reference = ReferenceSlipMap(vehicle.tire, settings.reference_slip)
    substeps = int(round(settings.horizon.step_s / PLANT_STEP_S))
    steps = int(round(scenario.duration_s / settings.horizon.step_s))
    trace = Trace()
    pt = vehicle.powertrain
    for k in range(steps):
        sample = sensors.sample(plant)
        for report in sensors.gnss_reports(plant):
            assert receiver_road is not None  # reports come only from a receiver
            stack.estimator.add_reading(report.position, receiver_road)
            stack.estimator.add_velocity(report.velocity, receiver_road)
        motor_speed = pt.gear_ratio * 0.5 * (plant.omega[0] + plant.omega[1])
        torque_driver = scenario.driver.torque_request(plant.time_s, motor_speed, pt)
        out = stack.step(sample, torque_driver)
        if on_step is not None:
            on_step(out)
        trace.add_values(trace_values(plant, out, reference))
        plant.set_brake(scenario.driver.brake_at(plant.time_s))
        plant.advance(out.command.torque_mod, substeps)
        if progress is not None:
            progress((k + 1) / steps)
    return RunResult(trace=trace, solver_failures=stack.controller.failures,
                     configuration=configuration, scenario=scenario,
                     gnss=stack.estimator.gnss_counters() if receiver_road is not None else None)


