"""The closed loop in one process: plant, sensors, driver and the vehicle stack.

Per control step k (t_k = k T_s): sample the sensors, compute the driver's request,
run the stack (estimator, preview, predictor, NMPC), record, then integrate the plant
over T_s with the command held (zero-order hold).
"""

from __future__ import annotations

import dataclasses
from typing import Callable


from traction_control.analysis.trace import Trace
from traction_control.control.command import MODES
from traction_control.control.nmpc import TractionController
from traction_control.control.reference_slip import ReferenceSlipMap
from traction_control.control.settings import ControllerSettings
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
    """A finished run: the trace and the controller's counters."""

    trace: Trace
    solver_failures: int
    configuration: str
    scenario: Scenario


def trace_row(plant: Plant, out: StackOutput, reference: ReferenceSlipMap) -> dict[str, float]:
    """One trace row from the plant's truth and the stack's step."""
    po = plant.outputs()
    omega = plant.omega
    slip = true_slip_ratio(omega, plant.speed_mps, plant.radius_m)
    sref = reference(po.mu[:2], po.fz_n[:2])
    cmd = out.command
    return {
        "time_s": plant.time_s, "torque_driver_nm": cmd.torque_driver,
        "torque_mod_nm": cmd.torque_mod, "torque_actual_nm": po.motor_torque_nm,
        "speed_mps": plant.speed_mps, "speed_est_mps": out.state.speed_mps,
        "position_m": plant.position_m, "position_est_m": out.state.position_m,
        "accel_mps2": po.accel_mps2,
        "omega_fl_radps": omega[0], "omega_fr_radps": omega[1],
        "omega_rl_radps": omega[2], "omega_rr_radps": omega[3],
        "wheel_speed_fl_mps": omega[0] * plant.radius_m,
        "wheel_speed_fr_mps": omega[1] * plant.radius_m,
        "slip_fl": slip[0], "slip_fr": slip[1], "sigma_ref_fl": sref[0], "sigma_ref_fr": sref[1],
        "ctrl_sigma_ref_fl": out.preview.sigma_ref_now[0],
        "ctrl_sigma_ref_fr": out.preview.sigma_ref_now[1],
        "mu_fl": po.mu[0], "mu_fr": po.mu[1], "fz_fl_n": po.fz_n[0], "fz_fr_n": po.fz_n[1],
        "mode": MODES.index(cmd.mode),
        "solver_ok": {"ok": 1, "failed": 0}.get(cmd.solver_status, -1),
        "solve_ms": cmd.solve_time_s * 1e3,
    }


def run_closed_loop(base_vehicle: VehicleParams, settings: ControllerSettings, scenario: Scenario,
                    configuration: str, sensor_settings: SensorSettings,
                    estimator_settings: EstimatorSettings, *,
                    controller: TractionController | None = None,
                    progress: Callable[[float], None] | None = None,
                    arbiter: FrictionArbiter | None = None,
                    on_step: Callable[[StackOutput], None] | None = None) -> RunResult:
    """Run ``scenario`` with the controller in ``configuration``.

    Args:
        base_vehicle: the vehicle file; the scenario's powertrain overrides apply to the
            plant and to the controller alike (the paper matches tau in both).
        controller: reuse a built controller (same settings and vehicle tau).
        progress: called with the fraction done after every step.
        arbiter: friction from V2X/file maps policed by the on-board estimate (see
            :class:`~traction_control.sim.stack.VehicleStack`) instead of the scenario's map.
        on_step: called with every step's stack output.
    """
    vehicle = scenario.vehicle(base_vehicle)
    plant = Plant(vehicle, scenario.road, PLANT_STEP_S, scenario.initial_speed_mps)
    sensors = Sensors(sensor_settings, scenario.seed)
    stack = VehicleStack(vehicle, settings, configuration, scenario.controller_map,
                         estimator_settings, scenario.initial_speed_mps, controller, arbiter)
    reference = ReferenceSlipMap(vehicle.tire, settings.reference_slip)
    substeps = int(round(settings.horizon.step_s / PLANT_STEP_S))
    steps = int(round(scenario.duration_s / settings.horizon.step_s))
    trace = Trace()
    pt = vehicle.powertrain
    for k in range(steps):
        sample = sensors.sample(plant)
        motor_speed = pt.gear_ratio * 0.5 * (plant.omega[0] + plant.omega[1])
        torque_driver = scenario.driver.torque_request(plant.time_s, motor_speed, pt)
        out = stack.step(sample, torque_driver)
        if on_step is not None:
            on_step(out)
        trace.add(trace_row(plant, out, reference))
        plant.advance(out.command.torque_mod, substeps)
        if progress is not None:
            progress((k + 1) / steps)
    return RunResult(trace=trace, solver_failures=stack.controller.failures,
                     configuration=configuration, scenario=scenario)


