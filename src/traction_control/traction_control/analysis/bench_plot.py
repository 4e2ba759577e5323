"""``bench.png``: what ``traction bench`` measured, drawn against the goals.

Four panels: at each preset the distribution of every solver's step time (the share of
steps at most that long, on a log axis), the closed loop's single runs (in process, the
lockstep graph's floor, the lockstep graph, composed), and the realtime graph's latency per
sample with its deadline misses.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np
from matplotlib.axes import Axes
from matplotlib.ticker import FuncFormatter

from traction_control.analysis.plots import plt

SOLVER_STYLES = {"fast": ("fast (default)", "tab:red"),
                 "fast_in_caller": ("fast, in the caller", "tab:orange"),
                 "fast_rollout": ("fast, rollout", "tab:purple"),
                 "fast_hpipm": ("fast on HPIPM", "tab:blue"),
                 "reference": ("IPOPT (reference)", "k")}
LOOPS = (("inprocess", "in process"), ("lockstep_floor", "lockstep floor"),
         ("lockstep", "lockstep graph"), ("lockstep_composed", "lockstep, composed"))
LOOP_GOALS = {"inprocess": "closed_loop.inprocess_realtime_factor",
              "lockstep": "closed_loop.lockstep_realtime_factor"}


def share_at_most(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The empirical distribution: ``values`` sorted, and the share of them at most each."""
    x = np.sort(np.asarray(values, dtype=float))
    return x, np.arange(1, x.size + 1) / max(x.size, 1)


def loop_runs(closed_loop: Mapping[str, Any]) -> list[tuple[str, str, list[float]]]:
    """(key, label, single-run realtime factors) of each loop of :data:`LOOPS` measured."""
    return [(key, label, list(closed_loop[f"{key}_realtime_factors"])) for key, label in LOOPS
            if closed_loop.get(f"{key}_realtime_factors")]


def plot_bench(bench: Mapping[str, Any], step_times_ms: Mapping[str, Mapping[str, np.ndarray]],
               goals: Mapping[str, tuple[str, float]], path: Path,
               timing: Mapping[str, np.ndarray] | None = None) -> None:
    """Write ``bench.png``.

    Args:
        bench: the bench's results (``bench.json``).
        step_times_ms: per preset and solver entry, every timed step [ms].
        goals: the bench's goals (:data:`traction_control.analysis.bench.GOALS`).
        timing: the realtime graph run's ``timing.csv`` columns
            (:func:`traction_control.analysis.timing_csv.read_timing`), or None when the
            graph did not run.
    """
    fig, axes = plt.subplots(2, 2, figsize=(12.0, 8.5))
    for ax, preset in zip(axes[0], ("simulation", "experiment"), strict=True):
        for name, times in step_times_ms.get(preset, {}).items():
            label, color = SOLVER_STYLES.get(name, (name, None))
            x, share = share_at_most(times)
            ax.step(x, share, where="post", color=color, label=label)
        if preset == "simulation":
            for key, text in (("median", "median goal"), ("p99", "p99 goal")):
                target = goals[f"simulation.fast.step_ms.{key}"][1]
                ax.axvline(target, color="tab:green", linestyle="--", linewidth=1.0)
                ax.text(target, 0.02, f" {text} {target:g} ms", color="tab:green",
                        rotation=90, va="bottom", fontsize=7)
        ax.set_xscale("log")
        ax.set_xlabel("controller step (preparation + feedback) [ms]")
        ax.set_ylabel("share of the steps at most that long [-]")
        ax.set_title(f"{preset} preset: step-mu, {bench.get('configuration', 'preview')}")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    _plot_loops(axes[1][0], bench.get("closed_loop", {}), goals)
    _plot_realtime(axes[1][1], bench.get("realtime"), timing)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_loops(ax: Axes, closed_loop: Mapping[str, Any],
                goals: Mapping[str, tuple[str, float]]) -> None:
    runs = loop_runs(closed_loop)
    for i, (key, _, factors) in enumerate(runs):
        ax.plot(np.full(len(factors), i), factors, "o", color="tab:blue", alpha=0.6)
        ax.plot([i - 0.25, i + 0.25], [np.median(factors)] * 2, color="k", linewidth=2.0)
        if key in LOOP_GOALS:
            target = goals[LOOP_GOALS[key]][1]
            ax.plot([i - 0.4, i + 0.4], [target] * 2, "--", color="tab:green")
            ax.text(i + 0.42, target, f"goal {target:g}x", color="tab:green", fontsize=7,
                    va="center")
    ax.set_xticks(range(len(runs)), [label for _, label, _ in runs], fontsize=8)
    ax.set_xlim(-0.6, max(len(runs), 1) - 0.2)
    ax.set_yscale("log")
    plain = FuncFormatter(lambda value, _: f"{value:g}")
    ax.yaxis.set_major_formatter(plain)
    ax.yaxis.set_minor_formatter(plain)
    ax.set_ylabel("simulated s per wall s [-]")
    ax.set_title("closed loop, simulation preset: single runs (bar: median)")
    ax.grid(True, which="both", axis="y", alpha=0.3)


def _plot_realtime(ax: Axes, realtime: Mapping[str, Any] | None,
                   timing: Mapping[str, np.ndarray] | None) -> None:
    if timing is None or realtime is None:
        ax.text(0.5, 0.5, "the realtime graph did not run", ha="center", va="center",
                transform=ax.transAxes)
        ax.set_axis_off()
        return
    ticks, latency, on_time = timing["tick_s"], timing["latency_ms"], timing["on_time"]
    period_ms = 1e3 / float(realtime["rate_hz"])
    ax.plot(ticks, latency, ".", markersize=1.5, color="tab:blue", label="latency")
    missed, unanswered_ms = ~on_time, 2.0 * period_ms  # never answered: drawn on top
    shown = np.where(np.isnan(latency), unanswered_ms, latency)
    ax.plot(ticks[missed], shown[missed], "x", color="tab:red",
            label=f"deadline miss ({int(np.count_nonzero(missed))}; never answered: at "
                  f"{unanswered_ms:g} ms)")
    ax.axhline(period_ms, color="tab:green", linestyle="--", linewidth=1.0,
               label=f"period {period_ms:g} ms")
    ax.set_ylim(0.0, 2.6 * period_ms)  # the legend above the never-answered row
    ax.set_xlabel("wall time since the first sample [s]")
    ax.set_ylabel("sensor sample to torque command [ms]")
    ax.set_title(f"realtime graph at {float(realtime['rate_hz']):g} Hz, as the machine comes")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", ncol=3)

