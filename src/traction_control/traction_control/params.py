"""Typed, range-checked parameter sets loaded from the YAML files in ``config/``.

Each dataclass field carries its admissible range; :func:`from_mapping` refuses a
missing, unknown, non-numeric, non-finite or out-of-range value with a
:class:`~traction_control.errors.ConfigError` that names the field and the range.
Key names end in their SI unit (``mass_kg``), as in the files.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path
from typing import Any, Mapping, TypeVar

import numpy as np
import yaml

from traction_control.errors import ConfigError
from traction_control.paths import config_file

T = TypeVar("T")


def bounded(lo: float, hi: float, doc: str = "", default: Any = dataclasses.MISSING) -> Any:
    """A dataclass field whose value must lie in ``[lo, hi]`` (optional in the file when it
    has a ``default``)."""
    return dataclasses.field(default=default, metadata={"range": (lo, hi), "doc": doc})


def from_mapping(cls: type[T], data: Any, where: str) -> T:
    """Build the dataclass ``cls`` from a mapping, checking every field.

    Args:
        cls: a dataclass whose fields are floats/ints with ``range`` metadata,
            strings, or nested dataclasses.
        data: the parsed YAML mapping.
        where: prefix for error messages, e.g. ``"vehicle.yaml: body"``.

    Raises:
        ConfigError: naming the field and the expected range or type.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a mapping, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; expected {sorted(fields)}")
    values: dict[str, Any] = {}
    for name, f in fields.items():
        key = _join(where, name)
        if name not in data:
            if f.default is not dataclasses.MISSING:
                continue
            if f.default_factory is not dataclasses.MISSING:
                continue
            raise ConfigError(f"{key}: missing")
        values[name] = _check_value(f, data[name], key)
    return cls(**values)


def _join(where: str, name: str) -> str:
    """``vehicle.yaml`` + ``body`` -> ``vehicle.yaml: body``; deeper levels join with dots."""
    return f"{where}.{name}" if ": " in where else f"{where}: {name}"


def _check_value(f: dataclasses.Field[Any], value: Any, where: str) -> Any:
    ftype = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
    if dataclasses.is_dataclass(_resolve(ftype)):
        return from_mapping(_resolve(ftype), value, where)
    if "range" in f.metadata:
        lo, hi = f.metadata["range"]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}={value!r}: expected a number in [{lo}, {hi}]")
        if not math.isfinite(value) or not lo <= value <= hi:
            raise ConfigError(f"{where}={value!r} outside [{lo}, {hi}]")
        return int(value) if ftype == "int" else float(value)
    if ftype == "str" and not isinstance(value, str):
        raise ConfigError(f"{where}={value!r}: expected a string")
    if ftype == "bool" and not isinstance(value, bool):
        raise ConfigError(f"{where}={value!r}: expected true or false")
    return value


_REGISTRY: dict[str, type] = {}


def _resolve(name: str) -> Any:
    return _REGISTRY.get(name)


def register(cls: type[T]) -> type[T]:
    """Make a dataclass usable as a nested field type by name."""
    _REGISTRY[cls.__name__] = cls
    return cls


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads YAML 1.2 floats such as ``1e4`` and ``5.5e-3``.

    PyYAML follows YAML 1.1, where ``1.0e4`` (no sign in the exponent) is a string.
    """


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                  |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                  |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                  |[-+]?\.(?:inf|Inf|INF)
                  |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def parse_yaml(text: str) -> Any:
    """Parse YAML text with the project's loader."""
    return yaml.load(text, Loader=_Loader)  # noqa: S506 - SafeLoader subclass


def load_yaml(path: Path | str) -> Any:
    """Parse a YAML file; a missing or malformed file is a ConfigError naming it."""
    try:
        with open(path, encoding="utf-8") as stream:
            return parse_yaml(stream.read())
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None


# --------------------------------------------------------------------------- vehicle


@register
@dataclasses.dataclass(frozen=True)
class Body:
    """Longitudinal body of the vehicle."""

    mass_kg: float = bounded(100.0, 5000.0, "vehicle mass with driver [kg]")
    wheelbase_m: float = bounded(1.0, 5.0, "wheelbase [m]")
    cog_height_m: float = bounded(0.1, 2.0, "centre-of-gravity height [m]")
    front_weight_fraction: float = bounded(0.2, 0.8, "static front axle load / weight [-]")
    drag_area_m2: float = bounded(0.0, 5.0, "drag coefficient x frontal area [m^2]")
    air_density_kgpm3: float = bounded(0.5, 1.5, "air density [kg/m^3]")
    rolling_resistance: float = bounded(0.0, 0.05, "rolling resistance coefficient [-]")
    pitch_time_constant_s: float = bounded(0.001, 1.0, "lag of load transfer [s]")
    gravity_mps2: float = bounded(9.7, 9.9, "gravitational acceleration [m/s^2]")


@register
@dataclasses.dataclass(frozen=True)
class Wheels:
    """Wheels and tyres' rolling radius and inertias."""

    radius_m: float = bounded(0.1, 0.6, "tyre rolling radius R_F [m]")
    front_inertia_kgm2: float = bounded(0.1, 10.0, "front wheel + hub + half-shaft [kg m^2]")
    rear_inertia_kgm2: float = bounded(0.1, 10.0, "rear wheel + hub [kg m^2]")


@register
@dataclasses.dataclass(frozen=True)
class Powertrain:
    """Central front motor, single-speed reduction, open differential."""

    time_constant_s: float = bounded(0.001, 1.0, "first-order torque lag tau, eq. (4) [s]")
    delay_s: float = bounded(0.0, 0.5, "pure time delay of the torque response [s]")
    gear_ratio: float = bounded(1.0, 20.0, "motor speed / differential carrier speed G_r,F [-]")
    efficiency: float = bounded(0.5, 1.0, "gear + differential efficiency [-]")
    motor_inertia_kgm2: float = bounded(0.0, 1.0, "rotor inertia on the motor shaft [kg m^2]")
    motor_max_torque_nm: float = bounded(1.0, 2000.0, "peak motor torque [N m]")
    motor_max_power_w: float = bounded(1e3, 1e6, "peak motor power [W]")
    motor_max_speed_radps: float = bounded(10.0, 3000.0, "motor speed where torque ends [rad/s]")

    def envelope_nm(self, motor_speed_radps: Any, ops: Any = None) -> Any:
        """Peak motor torque available at ``motor_speed_radps`` [N m].

        Constant torque up to the base speed P_max/T_max, constant power above,
        zero at and beyond the maximum speed.

        Args:
            ops: :mod:`traction_control.model.mathops` namespace for arrays or CasADi
                symbols; plain floats by default.
        """
        if ops is None:
            from traction_control.model.mathops import SCALAR as ops
        speed = ops.fabs(motor_speed_radps)
        constant_power = self.motor_max_power_w / ops.max(speed, 1e-9)
        torque = ops.if_else(speed * self.motor_max_torque_nm <= self.motor_max_power_w,
                             self.motor_max_torque_nm, constant_power)
        return ops.if_else(speed >= self.motor_max_speed_radps, 0.0, torque)


@register
@dataclasses.dataclass(frozen=True)
class AntiLock:
    """The car's anti-lock brakes (ABS, :mod:`traction_control.model.antilock`): each wheel's
    brake torque taken off, held or given back by its slip ratio (assumed values)."""

    enabled: bool
    dump_slip: float = bounded(-0.9, -0.01, "below this slip ratio a wheel's torque is taken "
                               "off (dump) [-]")
    apply_slip: float = bounded(-0.9, 0.0, "above this slip ratio it is given back, up to "
                                "the pedal's demand (apply); between the two held [-]")
    dump_rate_per_s: float = bounded(0.1, 1000.0, "torque taken off per second while dumping, "
                                     "as a fraction of the wheel's full-pedal torque [1/s]")
    apply_rate_per_s: float = bounded(0.1, 1000.0, "torque given back per second while "
                                      "applying, as the same fraction [1/s]")
    hold_s: float = bounded(0.0, 1.0, "a hold longer than this turns into a slow re-apply [s]")
    reapply_rate_per_s: float = bounded(0.0, 1000.0, "torque given back per second in that "
                                        "re-apply, as the same fraction [1/s]")
    min_speed_mps: float = bounded(0.5, 50.0, "below this speed (either way) the ABS is off "
                                   "and the pedal acts directly [m/s]")

    def __post_init__(self) -> None:
        if not self.dump_slip < self.apply_slip:
            raise ConfigError(f"antilock: dump_slip={self.dump_slip!r} must be below "
                              f"apply_slip={self.apply_slip!r}")


@register
@dataclasses.dataclass(frozen=True)
class Brakes:
    """Friction brakes at full pedal; the torque follows the pedal linearly, modulated per
    wheel by the ABS (``antilock``) when a wheel starts to lock."""

    antilock: AntiLock
    front_max_torque_nm: float = bounded(0.0, 10000.0, "per front wheel at full pedal [N m]")
    rear_max_torque_nm: float = bounded(0.0, 10000.0, "per rear wheel at full pedal [N m]")

    def torques_nm(self, pedal: float) -> np.ndarray:
        """Brake torque per wheel fl, fr, rl, rr at brake pedal ``pedal`` in [0, 1] [N m]."""
        front, rear = pedal * self.front_max_torque_nm, pedal * self.rear_max_torque_nm
        return np.array([front, front, rear, rear])


@register
@dataclasses.dataclass(frozen=True)
class Tire:
    """Pacejka 2002 pure longitudinal Magic Formula coefficients plus transient behaviour."""

    nominal_load_n: float = bounded(500.0, 20000.0, "F_z0 [N]")
    pCx1: float = bounded(1.0, 2.5, "shape factor C [-]")
    pDx1: float = bounded(0.3, 2.0, "peak friction at nominal load [-]")
    pDx2: float = bounded(-1.0, 1.0, "peak friction load sensitivity [-]")
    pEx1: float = bounded(-5.0, 1.0, "curvature [-]")
    pEx2: float = bounded(-5.0, 5.0, "curvature load sensitivity [-]")
    pEx3: float = bounded(-5.0, 5.0, "curvature load sensitivity, quadratic [-]")
    pEx4: float = bounded(-1.0, 1.0, "curvature asymmetry traction/braking [-]")
    pKx1: float = bounded(1.0, 100.0, "slip stiffness / F_z at nominal load [-]")
    pKx2: float = bounded(-50.0, 50.0, "slip stiffness load sensitivity [-]")
    pKx3: float = bounded(-5.0, 5.0, "slip stiffness exponential load sensitivity [-]")
    carcass_stiffness_npm: float = bounded(1e4, 1e7, "longitudinal carcass stiffness [N/m]")
    carcass_damping_nspm: float = bounded(0.0, 1e5, "longitudinal carcass damping [N s/m]")


@register
@dataclasses.dataclass(frozen=True)
class VehicleParams:
    """Everything physical about the vehicle: the single source for plant and model."""

    body: Body
    wheels: Wheels
    powertrain: Powertrain
    brakes: Brakes
    tire: Tire

    @property
    def static_front_wheel_load_n(self) -> float:
        """Static vertical load on one front wheel [N]."""
        b = self.body
        return 0.5 * b.mass_kg * b.gravity_mps2 * b.front_weight_fraction

    def front_wheel_load_n(self, accel_mps2: float) -> float:
        """Vertical load on one front wheel at longitudinal acceleration ``accel_mps2`` [N].

        Steady-state longitudinal load transfer ``m a h / L`` leaves the front
        axle when accelerating (a > 0).
        """
        b = self.body
        transfer = b.mass_kg * accel_mps2 * b.cog_height_m / b.wheelbase_m
        return self.static_front_wheel_load_n - 0.5 * transfer

    def with_powertrain(self, **changes: float) -> "VehicleParams":
        """A copy with powertrain fields replaced (e.g. ``time_constant_s``, ``delay_s``)."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(Powertrain)}
        if unknown:
            raise ConfigError(f"powertrain: unknown key(s) {sorted(unknown)}")
        merged = dataclasses.asdict(self.powertrain) | changes
        pt = from_mapping(Powertrain, merged, "powertrain override")
        return dataclasses.replace(self, powertrain=pt)


def load_vehicle(path: Path | None = None) -> VehicleParams:
    """Load ``config/vehicle.yaml`` (or ``path``) into :class:`VehicleParams`."""
    path = path or config_file("vehicle.yaml")
    return from_mapping(VehicleParams, load_yaml(path), path.name)
