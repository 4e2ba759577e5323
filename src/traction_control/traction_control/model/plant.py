"""The plant: a longitudinal vehicle closer to a real car than the internal model.

What it has that the controller's model (eq. 1-18) leaves out:

* longitudinal body with aerodynamic drag and rolling resistance;
* load transfer between the axles under acceleration (m a h / L, lagged by the
  suspension's pitch), so the front loads fall as the car accelerates;
* four wheels: the front pair driven through an open differential, whose equal
  torque split comes with the motor rotor's inertia coupling both wheels, the rear pair
  free; the speed of the undriven rear wheels is what a real car measures V with;
* a full Pacejka 2002 longitudinal Magic Formula per wheel with load dependency, and
  the tyre's transient response: a first-order relaxation length model with carcass
  damping, which also makes the tyre well behaved at standstill;
* powertrain with a first-order lag tau, a pure time delay, the motor's torque-speed
  envelope (constant torque, then constant power) and the driveline's efficiency in the
  direction the power flows, the rotor's inertial torque included (:func:`gear_input_torque`);
* friction brakes per wheel from the driver's brake pedal, modulated by the car's
  anti-lock brakes (:mod:`~traction_control.model.antilock`) on every substep.

Per-wheel friction comes from the ground-truth road (front wheels at S, rear wheels
at S - wheelbase). Integration: classical RK4 at a fixed step (0.5 ms by default),
well inside the stability limit of the fastest tyre-wheel mode (about 40 Hz). The
dynamics (:func:`plant_rhs`) are written once against :mod:`~traction_control.model.mathops`
and run as generated C, one call per integration step.
"""

from __future__ import annotations

import collections
import dataclasses
import itertools
import math
from typing import Any

import casadi as ca
import numpy as np

from traction_control.control.codegen import compile_functions
from traction_control.errors import ConfigError
from traction_control.friction.map import FrictionMap
from traction_control.model.antilock import AntiLockBrakes
from traction_control.model.mathops import CASADI
from traction_control.model.tire import full_mf_force, relaxation_length, slip_stiffness
from traction_control.params import VehicleParams


class PlantIndex:
    """Positions in the plant state vector (class attributes; slices for the wheels)."""

    speed = 0                 # V [m/s]
    position = 1              # S of the front axle [m]
    omega = slice(2, 6)       # fl, fr, rl, rr [rad/s]
    kappa = slice(6, 10)      # transient practical slip per tyre [-]
    torque = 10               # motor torque state of the lag [N m]
    accel_lag = 11            # acceleration seen by the load transfer [m/s^2]
    size = 12


Y = PlantIndex()


@dataclasses.dataclass(frozen=True)
class PlantOutputs:
    """Quantities derived from the plant state (ground truth)."""

    motor_torque_nm: float
    motor_speed_radps: float
    accel_mps2: float
    fz_n: np.ndarray        # per wheel [N]
    force_n: np.ndarray     # per wheel [N]
    mu: np.ndarray          # per wheel [-]


@dataclasses.dataclass(frozen=True)
class GearInput:
    """What the rotor hands the reduction gear (see :func:`gear_input_torque`)."""

    torque: Any      # T_g: motor torque less the rotor's inertial torque [N m]
    efficiency: Any  # e: eta with power flowing to the wheels, 1/eta flowing back [-]


def gear_input_torque(motor_torque: Any, net_front: Any, motor_speed: Any,
                      vehicle: VehicleParams, ops: Any = CASADI) -> GearInput:
    """The torque the rotor passes into the gear, with the efficiency in its power's direction.

    The rotor (J_m) turns at omega_m = G (omega_L + omega_R) / 2 and hands the gear
    T_g = T - J_m d(omega_m)/dt; the open differential gives each front wheel e G T_g / 2,
    and each wheel obeys J_w d(omega_i)/dt = e G T_g / 2 + net_i. The gear loses (1 - eta) of
    the power through it: e = eta when T_g omega_m >= 0 (the rotor drives the wheels: traction,
    or its inertia pushing them while the torque falls), e = 1/eta when the wheels drive the
    rotor. Eliminating the wheels' accelerations,

        T_g = (J_w T - J_m G / 2 (net_L + net_R)) / (J_w + e J_m G^2 / 2),

    whose sign does not depend on e, so the direction is found first. Both directions give
    T_g = 0 at the switch, so the wheels' accelerations are continuous across it.

    Args:
        motor_torque: T, the motor's delivered torque [N m].
        net_front: net_L + net_R, the tyre and rolling torques on the front wheels [N m].
        motor_speed: omega_m [rad/s].
    """
    pt, j_w = vehicle.powertrain, vehicle.wheels.front_inertia_kgm2
    numerator = j_w * motor_torque - 0.5 * pt.motor_inertia_kgm2 * pt.gear_ratio * net_front
    efficiency = ops.if_else(numerator * motor_speed >= 0.0, pt.efficiency, 1.0 / pt.efficiency)
    reflected = 0.5 * pt.motor_inertia_kgm2 * pt.gear_ratio**2
    return GearInput(numerator / (j_w + efficiency * reflected), efficiency)


def plant_rhs(y: Any, torque_in: Any, mu: Any, brake: Any, vehicle: VehicleParams,
              ops: Any = CASADI) -> tuple[Any, Any, Any, Any, Any]:
    """Right-hand side of the plant, dy/dt, for one state (CasADi symbols by default).

    Args:
        y: state (see :class:`PlantIndex`).
        torque_in: the motor torque request reaching the powertrain now (after the delay) [N m].
        mu: road friction under fl, fr, rl, rr [-].
        brake: brake torque the pedal asks for at fl, fr, rl, rr [N m]; it opposes the
            wheel's rotation, as tanh(omega R / :data:`BRAKE_SMOOTHING_MPS`): a locked
            wheel creeps at a few cm/s instead of chattering, and the wheel mode the
            brake's slope adds stays inside RK4's stability limit at 0.5 ms.

    Returns:
        (dy, tyre forces per wheel [N], acceleration [m/s^2], vertical loads per wheel [N],
        delivered motor torque [N m]).
    """
    b, w, pt, tire = vehicle.body, vehicle.wheels, vehicle.powertrain, vehicle.tire
    r = w.radius_m
    v = y[Y.speed]
    static = [0.5 * b.mass_kg * b.gravity_mps2 * b.front_weight_fraction] * 2 \
        + [0.5 * b.mass_kg * b.gravity_mps2 * (1.0 - b.front_weight_fraction)] * 2
    transfer = b.mass_kg * b.cog_height_m / b.wheelbase_m / 2.0
    signs = (-1.0, -1.0, 1.0, 1.0)  # load leaves the front axle when accelerating
    omega = [y[2 + i] for i in range(4)]
    kappa = [y[6 + i] for i in range(4)]
    fz, force, d_kappa, rolling = [], [], [], []
    for i in range(4):
        fz_i = ops.max(static[i] + signs[i] * transfer * y[Y.accel_lag], 50.0)
        slip_speed = omega[i] * r - v
        # relaxation length model: sigma_k dk/dt + |V| k = V_sx, with carcass damping
        deflection_rate = slip_speed - ops.fabs(v) * kappa[i]
        d_kappa.append(deflection_rate / relaxation_length(fz_i, tire, ops))
        kappa_eff = kappa[i] + tire.carcass_damping_nspm * deflection_rate \
            / slip_stiffness(fz_i, tire, ops)
        force.append(full_mf_force(kappa_eff, fz_i, mu[i], tire, ops))
        rolling.append(b.rolling_resistance * fz_i * r * ops.tanh(omega[i] * r / 0.05))
        fz.append(fz_i)
    motor_speed = pt.gear_ratio * 0.5 * (omega[0] + omega[1])
    envelope = pt.envelope_nm(motor_speed, ops)
    torque = ops.min(y[Y.torque], envelope)
    net = [-force[i] * r - rolling[i] - brake[i] * ops.tanh(omega[i] * r / BRAKE_SMOOTHING_MPS)
           for i in range(4)]
    gear_in = gear_input_torque(torque, net[0] + net[1], motor_speed, vehicle, ops)
    t_wheel = gear_in.efficiency * pt.gear_ratio * gear_in.torque / 2.0  # each front wheel
    d_omega = [(net[0] + t_wheel) / w.front_inertia_kgm2, (net[1] + t_wheel) / w.front_inertia_kgm2,
               net[2] / w.rear_inertia_kgm2, net[3] / w.rear_inertia_kgm2]
    drag = 0.5 * b.air_density_kgpm3 * b.drag_area_m2 * v * ops.fabs(v)
    accel = (force[0] + force[1] + force[2] + force[3] - drag) / b.mass_kg
    d_torque = (ops.min(ops.max(torque_in, 0.0), envelope) - y[Y.torque]) / pt.time_constant_s
    d_accel = (accel - y[Y.accel_lag]) / b.pitch_time_constant_s
    dy = ca.vertcat(accel, v, *d_omega, *d_kappa, d_torque, d_accel)
    return dy, ca.vertcat(*force), accel, ca.vertcat(*fz), torque


_FUNCTIONS: dict[tuple[VehicleParams, float, bool], tuple[dict[str, Any], str]] = {}
BRAKE_SMOOTHING_MPS = 0.3
"""Wheel surface speed over which a brake's torque builds up from zero [m/s] (see
:func:`plant_rhs`): its slope, up to 1540 N m x 0.29 m / (0.3 m/s x 0.9 kg m^2) = 1650 1/s
on a front wheel, is 0.83 / dt at 0.5 ms, inside RK4's 2.78."""
BATCHES = (10, 50)  # plant_steps_<n>: one control step of either preset at 0.5 ms


def plant_functions(vehicle: VehicleParams, dt: float,
                    use_codegen: bool = True) -> tuple[dict[str, Any], str]:
    """Compiled ``plant_substep`` (y, T_in, mu, brake) -> y+ (RK4 over dt), ``plant_steps_<n>``
    (y, T_in[n], mu, brake) -> y after each of n substeps (the same substep, accumulated),
    and ``plant_outputs`` (y, T_in, mu) -> (delivered torque, motor speed, acceleration,
    loads, forces; none depends on the brakes)."""
    key = (vehicle, dt, use_codegen)
    if key not in _FUNCTIONS:
        y = ca.SX.sym("y", Y.size)
        t_in = ca.SX.sym("t_in")
        mu = ca.SX.sym("mu", 4)
        brake = ca.SX.sym("brake", 4)
        dy, force, accel, fz, torque = plant_rhs(y, t_in, mu, brake, vehicle)
        f = ca.Function("plant_rhs", [y, t_in, mu, brake], [dy])
        k1 = dy
        k2 = f(y + 0.5 * dt * k1, t_in, mu, brake)
        k3 = f(y + 0.5 * dt * k2, t_in, mu, brake)
        k4 = f(y + dt * k3, t_in, mu, brake)
        step = ca.Function("plant_substep", [y, t_in, mu, brake],
                           [y + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)])
        motor_speed = vehicle.powertrain.gear_ratio * 0.5 * (y[2] + y[3])
        outputs = ca.Function("plant_outputs", [y, t_in, mu],
                              [torque, motor_speed, accel, fz, force])
        batches = []
        for n in BATCHES:
            y0 = ca.MX.sym("y0", Y.size)
            t_seq = ca.MX.sym("t_in", 1, n)
            mu_mx, brake_mx = ca.MX.sym("mu", 4), ca.MX.sym("brake", 4)
            batches.append(ca.Function(
                f"plant_steps_{n}", [y0, t_seq, mu_mx, brake_mx],
                [step.mapaccum(n)(y0, t_seq, ca.repmat(mu_mx, 1, n),
                                  ca.repmat(brake_mx, 1, n))]))
        _FUNCTIONS[key] = compile_functions([step, *batches, outputs], "plant",
                                            use_codegen=use_codegen, native=True)
    return _FUNCTIONS[key]


class Plant:
    """Ground-truth vehicle.

    Args:
        vehicle: the vehicle file's parameters (delay and tau from its powertrain).
        road: ground-truth friction per side along the road (its ``default_mu``, the friction
            outside its segments, must be known: a NaN is refused).
        dt: integration step [s].
        initial_speed_mps: V at t = 0 (wheels rolling freely at that speed).
        use_codegen: run the dynamics as generated C (cached), else in CasADi's VM.
    """

    def __init__(self, vehicle: VehicleParams, road: FrictionMap, dt: float = 5e-4,
                 initial_speed_mps: float = 0.0, use_codegen: bool = True) -> None:
        if math.isnan(road.default_mu):
            raise ConfigError("plant: the road's default_mu is NaN; the friction under the "
                              "wheels must be known everywhere (give the road a default_mu)")
        self.vehicle = vehicle
        self.road = road
        self.dt = dt
        self._r = vehicle.wheels.radius_m
        self._fn, self.origin = plant_functions(vehicle, dt, use_codegen)
        self._delay_steps = int(round(vehicle.powertrain.delay_s / dt))
        self._queue: collections.deque[float] = collections.deque(
            [0.0] * self._delay_steps, maxlen=self._delay_steps or None)
        self.steps = 0
        self.y = np.zeros(Y.size)
        self.y[Y.speed] = initial_speed_mps
        self.y[Y.omega] = initial_speed_mps / self._r
        self._torque_input = 0.0
        self._brake_pedal = 0.0
        self._brake_demand = np.zeros(4)  # what the pedal asks per wheel [N m] (set_brake)
        self._brake = np.zeros(4)  # what each wheel gets, after the ABS [N m]
        self.antilock = AntiLockBrakes(vehicle.brakes, dt)
        # (lo, hi, mu): mu under the wheels for S in [lo, hi); empty until the first lookup
        self._mu_cache: tuple[float, float, np.ndarray] = (math.inf, -math.inf, np.zeros(4))
        self._outputs: PlantOutputs | None = None  # of the current state, once asked for
        bounds = sorted({b for seg in road.segments for b in (seg.start_m, seg.end_m)})
        self._bounds = np.array(bounds, dtype=float)

    def _constant_range(self, position_m: float) -> tuple[float, float]:
        """The stretch of S around ``position_m`` where no wheel meets a map boundary."""
        wheelbase = self.vehicle.body.wheelbase_m
        lo, hi = -np.inf, np.inf
        for offset in (0.0, wheelbase):
            x = position_m - offset
            i = int(np.searchsorted(self._bounds, x, side="right"))
            if i > 0:
                lo = max(lo, self._bounds[i - 1] + offset)
            if i < self._bounds.size:
                hi = min(hi, self._bounds[i] + offset)
        return lo, hi

    def _wheel_mu(self, position_m: float) -> np.ndarray:
        cache = self._mu_cache
        if cache[0] <= position_m < cache[1]:
            return cache[2]
        front = self.road.sample(position_m)[:, 0]
        rear = self.road.sample(position_m - self.vehicle.body.wheelbase_m)[:, 0]
        mu = np.array([front[0], front[1], rear[0], rear[1]])
        lo, hi = self._constant_range(position_m)
        self._mu_cache = (lo, hi, mu)
        return mu

    # ------------------------------------------------------------------ stepping
    def set_brake(self, pedal: float) -> None:
        """Hold brake pedal ``pedal`` in [0, 1] from now on (the vehicle's brakes scale it)."""
        if pedal == self._brake_pedal:
            return
        if not 0.0 <= pedal <= 1.0:
            raise ValueError(f"plant: brake pedal {pedal!r} outside [0, 1]")
        self._brake_pedal = pedal
        self._brake_demand = self.vehicle.brakes.torques_nm(pedal)
        if not self.antilock.intervening:
            self._brake = self._brake_demand

    @property
    def _antilock_decides(self) -> bool:
        """The ABS judges every substep: while the pedal is down or it still intervenes."""
        return self.antilock.settings.enabled and (self._brake_pedal > 0.0
                                                   or self.antilock.intervening)

    @property
    def brake_torques_nm(self) -> np.ndarray:
        """The brake torque each wheel fl, fr, rl, rr gets now, after the ABS [N m]."""
        return self._brake.copy()

    def step(self, torque_command_nm: float) -> None:
        """Advance one step ``dt`` with the command sent now (it acts after the delay)."""
        if self._delay_steps:
            delayed = self._queue[0]
            self._queue.append(float(torque_command_nm))
        else:
            delayed = float(torque_command_nm)
        self._torque_input = delayed
        mu = self._wheel_mu(self.y[Y.position])
        if self._antilock_decides:
            self._brake = self.antilock.update(self._brake_demand, self.y[Y.omega],
                                               float(self.y[Y.speed]), self._r)
        self.y = np.asarray(self._fn["plant_substep"](self.y, delayed, mu, self._brake)).ravel()
        self.steps += 1
        self._outputs = None

    def advance(self, torque_command_nm: float, substeps: int) -> None:
        """``substeps`` calls of :meth:`step` with the same command, in one compiled call
        when no wheel can reach a friction boundary meanwhile and the ABS has nothing to
        judge (bit-identical results: the same substep code, accumulated)."""
        mu = self._wheel_mu(self.y[Y.position])
        reach = (abs(self.y[Y.speed]) + 20.0) * substeps * self.dt
        constant_mu = self._mu_cache[0] <= self.y[Y.position] \
            and self.y[Y.position] + reach < self._mu_cache[1]
        if substeps not in BATCHES or not constant_mu or self._antilock_decides:
            for _ in range(substeps):
                self.step(torque_command_nm)
            return
        command = float(torque_command_nm)
        # what step() would take from the delay queue, substep by substep: its oldest
        # entries, then the command once the queue has passed it on
        held = list(itertools.islice(self._queue, substeps)) if self._delay_steps else []
        self._queue.extend([command] * (substeps if self._delay_steps else 0))
        inputs = np.array(held + [command] * (substeps - len(held)))
        states = np.asarray(self._fn[f"plant_steps_{substeps}"](self.y, inputs, mu, self._brake))
        self.y = states[:, -1].copy()
        self._torque_input = float(inputs[substeps - 1])
        self.steps += substeps
        self._outputs = None

    @property
    def time_s(self) -> float:
        """Simulated time [s]: step count times dt (free of accumulated rounding), to the
        nanosecond, the resolution of a ROS stamp, so that a sample carried by a message
        has the very time it has in process."""
        return round(self.steps * self.dt * 1e9) / 1e9

    def outputs(self) -> PlantOutputs:
        """Ground-truth quantities at the current state (computed once per state: the
        sensors and the trace both ask)."""
        if self._outputs is None:
            mu = self._wheel_mu(self.y[Y.position])
            torque, motor_speed, accel, fz, force = self._fn["plant_outputs"](
                self.y, self._torque_input, mu)
            self._outputs = PlantOutputs(
                motor_torque_nm=_scalar(torque), motor_speed_radps=_scalar(motor_speed),
                accel_mps2=_scalar(accel), fz_n=np.asarray(fz).ravel(),
                force_n=np.asarray(force).ravel(), mu=mu)
        return self._outputs

    @property
    def speed_mps(self) -> float:
        """V [m/s]."""
        return float(self.y[Y.speed])

    @property
    def position_m(self) -> float:
        """S of the front axle [m]."""
        return float(self.y[Y.position])

    @property
    def omega(self) -> np.ndarray:
        """Wheel speeds fl, fr, rl, rr [rad/s]."""
        return self.y[Y.omega].copy()

    @property
    def radius_m(self) -> float:
        """Rolling radius [m]."""
        return self._r


def _scalar(value: Any) -> float:
    """A 1x1 result (DM from the virtual machine, array from the compiled code) as a float."""
    return float(np.asarray(value).reshape(-1)[0])


def true_slip_ratio(omega: np.ndarray, speed_mps: float, radius_m: float) -> np.ndarray:
    """The plant's slip ratio, s / max(|omega R|, |V|), without regularisation.

    Driving (omega R > V) this is the paper's (9), s / (omega R); braking it is s / V, so a
    locked wheel reads -1 instead of running off to minus infinity as (9) does. Defined as
    0 where wheel and car both barely move (under 1 mm/s).
    """
    wr = np.asarray(omega) * radius_m
    scale = np.maximum(np.abs(wr), abs(speed_mps))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(scale > 1e-3, (wr - speed_mps) / scale, 0.0)



