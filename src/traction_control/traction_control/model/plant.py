"""The plant: a longitudinal vehicle closer to a real car than the internal model.

What it has that the controller's model (eq. 1-18) leaves out:

* longitudinal body with aerodynamic drag and rolling resistance;
* load transfer between the axles under acceleration (m a h / L, lagged by the
  suspension's pitch), so the front loads fall as the car accelerates;
* four wheels: the front pair driven through an open differential, whose equal
  torque split comes with the motor rotor's inertia coupling both wheels (a 2x2
  inertia matrix), the rear pair free; the speed of the undriven rear wheels is what
  a real car measures V with;
* a full Pacejka 2002 longitudinal Magic Formula per wheel with load dependency, and
  the tyre's transient response: a first-order relaxation length model with carcass
  damping, which also makes the tyre well behaved at standstill;
* powertrain with driveline efficiency, a first-order lag tau, a pure time delay and
  the motor's torque-speed envelope (constant torque, then constant power).

Per-wheel friction comes from the ground-truth road (front wheels at S, rear wheels
at S - wheelbase). Integration: classical RK4 at a fixed step (0.5 ms by default),
well inside the stability limit of the fastest tyre-wheel mode (about 40 Hz).
"""

from __future__ import annotations

import collections
import dataclasses


import numpy as np

from traction_control.friction.map import FrictionMap
from traction_control.model.tire import full_mf_force, relaxation_length, slip_stiffness
from traction_control.params import VehicleParams

WHEELS = ("fl", "fr", "rl", "rr")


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


class Plant:
    """Ground-truth vehicle.

    Args:
        vehicle: the vehicle file's parameters (delay and tau from its powertrain).
        road: ground-truth friction per side along the road.
        dt: integration step [s].
        initial_speed_mps: V at t = 0 (wheels rolling freely at that speed).
    """

    def __init__(self, vehicle: VehicleParams, road: FrictionMap, dt: float = 5e-4,
                 initial_speed_mps: float = 0.0) -> None:
        self.vehicle = vehicle
        self.road = road
        self.dt = dt
        b, w, pt = vehicle.body, vehicle.wheels, vehicle.powertrain
        self._r = w.radius_m
        g2 = pt.gear_ratio**2
        jm = pt.motor_inertia_kgm2
        # Front pair through the open differential: motor speed = G (w_L + w_R) / 2.
        mass_matrix = np.array([[w.front_inertia_kgm2 + jm * g2 / 4.0, jm * g2 / 4.0],
                                [jm * g2 / 4.0, w.front_inertia_kgm2 + jm * g2 / 4.0]])
        self._front_inv = np.linalg.inv(mass_matrix)
        self._rear_inertia = w.rear_inertia_kgm2
        self._static_fz = np.array([0.5 * b.mass_kg * b.gravity_mps2 * b.front_weight_fraction] * 2
                                   + [0.5 * b.mass_kg * b.gravity_mps2 * (1 - b.front_weight_fraction)] * 2)
        self._transfer = b.mass_kg * b.cog_height_m / b.wheelbase_m / 2.0
        self._sign_transfer = np.array([-1.0, -1.0, 1.0, 1.0])
        self._delay_steps = int(round(pt.delay_s / dt))
        self._queue: collections.deque[float] = collections.deque(
            [0.0] * self._delay_steps, maxlen=self._delay_steps or None)
        self.steps = 0
        self.y = np.zeros(Y.size)
        self.y[Y.speed] = initial_speed_mps
        self.y[Y.omega] = initial_speed_mps / self._r
        self._torque_input = 0.0

    # ------------------------------------------------------------------ dynamics
    def _wheel_mu(self, position_m: float) -> np.ndarray:
        front = self.road.sample(position_m)[:, 0]
        rear = self.road.sample(position_m - self.vehicle.body.wheelbase_m)[:, 0]
        mu = np.array([front[0], front[1], rear[0], rear[1]])
        return np.where(np.isnan(mu), 1.0, mu)

    def _loads(self, accel_lag: float) -> np.ndarray:
        return np.maximum(self._static_fz + self._sign_transfer * self._transfer * accel_lag, 50.0)

    def _derivative(self, y: np.ndarray, torque_in: float, mu: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        veh = self.vehicle
        b, pt, tire = veh.body, veh.powertrain, veh.tire
        v = y[Y.speed]
        omega = y[Y.omega]
        kappa = y[Y.kappa]
        fz = self._loads(y[Y.accel_lag])
        slip_speed = omega * self._r - v
        # relaxation length model: sigma_k dk/dt + |V| k = V_sx
        sigma_k = relaxation_length(fz, tire)
        deflection_rate = slip_speed - abs(v) * kappa
        d_kappa = deflection_rate / sigma_k
        kappa_eff = kappa + tire.carcass_damping_nspm * deflection_rate / slip_stiffness(fz, tire)
        force = full_mf_force(kappa_eff, fz, mu, tire)
        motor_speed = pt.gear_ratio * 0.5 * (omega[0] + omega[1])
        envelope = pt.envelope_nm(motor_speed)
        torque = min(y[Y.torque], envelope)
        t_wheel = pt.efficiency * pt.gear_ratio * torque / 2.0
        rolling = b.rolling_resistance * fz * self._r * np.tanh(omega * self._r / 0.05)
        net = -force * self._r - rolling
        d_omega = np.empty(4)
        d_omega[:2] = self._front_inv @ (net[:2] + t_wheel)
        d_omega[2:] = net[2:] / self._rear_inertia
        drag = 0.5 * b.air_density_kgpm3 * b.drag_area_m2 * v * abs(v)
        accel = (force.sum() - drag) / b.mass_kg
        d_torque = (min(max(torque_in, 0.0), envelope) - y[Y.torque]) / pt.time_constant_s
        dy = np.empty(Y.size)
        dy[Y.speed] = accel
        dy[Y.position] = v
        dy[Y.omega] = d_omega
        dy[Y.kappa] = d_kappa
        dy[Y.torque] = d_torque
        dy[Y.accel_lag] = (accel - y[Y.accel_lag]) / b.pitch_time_constant_s
        return dy, force, accel

    # ------------------------------------------------------------------ stepping
    def step(self, torque_command_nm: float) -> None:
        """Advance one step ``dt`` with the command sent now (it acts after the delay)."""
        if self._delay_steps:
            delayed = self._queue[0]
            self._queue.append(float(torque_command_nm))
        else:
            delayed = float(torque_command_nm)
        self._torque_input = delayed
        mu = self._wheel_mu(self.y[Y.position])
        h = self.dt
        y = self.y
        k1 = self._derivative(y, delayed, mu)[0]
        k2 = self._derivative(y + 0.5 * h * k1, delayed, mu)[0]
        k3 = self._derivative(y + 0.5 * h * k2, delayed, mu)[0]
        k4 = self._derivative(y + h * k3, delayed, mu)[0]
        self.y = y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        self.steps += 1

    @property
    def time_s(self) -> float:
        """Simulated time [s] (step count times dt, free of accumulated rounding)."""
        return self.steps * self.dt

    def outputs(self) -> PlantOutputs:
        """Ground-truth quantities at the current state."""
        mu = self._wheel_mu(self.y[Y.position])
        _, force, accel = self._derivative(self.y, self._torque_input, mu)
        pt = self.vehicle.powertrain
        motor_speed = pt.gear_ratio * 0.5 * (self.y[Y.omega][0] + self.y[Y.omega][1])
        torque = min(self.y[Y.torque], pt.envelope_nm(motor_speed))
        return PlantOutputs(motor_torque_nm=float(torque), motor_speed_radps=float(motor_speed),
                            accel_mps2=float(accel), fz_n=self._loads(self.y[Y.accel_lag]),
                            force_n=force, mu=mu)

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


def true_slip_ratio(omega: np.ndarray, speed_mps: float, radius_m: float) -> np.ndarray:
    """The paper's slip ratio (9), s / (omega R), of the plant (no regularisation).

    Defined as 0 where the wheel barely turns (omega R < 1 mm/s).
    """
    wr = np.asarray(omega) * radius_m
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(np.abs(wr) > 1e-3, (wr - speed_mps) / wr, 0.0)



