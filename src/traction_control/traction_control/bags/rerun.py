"""``traction replay BAG --inputs-for PART``: re-run a part of the graph on a recorded drive.

The part's nodes (:mod:`.parts`, e.g. ``controller`` = nmpc_controller) start fresh, in
lockstep with ``use_sim_time``, on an isolated DDS domain, with the recorded run's settings
(scenario, configuration, preset, solver, parameter overrides from the bag's run info; each
may be changed). Then, sample by sample, the recorded inputs of that sample go out (its
``/clock`` first), and the next sample waits until the part has published every output the
recorded run published for this one. The part runs open loop: its outputs go nowhere, the
recorded inputs stay as recorded. Its outputs are compared with the recorded ones
(:mod:`.compare`): with the same code and configuration a lockstep recording is reproduced
exactly; a changed controller shows how its commands differ on the same drive.

``external=True`` starts nothing and serves nodes the user started on ROS_DOMAIN_ID (they must
run in lockstep with use_sim_time, as ``traction demo`` runs them).
"""

from __future__ import annotations

import collections
import time
from pathlib import Path
from typing import Any, Callable, Mapping

import yaml
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from traction_control.bags.compare import compare_outputs, write_comparison
from traction_control.bags.messages import decode, step_stamp_ns
from traction_control.bags.parts import Part, part
from traction_control.bags.reader import Bag, BagMessage, open_bag
from traction_control.bags.replay import ReplayNode
from traction_control.bags.report import run_info
from traction_control.errors import BagError
from traction_control.graph.dds import write_profile
from traction_control.graph.domains import DomainLease
from traction_control.graph.processes import ProcessGroup, node_command
from traction_control.graph.session import (GraphSpec, isolated_environment, predictor_delay,
                                            run_parameters)
from traction_control.nodes import topics
from traction_control.paths import config_file

# made up / absent without V2X / absent without a GNSS receiver (a fix goes out with the
# sample of its stamp: the estimator applies it at its stamp + apply_delay_s either way)
OPTIONAL_INPUTS = (topics.CLOCK, topics.V2X_FRICTION_MAP, topics.GNSS_FIX,
                   topics.GNSS_VELOCITY)


def output_qos(bag: Bag, topic: str) -> QoSProfile:
    """How the part's output ``topic`` is taken: reliable, keep 1000, and transient local
    where it was recorded so (a latched map published before the match)."""
    info = bag.topics.get(topic)
    latched = info is not None and bool(info.qos) and all(
        q.durability.name == "TRANSIENT_LOCAL" for q in info.qos)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)


def rerun_spec(bag: Bag, *, configuration: str | None, scenario: str | None,
               overrides: Mapping[str, Mapping[str, Any]]) -> GraphSpec:
    """The run to reproduce: the bag's run info, with what the caller changes.

    Raises:
        BagError: the bag does not name its run and the caller did not either.
    """
    info = run_info(bag)
    configuration = configuration or info.get("configuration")
    scenario = scenario or info.get("scenario")
    if not configuration or not scenario:
        raise BagError(f"{bag.path}: the bag does not name its run (no run info: cut short or "
                       "recorded outside traction demo); give --configuration and --scenario")
    merged: dict[str, dict[str, Any]] = {k: dict(v) for k, v in
                                         (info.get("overrides") or {}).items()}
    for node, values in overrides.items():
        merged.setdefault(node, {}).update(values)
    return GraphSpec(configuration, mode="lockstep", scenario=scenario,
                     preset=info.get("preset") or None, solver=info.get("solver") or None,
                     overrides=merged)


def _keep_first(by_stamp: dict[int, Any], msg: Any) -> None:
    """File ``msg`` under its sample stamp unless one came first (without a stamp it belongs
    to no step)."""
    stamp_ns = step_stamp_ns(msg)
    if stamp_ns is not None:
        by_stamp.setdefault(stamp_ns, msg)


def _by_step(bag: Bag, topics_: list[str]) -> dict[str, dict[int, Any]]:
    """Recorded messages of ``topics_``, decoded, by topic and sample stamp (first wins)."""
    out: dict[str, dict[int, Any]] = {t: {} for t in topics_}
    for message in bag.messages(topics_):
        _keep_first(out[message.topic], decode(message.data, message.msgtype))
    return out


def _input_steps(bag: Bag, inputs: list[str]) -> tuple[list[BagMessage],
                                                      dict[int, list[BagMessage]]]:
    """Latched inputs (published once, first) and the stepped inputs by sample stamp."""
    latched, steps = [], collections.defaultdict(list)
    for message in bag.messages(inputs):
        if any(q.durability.name == "TRANSIENT_LOCAL" for q in bag.topics[message.topic].qos):
            latched.append(message)
            continue
        key = step_stamp_ns(decode(message.data, message.msgtype))
        if key is not None:
            steps[key].append(message)
    return latched, dict(sorted(steps.items()))


class _Outputs:
    """The re-run part's outputs as they arrive, decoded, by topic and sample stamp."""

    def __init__(self, outputs: Mapping[str, str]) -> None:
        self.types = dict(outputs)
        self.received: dict[str, dict[int, Any]] = {t: {} for t in outputs}

    def callback(self, topic: str) -> Callable[[bytes], None]:
        def on_message(data: bytes) -> None:
            _keep_first(self.received[topic], decode(data, self.types[topic]))
        return on_message

    def has(self, expected: Mapping[str, set[int]], key: int) -> bool:
        return all(key in self.received[t] for t, keys in expected.items() if key in keys)


def _start_part(spec: GraphSpec, p: Part, out_dir: Path, domain_id: int,
                processes: ProcessGroup) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    params = out_dir / "params.yaml"
    params.write_text(yaml.safe_dump(run_parameters(spec, out_dir), sort_keys=False),
                      encoding="utf-8")
    env = isolated_environment(domain_id, write_profile(out_dir))
    for name in p.nodes:
        command = node_command(name, f"traction_control.nodes.{name}") + [
            "--ros-args", "--params-file", str(config_file("traction_control.yaml")),
            "--params-file", str(params)]
        processes.start(name, command, env, out_dir / "logs" / f"{name}.log")


def _wait_matched(node: ReplayNode, p: Part, inputs: list[str], outputs: _Outputs,
                  timeout_s: float, alive: Callable[[], None]) -> None:
    deadline = time.monotonic() + timeout_s
    while True:
        missing = [f"{t} ({node.publishers[t].get_subscription_count()}/{p.subscribers[t]} "
                   "subscribers)" for t in inputs
                   if node.publishers[t].get_subscription_count() < p.subscribers[t]]
        missing += [f"{t} (no publisher)" for t in outputs.types
                    if node.node.count_publishers(t) < 1]
        if not missing:
            node.spin_for(0.3)
            return
        alive()
        if time.monotonic() > deadline:
            raise BagError(f"part {p.name} not connected after {timeout_s:.0f} s: "
                           + "; ".join(missing))
        node.spin_for(0.1)


def rerun_part(path: Path, part_name: str, out_dir: Path, *, configuration: str | None = None,
               scenario: str | None = None,
               overrides: Mapping[str, Mapping[str, Any]] | None = None,
               external: bool = False, step_timeout_s: float = 10.0,
               ready_timeout_s: float = 600.0,
               progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Re-run ``part_name`` on the bag's recorded inputs and compare its outputs.

    Returns:
        The comparison per output topic (see :func:`.compare.compare_topic`), with ``notes``.

    Raises:
        BagError: the bag lacks the part's inputs, or the part does not start or connect.
    """
    part(part_name)  # an unknown part is refused before the bag is opened
    out_dir = Path(out_dir)
    with open_bag(path) as bag:
        spec = rerun_spec(bag, configuration=configuration, scenario=scenario,
                          overrides=overrides or {})
        p = part(part_name, delay=predictor_delay(run_parameters(spec, out_dir / "run")))
        bag.require({t: m for t, m in p.inputs.items() if t not in OPTIONAL_INPUTS},
                    f"re-running the {p.name} ({', '.join(p.nodes)})")
        inputs = [t for t in p.inputs if t in bag.topics]
        recorded_topics = [t for t in p.outputs if t in bag.topics]
        recorded = _by_step(bag, recorded_topics)
        latched, steps = _input_steps(bag, inputs)
        notes = [bag.describe().splitlines()[0],
                 f"re-run of {', '.join(p.nodes)} as {spec.configuration}, scenario "
                 f"{spec.scenario}, preset {spec.preset or 'default'}, lockstep, open loop"]
        if bag.recovery:
            notes.append(f"the bag was cut short: {bag.recovery}")
        if run_info(bag).get("mode") not in (None, "lockstep"):
            notes.append(f"recorded in {run_info(bag).get('mode')} mode: the recorded outputs "
                         "came from latest-input joins, the re-run joins by stamp")
        notes += [f"{t} not recorded: nothing to compare it with"
                  for t in p.outputs if t not in bag.topics]
        clock_recorded = topics.CLOCK in inputs
        outputs = _Outputs(p.outputs)
        expected = {t: set(recorded[t]) for t in recorded_topics}
        lease = None if external else DomainLease()
        domain_id = None if lease is None else lease.domain_id
        processes = ProcessGroup()
        node = None
        started = time.monotonic()
        try:
            if lease is not None:  # not external: the part runs here, on the lease's domain
                _start_part(spec, p, out_dir / "run", lease.domain_id, processes)
            node = ReplayNode(bag, inputs, domain_id=domain_id, clock=not clock_recorded)
            for topic, msgtype in p.outputs.items():
                node.subscribe(topic, msgtype, outputs.callback(topic), output_qos(bag, topic))
            _wait_matched(node, p, [t for t in inputs if t != topics.V2X_FRICTION_MAP],
                          outputs, ready_timeout_s, processes.check_alive)
            for message in latched:
                node.publish(message)
            missing_steps = _step_through(node, steps, outputs, expected, clock_recorded,
                                          step_timeout_s, processes.check_alive, progress)
        finally:
            if node is not None:
                node.close()
            processes.stop()
            if lease is not None:
                lease.release()
        wall_s = time.monotonic() - started
    if missing_steps:
        notes.append(f"{len(missing_steps)} steps timed out after {step_timeout_s} s without "
                     f"every output (first at {missing_steps[0] / 1e9:.4f} s)")
    notes.append(f"{len(steps)} steps replayed in {wall_s:.2f} s wall time")
    comparison = compare_outputs(recorded, outputs.received)
    write_comparison(out_dir, comparison, recorded, outputs.received,
                     title=f"{p.name} re-run on {Path(path).name}", notes=notes)
    return {"topics": comparison, "notes": notes, "steps": len(steps), "wall_s": wall_s}


def _step_through(node: ReplayNode, steps: Mapping[int, list[BagMessage]], outputs: _Outputs,
                  expected: Mapping[str, set[int]], clock_recorded: bool, timeout_s: float,
                  alive: Callable[[], None],
                  progress: Callable[[int, int], None] | None) -> list[int]:
    """Publish each sample's inputs, then wait for its outputs; returns the timed-out keys."""
    missing = []
    for done, (key, messages) in enumerate(steps.items(), start=1):
        if not clock_recorded:
            node.publish_clock(key)
        for message in sorted(messages, key=lambda m: m.topic != topics.CLOCK):
            node.publish(message)
        deadline = time.monotonic() + timeout_s
        while not outputs.has(expected, key):
            if time.monotonic() > deadline:
                missing.append(key)
                break
            node.executor.spin_once(timeout_sec=0.01)
        if done % 50 == 0:
            alive()
        if progress is not None:
            progress(done, len(steps))
    node.spin_for(0.2)
    return missing
