"""Node parameters declared from a table, with descriptors, ranges and choices.

Numbers get a ``floating_point_range`` / ``integer_range`` in their descriptor, so rclpy itself
refuses an out-of-range value; strings with a fixed set of values are checked by a set-parameters
callback registered before the declaration, so a bad value from the parameter file or the
command line is refused as well. A refused value at start-up raises :class:`NodeParameterError`
naming the parameter (the node then exits with that message); a refused live change is
answered with ``successful=False`` and the same message, and the node keeps running.

Values live in :class:`ParameterTable`: ``table["command_timeout_s"]`` is always the current,
validated value.

On the command line, a parameter that the file sets in a node's own section is overridden with
the node's name in front (``-p plant_simulator:command_timeout_s:=0.1``): ROS 2 gives a node's
own section precedence over plain ``-p name:=value``, which applies to every node (``/**``).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Iterable, Iterator, Mapping, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)
from rclpy.node import Node
from rclpy.parameter import Parameter

from traction_control.control.settings import CONFIGURATIONS, PRESETS, SOLVERS
from traction_control.errors import ConfigError

Value = bool | int | float | str


class NodeParameterError(ConfigError):
    """A node parameter has a value outside its range, of the wrong type, or not a choice."""


@dataclasses.dataclass(frozen=True)
class ParamSpec:
    """One parameter of a node.

    Attributes:
        name: parameter name (units at the end, ``_s``, ``_mps``, as in config/).
        default: default value; its Python type is the parameter's type.
        description: what it does, with its unit.
        limits: closed range ``(lo, hi)`` for numbers.
        choices: the admissible strings.
        live: True when it may change while the node runs (otherwise read-only).
    """

    name: str
    default: Value
    description: str
    limits: tuple[float, float] | None = None
    choices: tuple[str, ...] | None = None
    live: bool = False

    def descriptor(self) -> ParameterDescriptor:
        """The rcl descriptor: description, range, read-only flag, constraints text."""
        d = ParameterDescriptor(description=self.description, read_only=not self.live)
        if self.limits is not None and isinstance(self.default, float):
            d.floating_point_range = [FloatingPointRange(
                from_value=float(self.limits[0]), to_value=float(self.limits[1]), step=0.0)]
        elif self.limits is not None and isinstance(self.default, int) \
                and not isinstance(self.default, bool):
            d.integer_range = [IntegerRange(from_value=int(self.limits[0]),
                                            to_value=int(self.limits[1]), step=1)]
        if self.choices is not None:
            d.additional_constraints = "one of: " + ", ".join(repr(c) for c in self.choices)
        return d

    def problem(self, value: Any) -> str:
        """Why ``value`` is not admissible ('' when it is)."""
        if isinstance(self.default, float) and not isinstance(value, float):
            return f"{self.name}={value!r}: expected a floating-point number"
        if isinstance(self.default, bool) != isinstance(value, bool) \
                or type(self.default) is not type(value):
            return f"{self.name}={value!r}: expected a {type(self.default).__name__}"
        if self.limits is not None and isinstance(value, (int, float)) \
                and not self.limits[0] <= value <= self.limits[1]:
            return f"{self.name}={value!r} outside [{self.limits[0]}, {self.limits[1]}]"
        if self.choices is not None and value not in self.choices:
            return f"{self.name}={value!r}: expected one of {list(self.choices)}"
        return ""


# Parameters every node of the stack shares (the /** section of config/traction_control.yaml).
SCENARIO = ParamSpec("scenario", "step-mu", "scenario name in config/scenarios or a YAML path; "
                     "'' = none (vehicle.yaml as is, start at rest, map from map_file)")
PRESET = ParamSpec("preset", "", "Table 1 preset of controller.yaml; '' = the file's choice",
                   choices=("",) + PRESETS)
SOLVER = ParamSpec("solver", "", "rti or ipopt; '' = controller.yaml's choice",
                   choices=("",) + SOLVERS)
CONFIGURATION = ParamSpec("configuration", "preview", "controller configuration (benchmark set)",
                          choices=CONFIGURATIONS)
LOCKSTEP = ParamSpec("lockstep", False, "true: inputs are joined by exact stamp and the plant "
                     "waits for each command (deterministic); false: latest inputs, wall-clock "
                     "rates")
DIAGNOSTICS_PERIOD = ParamSpec("diagnostics_period_s", 0.5,
                               "period of the /diagnostics status, wall clock [s]",
                               limits=(0.05, 10.0))
INPUT_TIMEOUT = ParamSpec("input_timeout_s", 0.05, "an input older than this is stale [s] "
                          "(node clock: sim time under use_sim_time)", limits=(0.001, 10.0),
                          live=True)
SCHED_FIFO_PRIORITY = ParamSpec(
    "sched_fifo_priority", 0, "0: the system's scheduling; 1-99: every thread of the node's "
    "process runs under SCHED_FIFO at this priority (Linux; needs root, CAP_SYS_NICE or an "
    "rtprio limit; a refusal is reported on /diagnostics as 'scheduling' and the node runs "
    "on); ros2_control's controller manager uses 50", limits=(0, 99))
TIMELINE_DIR = ParamSpec(
    "timeline_dir", "", "'' (the default): off; a directory: the node notes the start, end "
    "and thread CPU time of every callback and publish and writes them to "
    "<dir>/<node name>.csv at shutdown (traction timeline reads them)")
ROAD_FILE = ParamSpec(
    "road_file", "", "'' (the default): the road lies where the scenario's geometry: or "
    "config/road.yaml says; a path: a road file of road.yaml's form (a straight road's anchor "
    "and heading, or points:, e.g. from traction road), for the plant's GNSS receiver and the "
    "estimator's map matching")
COMMON = (SCENARIO, PRESET, SOLVER, CONFIGURATION, LOCKSTEP, DIAGNOSTICS_PERIOD,
          SCHED_FIFO_PRIORITY, TIMELINE_DIR, ROAD_FILE)


class ParameterTable(Mapping[str, Value]):
    """Declares a node's parameters from ``specs`` and holds their current values.

    Args:
        node: the node to declare them on.
        specs: the table.

    Raises:
        NodeParameterError: a value from the parameter file or command line is refused,
            naming the node, the parameter and what was expected.
    """

    def __init__(self, node: Node, specs: Iterable[ParamSpec]) -> None:
        self._specs = {s.name: s for s in specs}
        self._values: dict[str, Value] = {}
        node.add_on_set_parameters_callback(self._on_set)
        try:
            declared = node.declare_parameters(
                "", [(s.name, s.default, s.descriptor()) for s in self._specs.values()])
        except (InvalidParameterTypeException, InvalidParameterValueException,
                ParameterException) as exc:
            raise NodeParameterError(f"parameter refused: {_reason(exc)}") from None
        for parameter in declared:
            self._values[parameter.name] = parameter.value

    def _on_set(self, parameters: Sequence[Parameter]) -> SetParametersResult:
        problems = []
        for p in parameters:
            spec = self._specs.get(p.name)
            if spec is None:
                continue  # use_sim_time and other parameters rclpy owns
            problem = spec.problem(p.value)
            if problem:
                problems.append(problem)
        if problems:
            return SetParametersResult(successful=False, reason="; ".join(problems))
        for p in parameters:
            if p.name in self._specs:
                self._values[p.name] = p.value
        return SetParametersResult(successful=True)

    def __getitem__(self, name: str) -> Any:
        """The current value of parameter ``name``, of its spec's type (:data:`Value`)."""
        return self._values[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)


def _reason(exc: Exception) -> str:
    """The refusal's text, naming the parameter (rclpy puts the callback's reason in it)."""
    text = str(exc)
    return text if text else type(exc).__name__


def describe(specs: Iterable[ParamSpec]) -> str:
    """A help text listing every parameter with default, range or choices."""
    lines = []
    for s in specs:
        bounds = f" [{s.limits[0]}, {s.limits[1]}]" if s.limits else ""
        choices = f" one of {list(s.choices)}" if s.choices else ""
        live = " (live)" if s.live else ""
        lines.append(f"  {s.name} = {s.default!r}{bounds}{choices}{live}\n      {s.description}")
    return "\n".join(lines)
