"""Recorded outputs of a part of the graph against a re-run's: differences per field, plots.

Messages are matched by the sample they were computed for (:func:`.messages.step_stamp_ns`).
Every numeric field is compared (scalars, arrays, nested messages), except what differs by
nature between two runs: headers, stamps, sequence counters and wall-clock solve times.
NaN equals NaN (e.g. ``ControllerDebug.cost``, never computed).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from traction_control.bags.messages import NS_PER_S
from traction_control.nodes import topics

SKIPPED_FIELDS = ("header", "sequence", "source_stamp", "solve_time", "stamp", "issued")
NUMERIC = ("double", "float", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64",
           "uint64", "boolean", "octet")
# The field plotted per topic (recorded and re-run against time).
PLOTTED = {topics.TORQUE_COMMAND: "torque_mod", topics.VEHICLE_STATE: "speed",
           topics.FRICTION_PREVIEW: "sigma_ref_now_right",
           topics.PREDICTED_STATE: "torque"}


def numeric_fields(msg: Any, prefix: str = "") -> dict[str, np.ndarray]:
    """Every compared field of a message as a flat float array, by dotted name."""
    out: dict[str, np.ndarray] = {}
    for name, kind in msg.get_fields_and_field_types().items():
        if name in SKIPPED_FIELDS:
            continue
        value = getattr(msg, name)
        base = kind.split("<")[-1].split("[")[0].rstrip(">")
        key = f"{prefix}{name}"
        if base in NUMERIC:
            out[key] = np.asarray(value, dtype=float).ravel()
        elif "/" in base and not isinstance(value, (list, tuple, str)):
            out.update(numeric_fields(value, f"{key}."))
    return out


def _difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a - b| elementwise, 0 where both are NaN, inf where only one is or sizes differ."""
    if a.shape != b.shape:
        return np.array([math.inf])
    both_nan = np.isnan(a) & np.isnan(b)
    with np.errstate(invalid="ignore"):
        diff = np.abs(a - b)
    diff[both_nan] = 0.0
    diff[np.isnan(diff)] = math.inf
    return diff


def compare_topic(recorded: Mapping[int, Any], rerun: Mapping[int, Any]) -> dict[str, Any]:
    """Field differences between two sets of messages keyed by sample stamp [ns].

    Returns:
        ``steps_recorded``, ``steps_rerun``, ``steps_compared``, ``missing_in_rerun`` (count),
        ``identical_steps`` (every field equal), and per field ``max_abs``, ``median_abs``,
        ``differing_steps``.
    """
    common = sorted(set(recorded) & set(rerun))
    fields: dict[str, list[float]] = {}
    identical = 0
    for key in common:
        a, b = numeric_fields(recorded[key]), numeric_fields(rerun[key])
        same = True
        for name in sorted(set(a) | set(b)):
            diff = _difference(a.get(name, np.array([math.nan])), b.get(name, np.array([])))
            worst = float(diff.max()) if diff.size else 0.0
            fields.setdefault(name, []).append(worst)
            same &= worst == 0.0
        identical += same
    return {"steps_recorded": len(recorded), "steps_rerun": len(rerun),
            "steps_compared": len(common),
            "missing_in_rerun": len(set(recorded) - set(rerun)),
            "identical_steps": identical,
            "fields": {name: {"max_abs": float(np.max(v)), "median_abs": float(np.median(v)),
                              "differing_steps": int(np.count_nonzero(np.asarray(v)))}
                       for name, v in fields.items()}}


def compare_outputs(recorded: Mapping[str, Mapping[int, Any]],
                    rerun: Mapping[str, Mapping[int, Any]]) -> dict[str, dict[str, Any]]:
    """:func:`compare_topic` for every topic that was recorded or re-run."""
    return {topic: compare_topic(recorded.get(topic, {}), rerun.get(topic, {}))
            for topic in sorted(set(recorded) | set(rerun))}


def write_comparison(out_dir: Path, comparison: dict[str, dict[str, Any]],
                     recorded: Mapping[str, Mapping[int, Any]],
                     rerun: Mapping[str, Mapping[int, Any]], *, title: str,
                     notes: list[str]) -> None:
    """Write ``compare.json``, ``compare.md`` and ``compare.png`` into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / "compare.json", "w", encoding="utf-8") as stream:
        json.dump({"title": title, "notes": notes, "topics": comparison}, stream, indent=2,
                  default=lambda v: None)
    lines = [f"# {title}", ""] + [f"- {n}" for n in notes] + ([""] if notes else [])
    for topic, result in comparison.items():
        lines += [f"## {topic}", "",
                  f"{result['steps_compared']} steps compared ({result['steps_recorded']} "
                  f"recorded, {result['steps_rerun']} re-run, {result['missing_in_rerun']} "
                  f"missing in the re-run); {result['identical_steps']} identical in every "
                  "field.", "", "| field | max abs. difference | median abs. difference | "
                  "steps differing |", "|---|---|---|---|"]
        for name, f in result["fields"].items():
            lines.append(f"| {name} | {f['max_abs']:.6g} | {f['median_abs']:.6g} | "
                         f"{f['differing_steps']} |")
        lines.append("")
    (out_dir / "compare.md").write_text("\n".join(lines), encoding="utf-8")
    _plot(out_dir / "compare.png", recorded, rerun, title)


def _plot(path: Path, recorded: Mapping[str, Mapping[int, Any]],
          rerun: Mapping[str, Mapping[int, Any]], title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = [t for t in PLOTTED if recorded.get(t) or rerun.get(t)]
    if not shown:
        return
    fig, axes = plt.subplots(len(shown), 2, figsize=(11, 2.6 * len(shown)), squeeze=False)
    for row, topic in enumerate(shown):
        field = PLOTTED[topic]
        for label, data, style in (("recorded", recorded.get(topic, {}), "-"),
                                   ("re-run", rerun.get(topic, {}), "--")):
            keys = sorted(data)
            axes[row][0].plot([k / NS_PER_S for k in keys],
                              [float(getattr(data[k], field)) for k in keys], style, label=label)
        common = sorted(set(recorded.get(topic, {})) & set(rerun.get(topic, {})))
        axes[row][1].plot([k / NS_PER_S for k in common],
                          [float(getattr(rerun[topic][k], field))
                           - float(getattr(recorded[topic][k], field)) for k in common])
        axes[row][0].set_ylabel(f"{topic}\n{field}")
        axes[row][1].set_ylabel("re-run - recorded")
        axes[row][0].legend(loc="best", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("sample time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
