"""One run of the node graph: every node its own process, on an isolated DDS domain.

    with GraphSession(GraphSpec("preview"), out_dir) as session:
        session.wait_ready()       # nodes up, every endpoint matched
        session.start()            # /plant_simulator/start
        session.wait_finished()    # the plant wrote trace.csv and run.json
    run = session.result()         # RunResult + the plant's run summary

Isolation: a random ``ROS_DOMAIN_ID`` per session and ``ROS_AUTOMATIC_DISCOVERY_RANGE=
LOCALHOST``, so runs on one machine (parallel tests, a user's own ROS graph) do not see each
other; a Fast DDS profile (:mod:`.dds`) makes discovery quicker. The orchestrator's own
process takes the same settings (it joins the domain to read /diagnostics). Leaving the
``with`` block, normally or by an exception or Ctrl-C, stops every node.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path
from typing import Any, Callable, Mapping

import yaml

from traction_control.analysis.trace import Trace
from traction_control.estimation.speed import gnss_counters_from_report
from traction_control.graph import bag_recording
from traction_control.graph.dds import PROFILE_VARIABLES, write_profile
from traction_control.graph.domains import DomainLease
from traction_control.graph.monitor import GraphMonitor
from traction_control.graph.processes import GraphError, ProcessGroup, node_command
from traction_control.graph.topology import STACK_EXECUTABLE, STACK_NODES, V2X_BRIDGE, run_nodes
from traction_control.nodes import topics
from traction_control.nodes.context import load_context
from traction_control.nodes.params import COMMON
from traction_control.paths import config_file
from traction_control.sim.loop import RunResult
from traction_control.sim.scenario import load_scenario
from traction_control.sim.stack import predicts_over_delay

TIMING_MODES = ("lockstep", "realtime")
PARAMS_FILE = "traction_control.yaml"


@dataclasses.dataclass(frozen=True)
class GraphSpec:
    """What to run through the graph.

    Attributes:
        configuration: passive, nmpc, preview or preview-nocomp.
        mode: lockstep or realtime.
        scenario: scenario name or path.
        preset: Table 1 preset (None: controller.yaml's).
        solver: rti or ipopt (None: controller.yaml's).
        overrides: per node name, parameters overriding config/traction_control.yaml.
        v2x: the v2x_bridge runs too (its parameters in ``overrides``); the plant starts
            once the map server holds a V2X map and hears the link.
        ready_timeout_s: wall time allowed for start-up (a cold solver cache compiles C) [s].
        stall_timeout_s: wall time without progress before the run is declared stalled [s].
        record: also run the recorder: a bag of every topic in ``out_dir/bag``.
        composed: run the four stack nodes as one ``traction_stack`` process (the plant,
            the bridge and the recorder stay separate).
        sched_fifo_priority: every node's ``sched_fifo_priority`` (0: the system's
            scheduling; 1-99: each node process's threads under SCHED_FIFO, see
            :mod:`traction_control.sched_fifo`).
        timeline: every node times its callbacks and publishes into ``out_dir/timeline``
            (parameter ``timeline_dir``, :mod:`traction_control.nodes.timeline`).
    """

    configuration: str
    mode: str = "lockstep"
    scenario: str = "step-mu"
    preset: str | None = None
    solver: str | None = None
    overrides: Mapping[str, Mapping[str, Any]] = dataclasses.field(default_factory=dict)
    v2x: bool = False
    ready_timeout_s: float = 600.0
    stall_timeout_s: float = 60.0
    record: bool = False
    composed: bool = False
    sched_fifo_priority: int = 0
    timeline: bool = False

    def __post_init__(self) -> None:
        if self.mode not in TIMING_MODES:
            raise GraphError(f"timing mode {self.mode!r}: expected one of {TIMING_MODES}")


def with_cpu_wakeup_latency(spec: GraphSpec, max_us: int | None) -> GraphSpec:
    """``spec`` with nmpc_controller holding a ``max_us`` CPU wake-up latency limit
    (``cpu_wakeup_latency_us``; None: ``spec`` as it is)."""
    if max_us is None:
        return spec
    controller = {**spec.overrides.get("nmpc_controller", {}), "cpu_wakeup_latency_us": max_us}
    return dataclasses.replace(spec, overrides={**spec.overrides, "nmpc_controller": controller})


def isolated_environment(domain_id: int, dds_profile: Path | None = None) -> dict[str, str]:
    """The environment of the run's processes: own domain, loopback discovery only.

    Args:
        dds_profile: Fast DDS XML profile (see :mod:`.dds`); a profile the user set already
            in the environment is kept.
    """
    env = dict(os.environ)
    if dds_profile is not None and not any(env.get(v) for v in PROFILE_VARIABLES):
        env.update({v: str(dds_profile) for v in PROFILE_VARIABLES})
    env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated in Jazzy; replaced by the range below
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_STATIC_PEERS="", RMW_IMPLEMENTATION=env.get("RMW_IMPLEMENTATION",
                                                               "rmw_fastrtps_cpp"),
               PYTHONUNBUFFERED="1")
    return env


def run_parameters(spec: GraphSpec, out_dir: Path) -> dict[str, Any]:
    """The run's parameter file (it overrides config/traction_control.yaml)."""
    lockstep = spec.mode == "lockstep"
    shared = {"scenario": spec.scenario, "preset": spec.preset or "",
              "solver": spec.solver or "", "configuration": spec.configuration,
              "lockstep": lockstep, "use_sim_time": lockstep, "diagnostics_period_s": 0.25,
              "sched_fifo_priority": spec.sched_fifo_priority,
              "timeline_dir": str((out_dir / "timeline").resolve()) if spec.timeline else ""}
    plant = {"use_sim_time": False, "autostart": False, "output_dir": str(out_dir.resolve())}
    data: dict[str, Any] = {"/**": {"ros__parameters": shared},
                            "plant_simulator": {"ros__parameters": plant}}
    for node, values in spec.overrides.items():
        data.setdefault(node, {"ros__parameters": {}})["ros__parameters"].update(values)
    return data


def predictor_delay(data: Mapping[str, Any]) -> bool:
    """Whether the run's state_predictor integrates over a delay (and so subscribes the
    preview, :data:`~traction_control.graph.topology.DELAY_SUBSCRIPTIONS`), from the run's
    parameter file ``data`` (:func:`run_parameters`) as the node loads it: the declared
    defaults, the shared section, the node's own."""
    params = {**{spec.name: spec.default for spec in COMMON},
              **data["/**"]["ros__parameters"],
              **data.get("state_predictor", {}).get("ros__parameters", {})}
    context = load_context(params)
    return predicts_over_delay(context.configuration, context.vehicle, context.controller)


JOIN_VARIABLES = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY",
                  *PROFILE_VARIABLES)


def join_environment(env: Mapping[str, str]) -> dict[str, str | None]:
    """Give this process ``env``'s discovery settings (for an rclpy context of its own on the
    run's domain); returns the values they replaced, for :func:`restore_environment`."""
    saved = {k: os.environ.get(k) for k in JOIN_VARIABLES}
    for key in JOIN_VARIABLES:
        if key in env:
            os.environ[key] = env[key]
        else:
            os.environ.pop(key, None)
    return saved


def restore_environment(saved: Mapping[str, str | None]) -> None:
    """Undo :func:`join_environment`."""
    for key, value in saved.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value


class GraphSession:
    """Starts the nodes of one run and stops them again.

    Args:
        spec: what to run.
        out_dir: where the plant writes trace.csv and run.json; logs/ and params.yaml too.
        domain_id: DDS domain (None: a free one at random, see
            :class:`~traction_control.graph.domains.DomainLease`); held until :meth:`close`.
    """

    def __init__(self, spec: GraphSpec, out_dir: Path, domain_id: int | None = None) -> None:
        self.spec = spec
        self.out_dir = Path(out_dir)
        self.lease = DomainLease(domain_id)
        self.processes = ProcessGroup()
        self.monitor: GraphMonitor | None = None
        self.started_at = 0.0
        self._cpu_at_start: dict[str, float] = {}
        self._cpu_at_finish: dict[str, float] = {}
        self._saved_env: dict[str, str | None] = {}

    @property
    def domain_id(self) -> int:
        """The run's DDS domain (its lease's)."""
        return self.lease.domain_id

    def __enter__(self) -> "GraphSession":
        try:
            self.launch()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def launch(self) -> None:
        """Write the run's parameter file and start every node."""
        if self.out_dir.exists():
            for stale in ("trace.csv", "timing.csv", "run.json"):
                (self.out_dir / stale).unlink(missing_ok=True)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        params = self.out_dir / "params.yaml"
        data = run_parameters(self.spec, self.out_dir)
        delay = predictor_delay(data)  # a bad scenario or preset fails here, before any node
        params.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
        env = isolated_environment(self.domain_id, write_profile(self.out_dir))
        base = config_file(PARAMS_FILE)
        names = list(run_nodes(self.spec.v2x))
        if self.spec.composed:
            names = [n for n in names if n not in STACK_NODES] + [STACK_EXECUTABLE]
        for name in names:
            module = "stack" if name == STACK_EXECUTABLE else name
            command = node_command(name, f"traction_control.nodes.{module}") + [
                "--ros-args", "--params-file", str(base), "--params-file", str(params)]
            self.processes.start(name, command, env, self.out_dir / "logs" / f"{name}.log")
        if self.spec.record:
            bag_recording.start_recorder(self.processes, self.spec, self.out_dir, env,
                                         [base, params])
        self._saved_env = join_environment(env)
        self.monitor = GraphMonitor(self.domain_id, v2x=self.spec.v2x, delay=delay)

    def wait_ready(self) -> None:
        """Wait until every node is ready and connected (see GraphMonitor.wait_ready)."""
        assert self.monitor is not None
        self.monitor.wait_ready(self.spec.ready_timeout_s, self.processes.check_alive)
        if self.spec.record:
            bag_recording.wait_recorder_ready(self.monitor, self.spec.ready_timeout_s,
                                              self.processes.check_alive)

    def start(self) -> None:
        """Start the scenario."""
        assert self.monitor is not None
        if self.spec.v2x:
            self.wait_until(_holds_v2x_map, self.spec.ready_timeout_s,
                            "friction_map_server to hold the V2X map and hear the link")
        self._cpu_at_start = self.processes.cpu_s()
        self.monitor.start_plant()
        self.started_at = time.monotonic()

    def step(self) -> tuple[int, int]:
        """(steps done, steps in total) as the plant last reported."""
        assert self.monitor is not None
        plant = self.monitor.plant()
        return int(plant.get("step", "0")), int(plant.get("steps", "0"))

    def spin_for(self, seconds: float) -> None:
        """Process diagnostics for ``seconds``, checking every node is alive."""
        assert self.monitor is not None
        self.processes.check_alive()
        self.monitor.spin_for(seconds)

    def wait_until(self, condition: Callable[["GraphSession"], bool], timeout_s: float,
                   what: str) -> None:
        """Spin until ``condition(self)`` holds.

        Raises:
            GraphError: not within ``timeout_s``, naming ``what`` was awaited.
        """
        deadline = time.monotonic() + timeout_s
        while not condition(self):
            if time.monotonic() > deadline:
                raise GraphError(f"timed out after {timeout_s:.0f} s waiting for {what}")
            self.spin_for(0.05)

    def wait_finished(self, progress: Callable[[int, int], None] | None = None) -> None:
        """Wait until the plant has finished the scenario and written its outputs.

        Args:
            progress: called with (steps done, total) as they advance.

        Raises:
            GraphError: a node died, or no progress for ``stall_timeout_s``.
        """
        assert self.monitor is not None
        last, last_change = -1, time.monotonic()
        while self.monitor.plant().get("state") != "finished" \
                or not (self.out_dir / "run.json").is_file():
            self.processes.check_alive()
            self.monitor.spin_for(0.1)
            done, total = self.step()
            if done != last:
                last, last_change = done, time.monotonic()
                if progress is not None:
                    progress(done, total)
            elif time.monotonic() - last_change > self.spec.stall_timeout_s:
                raise GraphError(f"no progress for {self.spec.stall_timeout_s:.0f} s at step "
                                 f"{done}/{total}; node messages: {self.monitor.messages}")
        self._cpu_at_finish = self.processes.cpu_s()
        self.monitor.spin_for(0.6)  # the final status of every node (period 0.25 s)
        if self.spec.record:
            bag_recording.wait_recorded(self.monitor, self.step()[1])
        with open(self.out_dir / "diagnostics.json", "w", encoding="utf-8") as stream:
            json.dump({name: {"message": self.monitor.messages.get(name, ""), **values}
                       for name, values in sorted(self.monitor.status.items())}, stream, indent=2)

    def node_cpu_s(self) -> dict[str, float]:
        """CPU time each node process used from the start of the scenario until it was seen
        finished, all threads, user and system, in /proc's 10 ms ticks [s]."""
        return {name: self._cpu_at_finish[name] - start
                for name, start in self._cpu_at_start.items() if name in self._cpu_at_finish}

    def summary(self) -> dict[str, Any]:
        """The plant's run.json."""
        with open(self.out_dir / "run.json", encoding="utf-8") as stream:
            return json.load(stream)

    def result(self) -> RunResult:
        """The run as the in-process loop returns it (trace from the plant's trace.csv;
        for a scenario with a receiver, the estimator's GNSS counters from its last
        /diagnostics, as :meth:`wait_finished` wrote them into diagnostics.json)."""
        scenario = load_scenario(self.spec.scenario)
        gnss = None
        if scenario.gnss is not None:
            with open(self.out_dir / "diagnostics.json", encoding="utf-8") as stream:
                gnss = gnss_counters_from_report(json.load(stream).get("state_estimator", {}))
        return RunResult(trace=Trace.read_csv(self.out_dir / "trace.csv"),
                         solver_failures=int(self.summary()["solver_failures"]),
                         configuration=self.spec.configuration, scenario=scenario, gnss=gnss)

    def upload_observations(self, timeout_s: float = 30.0) -> dict[str, str]:
        """V2X: the bridge uploads what the wheels felt; returns its values once done.

        Raises:
            GraphError: the upload service is missing or the uploads do not finish in time.
        """
        assert self.monitor is not None
        self.monitor.trigger(topics.V2X_UPLOAD_SERVICE)
        self.spin_for(0.3)
        self.wait_until(_uploads_done, timeout_s, "the bridge's uploads")
        self.spin_for(0.6)  # its next status, with the final counters
        return dict(self.monitor.status.get(V2X_BRIDGE, {}))

    def close(self) -> None:
        """Stop every node and the monitor."""
        try:
            self.processes.stop()
        finally:
            if self.monitor is not None:
                self.monitor.close()
                self.monitor = None
            restore_environment(self._saved_env)  # the caller's environment again
            self._saved_env = {}
            self.lease.release()


def _holds_v2x_map(session: GraphSession) -> bool:
    assert session.monitor is not None
    values = session.monitor.status.get("friction_map_server", {})
    return values.get("v2x_map", "none") != "none" and values.get("link") == "up"


def _uploads_done(session: GraphSession) -> bool:
    assert session.monitor is not None
    values = session.monitor.status.get(V2X_BRIDGE, {})
    return (values.get("uploads_pending") == "0"
            and int(values.get("uploads_done", "0")) >= int(values.get("observations_queued",
                                                                       "0")))
