"""The controller's internal model, eq. (1)-(18) of the paper.

State (2):   x = [T_m,F, omega_FL, omega_FR, s_FL, s_FR, e_int,FL, e_int,FR]
Control (3): u = [T_m,F,mod, eps_sigma,FL, eps_sigma,FR]
Stage parameters (constant over one stage): p = [mu_FL, mu_FR, sigma_ref_FL,
sigma_ref_FR, F_z,FL, F_z,FR] - the previewed friction (19), the reference slip
(18) and the vertical loads, held constant along the horizon as in the paper.

One function, :func:`dynamics`, serves CasADi symbols (the OCP, the predictor)
and numbers alike. Parameters derive from the vehicle file
(:meth:`InternalModelParams.from_vehicle`), so the mismatch with the plant is the
physics the paper's model leaves out (carcass relaxation, load transfer along the
horizon, drag, rolling resistance, the rear axle, the motor envelope, the
differential's inertia coupling, driveline losses), not a different number.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import casadi as ca

from traction_control.model.tire import SimplifiedMF
from traction_control.params import VehicleParams


@dataclasses.dataclass(frozen=True)
class StateIndex:
    """Positions of the named quantities of the state vector (2)."""

    torque: int = 0
    omega_fl: int = 1
    omega_fr: int = 2
    slip_speed_fl: int = 3
    slip_speed_fr: int = 4
    e_int_fl: int = 5
    e_int_fr: int = 6
    size: int = 7


@dataclasses.dataclass(frozen=True)
class ControlIndex:
    """Positions in the control vector (3)."""

    torque_mod: int = 0
    eps_fl: int = 1
    eps_fr: int = 2
    size: int = 3


@dataclasses.dataclass(frozen=True)
class StageParamIndex:
    """Positions in the stage parameter vector p."""

    mu_fl: int = 0
    mu_fr: int = 1
    sigma_ref_fl: int = 2
    sigma_ref_fr: int = 3
    fz_fl: int = 4
    fz_fr: int = 5
    size: int = 6


X = StateIndex()
U = ControlIndex()
P = StageParamIndex()


@dataclasses.dataclass(frozen=True)
class InternalModelParams:
    """Constants of eq. (4)-(15), all SI.

    Attributes:
        tau: powertrain time constant of eq. (4) [s].
        gear_ratio: G_r,F of eq. (6) [-].
        radius: R_F [m].
        inertia: J_omega,F, effective inertia of one front wheel [kg m^2].
        mass: m of eq. (14) [kg].
        mf: nominal simplified Magic Formula coefficients B0, C0, D0 of eq. (8).
        v_reg: regularisation speed of the slip ratio (9) in the tyre force [m/s].
        v_ctrl: low-speed floor of the controlled slip ratio in the error (17) [m/s].
        max_torque: the motor's peak torque [N m] (scaling and bounds, not dynamics).
    """

    tau: float
    gear_ratio: float
    radius: float
    inertia: float
    mass: float
    mf: SimplifiedMF
    v_reg: float
    v_ctrl: float
    max_torque: float

    @classmethod
    def from_vehicle(cls, vehicle: VehicleParams, *, v_reg: float, v_ctrl: float,
                     tau: float | None = None) -> "InternalModelParams":
        """Derive the model from the vehicle file.

        * J_omega,F: wheel inertia plus half the motor rotor inertia reflected through
          the reduction (J_w + J_m G^2 / 2): the inertia each wheel sees when both
          front wheels turn alike, which the model's symmetric eq. (5)-(6) assume.
        * B0, C0, D0: fit of eq. (8) to the full Magic Formula at the static front load.
        * tau: the vehicle's, unless overridden (the paper matches model and plant tau).
        """
        pt = vehicle.powertrain
        inertia = vehicle.wheels.front_inertia_kgm2 + 0.5 * pt.motor_inertia_kgm2 * pt.gear_ratio**2
        mf = SimplifiedMF.fit(vehicle.tire, vehicle.static_front_wheel_load_n)
        return cls(tau=pt.time_constant_s if tau is None else tau, gear_ratio=pt.gear_ratio,
                   radius=vehicle.wheels.radius_m, inertia=inertia, mass=vehicle.body.mass_kg,
                   mf=mf, v_reg=v_reg, v_ctrl=v_ctrl, max_torque=pt.motor_max_torque_nm)


def slip_ratio(slip_speed: Any, omega: Any, radius: float, v_floor: float,
               sqrt: Any = ca.sqrt) -> Any:
    """Slip ratio of eq. (9), sigma = s / (omega R), regularised near standstill.

    The denominator is sqrt((omega R)^2 + v_floor^2): equal to omega R once the wheel
    turns much faster than ``v_floor`` [m/s], and bounded away from zero at rest, where
    the ratio is ill-defined; there sigma ~ s / v_floor, a slip *speed* measure.
    """
    wr = omega * radius
    return slip_speed / sqrt(wr * wr + v_floor * v_floor)


def tyre_forces(x: Any, p: Any, m: InternalModelParams) -> tuple[Any, Any]:
    """Slip ratios (9) and longitudinal forces (7)-(8), (11)-(12) of both front tyres.

    Returns:
        (sigma, force): CasADi columns [FL, FR] of slip ratio [-] and force [N].
    """
    sigmas, forces = [], []
    for omega_i, slip_i, mu_i, fz_i in ((X.omega_fl, X.slip_speed_fl, P.mu_fl, P.fz_fl),
                                         (X.omega_fr, X.slip_speed_fr, P.mu_fr, P.fz_fr)):
        sigma = slip_ratio(x[slip_i], x[omega_i], m.radius, m.v_reg)  # (9)
        sigmas.append(sigma)
        forces.append(m.mf.force_coefficient(sigma, p[mu_i], ca.sin, ca.atan) * p[fz_i])
    return ca.vertcat(*sigmas), ca.vertcat(*forces)


def dynamics(x: Any, u: Any, p: Any, m: InternalModelParams, forces: Any = None) -> Any:
    """Right-hand side f(x, u) of eq. (1) for one stage with parameters p.

    Args:
        forces: the two front tyre forces [N]; computed from x by :func:`tyre_forces`
            when omitted (the integrator passes them as symbols to shape its Jacobian).

    Returns a CasADi column of length 7 (SX/MX for symbols, DM for numbers).
    """
    if forces is None:
        forces = tyre_forces(x, p, m)[1]
    torque = x[X.torque]
    # (4) powertrain lag
    d_torque = (u[U.torque_mod] - torque) / m.tau
    # (6) open differential: equal split of the motor torque through the gear
    t_wheel = torque * m.gear_ratio / 2.0
    d_omega, d_slip, d_eint = [], [], []
    for side, (omega_i, slip_i, sref_i) in enumerate(
            ((X.omega_fl, X.slip_speed_fl, P.sigma_ref_fl),
             (X.omega_fr, X.slip_speed_fr, P.sigma_ref_fr))):
        force = forces[side]
        d_omega.append((t_wheel - force * m.radius) / m.inertia)  # (5)
        # (15) = (13) with (5) and (14)
        d_slip.append((-m.radius**2 / m.inertia - 2.0 / m.mass) * force
                      + t_wheel * m.radius / m.inertia)
        sigma_ctrl = slip_ratio(x[slip_i], x[omega_i], m.radius, m.v_ctrl)
        d_eint.append(p[sref_i] - sigma_ctrl)  # (16), (17)
    return ca.vertcat(d_torque, *d_omega, *d_slip, *d_eint)


SLOPE_SMOOTHING = 0.05  # [-] width of the smooth clip of the tyre slope at zero


def stable_jacobian(x: Any, u: Any, p: Any, m: InternalModelParams) -> Any:
    """df/dx with the tyre slope dmu_x/dsigma replaced by its non-negative part.

    Beyond the force peak the slip mode is physically unstable; its fast growth rate
    near standstill would make the Rosenbrock matrix I - gamma h J singular. This
    Jacobian keeps the stiff, stable part (rising branch) implicit and treats the
    unstable branch explicitly (see :mod:`traction_control.model.integrators`). The
    clip is smooth, (a + sqrt(a^2 + d^2)) / 2 with d = SLOPE_SMOOTHING (the slope at
    zero slip is about 21), so the discrete model stays differentiable for the solvers.
    Keeping a bounded negative slope instead (W down to 1/2) was tried and made the
    steps that cross the peak near standstill less accurate, not more.
    """
    forces = ca.SX.sym("forces", 2)
    sigma_sym = ca.SX.sym("sigma_sym")
    mu_sym = ca.SX.sym("mu_sym")
    slope = ca.Function("slope", [sigma_sym, mu_sym], [ca.jacobian(
        m.mf.force_coefficient(sigma_sym, mu_sym, ca.sin, ca.atan), sigma_sym)])
    f = dynamics(x, u, p, m, forces)
    sigma, actual = tyre_forces(x, p, m)
    d_sigma_dx = ca.jacobian(sigma, x)
    rows = []
    for side, (mu_i, fz_i) in enumerate(((P.mu_fl, P.fz_fl), (P.mu_fr, P.fz_fr))):
        a = slope(sigma[side], p[mu_i])
        gain = 0.5 * (a + ca.sqrt(a * a + SLOPE_SMOOTHING**2)) * p[fz_i]
        rows.append(gain * d_sigma_dx[side, :])
    d_force_dx = ca.vertcat(*rows)
    jac = ca.jacobian(f, x) + ca.mtimes(ca.jacobian(f, forces), d_force_dx)
    return ca.substitute(jac, forces, actual)


def slip_error(x: Any, p: Any, m: InternalModelParams) -> Any:
    """Slip-ratio errors e_Fj = sigma_ref - sigma of eq. (17), left and right (CasADi)."""
    out = []
    for omega_i, slip_i, sref_i in ((X.omega_fl, X.slip_speed_fl, P.sigma_ref_fl),
                                    (X.omega_fr, X.slip_speed_fr, P.sigma_ref_fr)):
        out.append(p[sref_i] - slip_ratio(x[slip_i], x[omega_i], m.radius, m.v_ctrl))
    return ca.vertcat(*out)
