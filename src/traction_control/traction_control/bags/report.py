"""``traction report BAG``: a run's metrics and plots from its bag alone.

The trace is rebuilt as the plant simulator builds it while running
(:class:`~traction_control.nodes.recording.TraceRecorder`): the ground truth of every sample
from ``/sim/ground_truth``, then the stack's columns joined by stamp from the recorded
``/powertrain/torque_command``, ``/vehicle/state`` and ``/traction/friction_preview``, each
decoded into the message classes the plant received and converted by the same functions
(:mod:`traction_control.nodes.convert`). :func:`~traction_control.sim.experiment.write_results`
then writes what ``traction sim`` writes: ``metrics.json``, ``trace.csv``, ``fig3.png``; and
``report.md`` says what the bag held and what, if anything, was recovered from a cut-off bag.

What the bag cannot give: the plant's wall-clock timing (realtime factor, latencies) and, in
realtime runs, the driver's torque the plant applied on steps whose command never came (those
rows have NaN commands here).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from traction_control.analysis.trace import Trace
from traction_control.bags.messages import decode, step_stamp_ns
from traction_control.bags.reader import Bag, open_bag
from traction_control.errors import BagError
from traction_control.nodes import convert, topics
from traction_control.nodes.ground_truth import truth_columns
from traction_control.nodes.recorder import RECORDER_KEY, RUN_INFO_KEY
from traction_control.nodes.recording import TraceRecorder
from traction_control.sim.experiment import write_results

TRUTH_TYPE = "traction_msgs/msg/GroundTruth"
STACK_TOPICS = {topics.TORQUE_COMMAND: "traction_msgs/msg/TorqueCommand",
                topics.VEHICLE_STATE: "traction_msgs/msg/VehicleState",
                topics.FRICTION_PREVIEW: "traction_msgs/msg/FrictionPreview"}


def run_info(bag: Bag) -> dict[str, Any]:
    """The run information the recorder stored ({} when the bag has none)."""
    return _json(bag.custom_data.get(RUN_INFO_KEY, ""))


def recorder_counts(bag: Bag) -> dict[str, Any]:
    """What the recorder said it received and missed ({} when the bag has none)."""
    return _json(bag.custom_data.get(RECORDER_KEY, ""))


def _json(text: str) -> dict[str, Any]:
    try:
        value = json.loads(text) if text else {}
    except json.JSONDecodeError:
        return {}
    return value if isinstance(value, dict) else {}


def trace_from_bag(bag: Bag) -> tuple[Trace, int, list[str]]:
    """The run's trace, as the plant simulator recorded it, from the bag's messages.

    Returns:
        (trace, solver failures reported by the controller, notes on missing data).

    Raises:
        BagError: the bag has no ground truth (not a run of the simulated stack).
    """
    bag.require({topics.GROUND_TRUTH: TRUTH_TYPE}, "a report (the plant's ground truth)")
    notes = [f"{topic} ({msgtype}) missing: its trace columns are NaN"
             for topic, msgtype in STACK_TOPICS.items()
             if topic not in bag.topics or bag.topics[topic].msgtype != msgtype]
    recorder = TraceRecorder(None)
    for message in bag.messages([topics.GROUND_TRUTH]):
        msg = decode(message.data, message.msgtype)
        recorder.truth_columns(convert.nanoseconds(msg.header.stamp), truth_columns(msg))
    solver_failures = 0
    present = [t for t in STACK_TOPICS if t in bag.topics
               and bag.topics[t].msgtype == STACK_TOPICS[t]]
    for message in bag.messages(present):
        msg = decode(message.data, message.msgtype)
        stamp_ns = step_stamp_ns(msg)
        assert stamp_ns is not None  # each of STACK_TOPICS' types has its source stamp
        if message.topic == topics.TORQUE_COMMAND:
            if convert.command_problem(msg):
                continue  # the plant refuses it too
            command = convert.torque_command(msg)
            solver_failures = max(solver_failures, command.solver_failures)
            recorder.command(stamp_ns, command)
        elif message.topic == topics.VEHICLE_STATE:
            recorder.estimate(convert.nanoseconds(msg.header.stamp), convert.vehicle_state(msg))
        else:
            try:
                recorder.preview(stamp_ns, convert.friction_preview(msg))
            except ValueError:
                continue  # arrays of different lengths: the plant refuses it too
    missing = recorder.missing()
    if missing["rows_without_command"]:
        notes.append(f"{missing['rows_without_command']} of {len(recorder)} steps have no "
                     "command in the bag")
    return recorder.trace(), solver_failures, notes


def write_bag_report(path: Path, out_dir: Path, *, scenario: str | None = None,
                     configuration: str | None = None) -> dict[str, Any]:
    """Write metrics.json, trace.csv, fig3.png and report.md of the run recorded in ``path``.

    Args:
        scenario, configuration: labels when the bag does not name them (a cut-off bag).

    Returns:
        The metrics, labelled as ``traction sim`` labels them, plus ``runner: bag``.

    Raises:
        BagError: the bag cannot be read or does not hold a run of the stack.
    """
    with open_bag(path) as bag:
        info = run_info(bag)
        trace, solver_failures, notes = trace_from_bag(bag)
        counts = recorder_counts(bag)
        description, recovery = bag.describe(), bag.recovery
    if len(trace) == 0:
        raise BagError(f"{path}: /sim/ground_truth holds no message")
    scenario = scenario or str(info.get("scenario") or "unknown scenario")
    configuration = configuration or str(info.get("configuration") or "unknown configuration")
    extra: dict[str, Any] = {"preset": info.get("preset") or None,
                             "solver": info.get("solver") or None, "runner": "bag",
                             "timing_mode": info.get("mode"), "bag": str(path)}
    if recovery is not None:
        extra["bag_recovery"] = recovery
    if "missed" in counts:
        extra["recorder_missed"] = counts["missed"]
    metrics = write_results(trace, solver_failures, out_dir, scenario=scenario,
                            configuration=configuration, extra=extra,
                            title=f"{scenario}: {configuration} (from {Path(path).name})")
    _write_markdown(out_dir / "report.md", metrics, description, notes)
    return metrics


REPORT_KEYS = ("peak_slip_fr", "peak_slip_fr_low_mu", "rmse_slip_fr", "rmse_slip_fr_low_mu",
               "mean_accel_low_mu_mps2", "distance_m", "final_speed_mps", "solve_ms_median",
               "solver_failures", "steps")


def _write_markdown(path: Path, metrics: dict[str, Any], description: str,
                    notes: list[str]) -> None:
    def value(v: Any) -> str:
        if isinstance(v, float):
            return "-" if not math.isfinite(v) else f"{v:.4g}"
        return str(v)

    lines = [f"# Report from a bag: {metrics['scenario']}, {metrics['configuration']}", "",
             "```", description, "```", ""]
    if metrics.get("bag_recovery"):
        lines += [f"The bag was cut short: {metrics['bag_recovery']}.", ""]
    lines += [f"- {note}" for note in notes] + ([""] if notes else [])
    lines += ["| metric | value |", "|---|---|"]
    lines += [f"| {k} | {value(metrics.get(k))} |" for k in REPORT_KEYS]
    lines += ["", "Written from the bag alone: metrics.json, trace.csv, fig3.png (as "
              "`traction sim` writes them)."]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
