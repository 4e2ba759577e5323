"""One control step of the node graph on a timeline: which node works when, for how long.

Reads the files the nodes write with their parameter ``timeline_dir``
(:mod:`traction_control.nodes.timeline`: one CSV per node, each callback and publish with
its start and end on the machine's monotonic clock and its thread's CPU time). The run is
cut into steps at the plant's publishes on ``/clock`` (one per sample, in lockstep and in
realtime). Within a step each node's events are numbered per kind and topic in the order
they start, and an event is assigned to the step it starts in: so the plant's callback for
the command of step k, which publishes step k+1's sample, belongs to step k.

:func:`step_profile` gives, per event that occurs in at least half of the steps, the
medians over the steps of its start and end after the step's start and of its wall and CPU
time; :func:`node_shares` the medians of each node's per-step sums. A wall time above the
CPU time is time the thread waited for a CPU (or, for a publish, inside a blocking call).
:func:`late_samples` says where each missed sample of a realtime run lost its time, and
:func:`still_us` how long the whole graph stood still (no node in any callback or publish)
while a step was under way.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from collections import defaultdict
from pathlib import Path
from typing import Callable, Sequence, TypeVar

import numpy as np

from traction_control.analysis.timing_csv import read_timing
from traction_control.errors import TimelineError

COLUMNS = ("kind", "topic", "start_ns", "end_ns", "cpu_ns", "stamp_ns")  # of a node's file
CLOCK_TOPIC = "/clock"
PLANT_NODE = "plant_simulator"
COMMAND_TOPIC = "/powertrain/torque_command"
KINDS = ("callback", "publish", "timer")
NODE_ORDER = ("plant_simulator", "state_estimator", "friction_map_server", "state_predictor",
              "nmpc_controller")


@dataclasses.dataclass(frozen=True)
class Event:
    """One callback or publish of a node; times in ns on CLOCK_MONOTONIC; ``stamp_ns`` its
    message's stamp (0: not known)."""

    node: str
    kind: str
    topic: str
    start_ns: int
    end_ns: int
    cpu_ns: int
    stamp_ns: int = 0


@dataclasses.dataclass(frozen=True)
class StepEvent:
    """An event of the typical step: medians over the steps it occurs in [us].

    ``occurrence`` numbers the node's events of this kind and topic within a step (0: the
    first); ``steps`` is how many steps had it.
    """

    node: str
    kind: str
    topic: str
    occurrence: int
    steps: int
    start_us: float
    end_us: float
    wall_us: float
    cpu_us: float


@dataclasses.dataclass(frozen=True)
class NodeShare:
    """A node's time in a step: medians over the steps of its per-step sums [us] (timers'
    callbacks among the callbacks)."""

    node: str
    callback_wall_us: float
    callback_cpu_us: float
    publish_wall_us: float
    publish_cpu_us: float


def read_node_file(path: Path) -> list[Event]:
    """The events of one node's file (the node is the file's stem).

    Raises:
        TimelineError: the file cannot be read, or a row is not ``kind,topic,start_ns,
            end_ns,cpu_ns,stamp_ns`` with a known kind and integers, end >= start, cpu >= 0.
    """
    node = path.stem
    events = []
    try:
        with open(path, encoding="utf-8", newline="") as stream:
            rows = csv.reader(stream)
            header = next(rows, None)
            if header != list(COLUMNS):
                raise TimelineError(f"{path}: header {header}: expected {','.join(COLUMNS)}")
            for line, row in enumerate(rows, start=2):
                events.append(_event(node, row, f"{path}:{line}"))
    except OSError as exc:
        raise TimelineError(f"{path}: cannot read the timeline: {exc}") from exc
    return events


def _event(node: str, row: list[str], where: str) -> Event:
    if len(row) != len(COLUMNS):
        raise TimelineError(f"{where}: {len(row)} fields: expected {len(COLUMNS)}")
    kind, topic = row[0], row[1]
    if kind not in KINDS:
        raise TimelineError(f"{where}: kind={kind!r}: expected one of {KINDS}")
    try:
        start, end, cpu, stamp = (int(v) for v in row[2:])
    except ValueError as exc:
        raise TimelineError(f"{where}: start_ns, end_ns, cpu_ns, stamp_ns must be integers "
                            f"[ns]: {row[2:]}") from exc
    if end < start or cpu < 0:
        raise TimelineError(f"{where}: end_ns={end} before start_ns={start} or cpu_ns={cpu} "
                            "< 0: expected start_ns <= end_ns and cpu_ns >= 0")
    return Event(node, kind, topic, start, end, cpu, stamp)


def timeline_dir(path: Path) -> Path:
    """The folder of node files: ``path`` itself, or a run folder's ``timeline``."""
    return path / "timeline" if (path / "timeline").is_dir() else path


def read_timeline(path: Path) -> list[Event]:
    """Every node's events under ``path`` (see :func:`timeline_dir`), sorted by start.

    Raises:
        TimelineError: no ``*.csv`` there, or one is malformed.
    """
    folder = timeline_dir(path)
    files = sorted(folder.glob("*.csv")) if folder.is_dir() else []
    if not files:
        raise TimelineError(f"{path}: no node timeline (*.csv) here or in its timeline/ "
                            "folder: run the graph with timeline_dir set (traction demo "
                            "--timeline)")
    events = [e for f in files for e in read_node_file(f)]
    events.sort(key=lambda e: e.start_ns)
    return events


def _clock_publishes(events: Sequence[Event]) -> list[Event]:
    """The plant's publishes on /clock, in order: one a step, stamped with its sample."""
    return [e for e in events if e.node == PLANT_NODE and e.kind == "publish"
            and e.topic == CLOCK_TOPIC]


def step_starts(events: Sequence[Event]) -> np.ndarray:
    """Start of each step [ns]: the plant's publishes on /clock, in order."""
    return np.array([e.start_ns for e in _clock_publishes(events)], dtype=np.int64)


def _by_step(events: Sequence[Event], starts: np.ndarray, skip_steps: int
             ) -> dict[tuple[str, str, str, int], dict[int, Event]]:
    """Events of the steps from ``skip_steps`` on (the last step, open-ended, left out),
    keyed by (node, kind, topic, occurrence), then by step."""
    if len(starts) < skip_steps + 2:
        raise TimelineError(f"{len(starts)} steps (plant publishes on {CLOCK_TOPIC}): "
                            f"expected at least {skip_steps + 2} to leave out the first "
                            f"{skip_steps} and the last")
    keyed: dict[tuple[str, str, str, int], dict[int, Event]] = defaultdict(dict)
    seen: dict[tuple[int, str, str, str], int] = defaultdict(int)
    steps = np.searchsorted(starts, np.fromiter((e.start_ns for e in events), np.int64,
                                                len(events)), side="right") - 1
    for e, step in zip(events, steps.tolist(), strict=True):
        if step < skip_steps or step >= len(starts) - 1:
            continue
        name = (step, e.node, e.kind, e.topic)
        keyed[(e.node, e.kind, e.topic, seen[name])][step] = e
        seen[name] += 1
    return keyed


def step_profile(events: Sequence[Event], skip_steps: int = 20) -> list[StepEvent]:
    """The typical step: every event in at least half of the steps, by median start.

    Args:
        skip_steps: steps left out at the start (start-up, the first solves).

    Raises:
        TimelineError: too few steps.
    """
    starts = step_starts(events)
    keyed = _by_step(events, starts, skip_steps)
    counted = len(starts) - 1 - skip_steps
    out = []
    for (node, kind, topic, occurrence), steps in keyed.items():
        if 2 * len(steps) < counted:
            continue
        rel = np.array([(e.start_ns - starts[k], e.end_ns - starts[k], e.cpu_ns)
                        for k, e in steps.items()], dtype=float) * 1e-3
        out.append(StepEvent(node, kind, topic, occurrence, len(steps),
                             start_us=float(np.median(rel[:, 0])),
                             end_us=float(np.median(rel[:, 1])),
                             wall_us=float(np.median(rel[:, 1] - rel[:, 0])),
                             cpu_us=float(np.median(rel[:, 2]))))
    out.sort(key=lambda s: s.start_us)
    return out


def step_length_us(events: Sequence[Event], skip_steps: int = 20) -> float:
    """Median time from one step's start to the next [us]."""
    starts = step_starts(events)[skip_steps:]
    if len(starts) < 2:
        raise TimelineError(f"{len(starts)} steps after the first {skip_steps}: expected 2 "
                            "or more")
    return float(np.median(np.diff(starts))) * 1e-3


def node_shares(events: Sequence[Event], skip_steps: int = 20) -> list[NodeShare]:
    """Each node's callback and publish time per step (medians of per-step sums), in the
    order of the chain, other nodes after."""
    starts = step_starts(events)
    keyed = _by_step(events, starts, skip_steps)
    steps = range(skip_steps, len(starts) - 1)
    sums: dict[str, np.ndarray] = {}
    for (node, kind, _topic, _occ), by_step in keyed.items():
        table = sums.setdefault(node, np.zeros((len(steps), 4)))
        column = 2 if kind == "publish" else 0
        for k, e in by_step.items():
            table[k - skip_steps, column] += (e.end_ns - e.start_ns) * 1e-3
            table[k - skip_steps, column + 1] += e.cpu_ns * 1e-3
    order = [n for n in NODE_ORDER if n in sums] + sorted(set(sums) - set(NODE_ORDER))
    return [NodeShare(n, *(float(v) for v in np.median(sums[n], axis=0))) for n in order]


@dataclasses.dataclass(frozen=True)
class LateSample:
    """A sample whose command missed its deadline, and where its chain lost the time.

    ``tick_late_us``: how much longer than T_s the plant's tick interval before it was.
    ``culprit``: the event of the :func:`critical_path` (``node kind topic``) at which this
    sample's messages fell furthest further behind their medians than at the events before
    it, counted up to the next tick (a callback: the hop to it; a publish: the node's work
    before it); ``tick`` when the late tick lost more; ``dropped after <event>`` when the
    sample's messages went no further (a newer sample overtook it). ``lost_us``: that
    amount [us]. ``still_us``: the sample's step in :func:`still_us` [us].
    """

    index: int
    tick_late_us: float
    culprit: str
    lost_us: float
    still_us: float


STILL_LONG_US = 1000.0
"""A stretch of the graph standing still this long is counted in :func:`format_late` [us]."""


def critical_path(profile: Sequence[StepEvent]) -> list[StepEvent]:
    """The typical step's chain into the plant's command, in order: from the plant's
    callback on the command back to the publish on its topic, the callback that publish
    ran in, the publish of that callback's topic, and so on, to a publish that ran in no
    callback (the plant's sample). Inputs a node merely joins are not on it: where two
    branches join (the map server's and the predictor's into the controller), the chain
    takes the one whose message came last."""
    first = [s for s in profile if s.occurrence == 0]
    path = _trace_back(first, lambda s: s.start_us, lambda s: s.end_us)
    if not path:
        raise TimelineError(f"no {PLANT_NODE} callback on {COMMAND_TOPIC} in the typical "
                            "step: not a run of the control graph")
    return path


_Item = TypeVar("_Item", "Event", "StepEvent")


def _trace_back(items: Sequence[_Item], start: Callable[[_Item], float],
                end: Callable[[_Item], float]) -> list[_Item]:
    """:func:`critical_path` over ``items`` (events or typical events, one per node, kind
    and topic) with their ``start`` and ``end`` times; empty without the plant's callback
    on the command."""
    path = [s for s in items if s.node == PLANT_NODE and s.kind == "callback"
            and s.topic == COMMAND_TOPIC][:1]
    while path:
        receiver = path[-1]
        published = [s for s in items if s.kind == "publish" and s.topic == receiver.topic
                     and s.node != receiver.node and start(s) <= start(receiver)]
        if not published:
            break
        publish = max(published, key=start)
        path.append(publish)
        inside = [s for s in items if s.node == publish.node and s.kind == "callback"
                  and start(s) <= start(publish) <= end(s) and s not in path]
        if not inside:
            break
        path.append(max(inside, key=start))
    return path[::-1]


def late_samples(events: Sequence[Event], missed_stamps_ns: Sequence[int], period_us: float,
                 skip_steps: int = 20, profile: Sequence[StepEvent] | None = None,
                 still: np.ndarray | None = None) -> list[LateSample]:
    """Where the chains of the missed samples (their stamps, as the plant's ``timing.csv``
    gives them) lost their time; samples before ``skip_steps`` are left out. ``profile``
    and ``still``: the events' :func:`step_profile` and :func:`still_us` with
    ``skip_steps``, if the caller has them already.

    A sample is followed by its stamp, which every message of its chain carries
    (:func:`~traction_control.nodes.timeline.stamp_of`), along its own chain into the
    plant's command (traced as :func:`critical_path`, so through the branch that came last
    for it), or, when its command never came, along the typical step's
    :func:`critical_path`; each event against the typical step's time of it.
    """
    starts = step_starts(events)
    step_of = {e.stamp_ns: i for i, e in enumerate(_clock_publishes(events))}
    first = _first_by_stamp(events)
    profile = profile if profile is not None else step_profile(events, skip_steps)
    still = still if still is not None else still_us(events, skip_steps)
    typical = {(s.node, s.kind, s.topic): s.start_us for s in profile if s.occurrence == 0}
    names = {key: " ".join(key) for key in typical}  # built once, not per missed sample
    chain = [(s.node, s.kind, s.topic) for s in critical_path(profile)]
    out = []
    for stamp in missed_stamps_ns:
        k = step_of.get(stamp)
        if k is None or not skip_steps <= k < len(starts) - 1:
            continue
        own = first.get(stamp, {})
        path = [(e.node, e.kind, e.topic) for e in _trace_back(
            list(own.values()), lambda e: e.start_ns, lambda e: e.end_ns)] or chain
        tick_late = max(0.0, (starts[k] - starts[k - 1]) * 1e-3 - period_us)
        deadline_us = (starts[k + 1] - starts[k]) * 1e-3  # the next sample's tick
        worst, lost, behind, reached = "tick", tick_late, 0.0, ""
        for key in path:
            e = own.get(key)
            if e is None or key not in typical:
                continue
            # what came after the deadline did not make the miss: delays count up to it
            delay = min((e.start_ns - starts[k]) * 1e-3, deadline_us) - typical[key]
            name = names[key]
            if delay - behind > lost:
                worst, lost = name, delay - behind
            behind, reached = max(behind, delay), name
        if reached != names.get(path[-1]):
            worst, lost = f"dropped after {reached or 'the tick'}", float("nan")
        out.append(LateSample(k, float(tick_late), worst, float(lost),
                              float(still[k - skip_steps])))
    return out


Busy = tuple[np.ndarray, np.ndarray]


def _busy(events: Sequence[Event]) -> Busy:
    """The stretches in which some node ran a callback or publish: the union of the
    events' intervals, as sorted, disjoint (starts, ends) [ns]."""
    starts: list[int] = []
    ends: list[int] = []
    for start, end in sorted((e.start_ns, e.end_ns) for e in events):
        if starts and start <= ends[-1]:
            ends[-1] = max(ends[-1], end)
        else:
            starts.append(start)
            ends.append(end)
    return np.array(starts, dtype=np.int64), np.array(ends, dtype=np.int64)


def _longest_still_ns(busy: Busy, a: int, b: int) -> int:
    """The longest stretch of [a, b] [ns] outside ``busy``."""
    starts, ends = busy
    i, j = np.searchsorted(ends, a, side="right"), np.searchsorted(starts, b, side="left")
    cursor, longest = a, 0
    for start, end in zip(starts[i:j].tolist(), ends[i:j].tolist(), strict=True):
        longest = max(longest, start - cursor)
        cursor = max(cursor, end)
    return max(longest, b - cursor, 0)


def _first_by_stamp(events: Sequence[Event]) -> dict[int, dict[tuple[str, str, str], Event]]:
    """Per message stamp, the first event of each node, kind and topic that carried it."""
    first: dict[int, dict[tuple[str, str, str], Event]] = defaultdict(dict)
    for e in events:
        if e.stamp_ns:
            first[e.stamp_ns].setdefault((e.node, e.kind, e.topic), e)
    return first


def still_us(events: Sequence[Event], skip_steps: int = 20) -> np.ndarray:
    """Per step from ``skip_steps`` on (the last left out): the longest stretch from its
    tick to its command's arrival in the plant (or the next tick, if sooner) in which no
    node ran any callback or publish [us]. In a step that goes well these are the hops'
    deliveries; a long one is time the whole graph stood still while the step waited: the
    machine not running it, or DDS not delivering."""
    clocks = _clock_publishes(events)
    first, busy = _first_by_stamp(events), _busy(events)
    out = []
    for k in range(skip_steps, len(clocks) - 1):
        end = clocks[k + 1].start_ns
        command = first.get(clocks[k].stamp_ns, {}).get((PLANT_NODE, "callback", COMMAND_TOPIC))
        if command is not None:
            end = min(end, command.start_ns)
        out.append(_longest_still_ns(busy, clocks[k].start_ns, end) * 1e-3)
    return np.array(out)


def format_late(late: Sequence[LateSample], missed_total: int,
                typical_still_us: float | None = None) -> str:
    """Markdown: where the missed samples lost their time, by culprit, with the longest
    stretch in which the whole graph stood still (``typical_still_us``: the same in the
    median step, for comparison)."""
    groups: dict[str, list[LateSample]] = defaultdict(list)
    for sample in late:
        groups[sample.culprit].append(sample)
    lines = [f"Missed deadlines: {missed_total}; {len(late)} after the first steps, by where "
             "their chain fell furthest behind the typical step:", "",
             "| where | samples | lost there, median us | max us | no node running, longest "
             "stretch, median us |", "|---|---|---|---|---|"]
    for name, samples in sorted(groups.items(), key=lambda g: -len(g[1])):
        known = [s.lost_us for s in samples if not math.isnan(s.lost_us)]
        median, top = (f"{np.median(known):.0f}", f"{max(known):.0f}") if known else ("-", "-")
        still = np.median([s.still_us for s in samples])
        lines.append(f"| {name} | {len(samples)} | {median} | {top} | {still:.0f} |")
    long_still = sum(1 for s in late if s.still_us > STILL_LONG_US)
    lines += ["", f"In {long_still} of the {len(late)} no node ran any callback or publish for "
              f"more than {STILL_LONG_US:.0f} us at a stretch while the sample's chain was "
              "under way (the machine not running the graph, or DDS not delivering)"
              + ("." if typical_still_us is None else
                 f"; in the median step the longest such stretch is {typical_still_us:.0f} us.")]
    return "\n".join(lines) + "\n"


def format_profile(profile: Sequence[StepEvent], shares: Sequence[NodeShare],
                   step_us: float) -> str:
    """Markdown: the typical step's events, then each node's share of it."""
    lines = [f"Typical step: {step_us:.0f} us from one /clock to the next (median).", "",
             "| start us | end us | wall us | CPU us | node | event | steps |",
             "|---|---|---|---|---|---|---|"]
    for s in profile:
        name = f"{s.kind} {s.topic}" + (f" #{s.occurrence + 1}" if s.occurrence else "")
        lines.append(f"| {s.start_us:.0f} | {s.end_us:.0f} | {s.wall_us:.0f} | "
                     f"{s.cpu_us:.0f} | {s.node} | {name} | {s.steps} |")
    lines += ["", "Per node and step (medians of the per-step sums):", "",
              "| node | callbacks wall us | callbacks CPU us | publishes wall us | "
              "publishes CPU us |", "|---|---|---|---|---|"]
    for n in shares:
        lines.append(f"| {n.node} | {n.callback_wall_us:.0f} | {n.callback_cpu_us:.0f} | "
                     f"{n.publish_wall_us:.0f} | {n.publish_cpu_us:.0f} |")
    return "\n".join(lines) + "\n"


def plot_profile(profile: Sequence[StepEvent], step_us: float, path: Path, title: str) -> None:
    """PNG: one row per node; callbacks as bars (the CPU part dark), publishes as thin bars
    inside them, the median step length as a dashed line."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    nodes = [n for n in NODE_ORDER if any(s.node == n for s in profile)]
    nodes += sorted({s.node for s in profile} - set(nodes))
    row = {n: len(nodes) - 1 - i for i, n in enumerate(nodes)}
    fig, ax = plt.subplots(figsize=(11.0, 1.0 + 0.8 * len(nodes)))
    for s in profile:
        y = row[s.node]
        if s.kind == "callback":
            ax.barh(y, s.wall_us, left=s.start_us, height=0.6, color="tab:blue", alpha=0.35,
                    edgecolor="tab:blue")
            ax.barh(y, min(s.cpu_us, s.wall_us), left=s.start_us, height=0.6,
                    color="tab:blue", alpha=0.8)
            ax.text(s.start_us, y + 0.34, s.topic.rsplit("/", 1)[-1], fontsize=6,
                    rotation=30, ha="left", va="bottom")
        else:
            ax.barh(y - 0.2, s.wall_us, left=s.start_us, height=0.2, color="tab:orange",
                    alpha=0.5)
            ax.barh(y - 0.2, min(s.cpu_us, s.wall_us), left=s.start_us, height=0.2,
                    color="tab:orange")
    ax.axvline(step_us, color="k", linestyle="--", linewidth=1.0)
    ax.set_yticks(list(row.values()), list(row.keys()))
    ax.set_ylim(-0.7, len(nodes) - 0.1)
    ax.set_xlabel("time after the step's /clock publish [us] (medians over the steps)")
    ax.set_title(title, fontsize=10)
    handles = [plt.Rectangle((0, 0), 1, 1, color="tab:blue", alpha=0.8),
               plt.Rectangle((0, 0), 1, 1, color="tab:blue", alpha=0.35),
               plt.Rectangle((0, 0), 1, 1, color="tab:orange"),
               plt.Line2D([0], [0], color="k", linestyle="--")]
    ax.legend(handles, ["callback, CPU", "callback, waiting", "publish (CPU dark)",
                        "next step"], fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _missed_samples(path: Path) -> list[int] | None:
    """A realtime run's missed samples (their stamps [ns]; the plant's ``timing.csv`` beside
    the timeline, ``on_time`` 0), or None for a lockstep run or without the file."""
    timing, summary = path / "timing.csv", path / "run.json"
    if not (timing.is_file() and summary.is_file()):
        return None
    if json.loads(summary.read_text(encoding="utf-8")).get("mode") != "realtime":
        return None
    columns = read_timing(timing)
    return [round(t * 1e9) for t in columns["sample_time_s"][~columns["on_time"]].tolist()]


def write_report(path: Path, out_dir: Path | None = None, skip_steps: int = 20,
                 title: str = "") -> str:
    """Read the timeline under ``path``, write ``timeline.md`` and ``timeline.png`` into
    ``out_dir`` (default: ``path``); returns the markdown. For a realtime run (the plant's
    ``run.json`` and ``timing.csv`` in ``path``) it ends with :func:`format_late` of the
    missed samples."""
    events = read_timeline(path)
    profile = step_profile(events, skip_steps)
    step_us = step_length_us(events, skip_steps)
    text = format_profile(profile, node_shares(events, skip_steps), step_us)
    missed = _missed_samples(path)
    if missed is not None:
        still = still_us(events, skip_steps)
        text += "\n" + format_late(late_samples(events, missed, step_us, skip_steps, profile,
                                                 still), len(missed), float(np.median(still)))
    out = out_dir or path
    out.mkdir(parents=True, exist_ok=True)
    (out / "timeline.md").write_text(text, encoding="utf-8")
    plot_profile(profile, step_us, out / "timeline.png",
                 title or f"One step of the graph: {timeline_dir(path)}")
    return text
