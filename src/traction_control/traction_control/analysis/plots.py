"""Figures as PNG: the paper's Fig. 3 style run plots and the Fig. 5-7 sweep plots."""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
import numpy as np  # noqa: E402

from traction_control.analysis.metrics import MIN_SPEED_MPS, friction_step_index  # noqa: E402
from traction_control.analysis.trace import Trace  # noqa: E402

COLORS = {"passive": "tab:gray", "nmpc": "tab:blue", "preview": "tab:red",
          "preview-nocomp": "tab:orange"}
LABELS = {"passive": "Passive", "nmpc": "NMPC", "preview": "Pre-NMPC",
          "preview-nocomp": "Pre-NMPC w/o comp"}


def _moving(trace: Trace, column: str) -> np.ndarray:
    """``column`` where V >= MIN_SPEED_MPS, NaN (not drawn) where the slip ratio is ill-defined."""
    return np.where(trace["speed_mps"] >= MIN_SPEED_MPS, trace[column], np.nan)


def _slip_limits(traces: Sequence[Trace]) -> tuple[float, float]:
    """The slip axis: traction's -0.05 to 1, reaching down to a braking run's lowest slip."""
    lowest = min((float(np.nanmin(_moving(tr, "slip_fr"), initial=0.0)) for tr in traces),
                 default=0.0)
    return max(min(-0.05, lowest - 0.05), -1.05), 1.0


def _mark_step(ax: Axes, trace: Trace) -> None:
    step = friction_step_index(trace)
    if step is not None:
        ax.axvline(trace["time_s"][step], color="k", linestyle=":", linewidth=1.0)


def plot_runs(traces: Mapping[str, Trace], path: Path, title: str) -> None:
    """Fig. 3 style: torques; V and omega_FR R; sigma_FR with reference; step marked.

    Args:
        traces: trace per configuration name (one or several on the same axes).
    """
    fig, axes = plt.subplots(3, 1, figsize=(8.0, 9.0), sharex=True)
    first = next(iter(traces.values()))
    axes[0].plot(first["time_s"], first["torque_driver_nm"], color="k", linewidth=1.0,
                 label="$T_{m,F,driver}$")
    for name, tr in traces.items():
        c, lab = COLORS.get(name, None), LABELS.get(name, name)
        t = tr["time_s"]
        if name != "passive":
            axes[0].plot(t, tr["torque_mod_nm"], "--", color=c, linewidth=1.0,
                         label=f"{lab} $T_{{m,F,mod}}$")
        axes[0].plot(t, tr["torque_actual_nm"], color=c, linewidth=1.5, label=f"{lab} $T_{{m,F}}$")
        axes[1].plot(t, tr["wheel_speed_fr_mps"] * 3.6, color=c, linewidth=1.5,
                     label=f"{lab} $\\omega_{{FR}} R_F$")
        axes[1].plot(t, tr["speed_mps"] * 3.6, ":", color=c, linewidth=1.5, label=f"{lab} $V$")
        axes[2].plot(t, _moving(tr, "slip_fr"), color=c, linewidth=1.5,
                     label=f"{lab} $\\sigma_{{x,FR}}$")
    axes[2].plot(first["time_s"], first["sigma_ref_fr"], color="k", linestyle="--", linewidth=1.0,
                 label="$\\sigma_{x,ref,FR}$")
    axes[0].set_ylabel("motor torque [N m]")
    axes[1].set_ylabel("speed [km/h]")
    axes[2].set_ylabel(f"slip ratio FR [-]\n(shown where V >= {MIN_SPEED_MPS:g} m/s)")
    axes[2].set_xlabel("time [s]")
    axes[2].set_ylim(*_slip_limits(list(traces.values())))
    for ax in axes:
        _mark_step(ax, first)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_estimation(trace: Trace, path: Path, title: str) -> None:
    """The estimator's errors over the run: V and S as estimated less the plant's [m/s, m]
    (dead reckoning's drift, or what GNSS fixes leave of it)."""
    fig, axes = plt.subplots(2, 1, figsize=(8.0, 5.5), sharex=True)
    t = trace["time_s"]
    axes[0].plot(t, trace["speed_est_mps"] - trace["speed_mps"], linewidth=1.0)
    axes[1].plot(t, trace["position_est_m"] - trace["position_m"], linewidth=1.0)
    axes[0].set_ylabel("V estimated - true [m/s]")
    axes[1].set_ylabel("S estimated - true [m]")
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.axhline(0.0, color="k", linewidth=0.5)
        ax.grid(True, alpha=0.3)
    axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_family(traces: Sequence[tuple[str, Trace]], path: Path, title: str,
                linestyles: Sequence[str] | None = None) -> None:
    """Fig. 5/6 style: T_mod, T_m and sigma_FR for a family of cases (one label each)."""
    fig, axes = plt.subplots(2, 1, figsize=(7.0, 6.5), sharex=True)
    cmap = plt.get_cmap("viridis")
    for i, (label, tr) in enumerate(traces):
        c = cmap(i / max(len(traces) - 1, 1))
        ls = linestyles[i] if linestyles else "-"
        t = tr["time_s"]
        axes[0].plot(t, tr["torque_mod_nm"], ls, color=c, linewidth=0.8, alpha=0.6)
        axes[0].plot(t, tr["torque_actual_nm"], ls, color=c, linewidth=1.6, label=label)
        axes[1].plot(t, _moving(tr, "slip_fr"), ls, color=c, linewidth=1.4, label=label)
    if traces:
        axes[0].plot(traces[0][1]["time_s"], traces[0][1]["torque_driver_nm"], "k", linewidth=0.8,
                     label="$T_{m,F,driver}$")
        axes[1].plot(traces[0][1]["time_s"], traces[0][1]["sigma_ref_fr"], "k--", linewidth=0.8,
                     label="$\\sigma_{x,ref,FR}$")
        for ax in axes:
            _mark_step(ax, traces[0][1])
    axes[0].set_ylabel("torque [N m]\n(thin: $T_{m,F,mod}$, thick: $T_{m,F}$)")
    axes[1].set_ylabel("slip ratio FR [-]")
    axes[1].set_xlabel("time [s]")
    axes[1].set_ylim(*_slip_limits([tr for _, tr in traces]))
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_summary(rows: Sequence[Mapping[str, float | str]], path: Path) -> None:
    """Fig. 7 style: peak and RMSE of sigma_FR against tau, one line per delay and controller."""
    controllers = ["nmpc", "preview-nocomp", "preview"]
    delays = sorted({float(r["delay_s"]) for r in rows})
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 4.5))
    styles = ["-", "--", "-.", ":"]
    for ctrl in controllers:
        for di, delay in enumerate(delays):
            sel = sorted((r for r in rows
                          if r["controller"] == ctrl and float(r["delay_s"]) == delay),
                         key=lambda r: float(r["tau_s"]))
            if not sel:
                continue
            tau = np.array([float(r["tau_s"]) for r in sel]) * 1e3
            for ax, key in zip(axes, ("peak_slip_fr", "rmse_slip_fr"), strict=True):
                ax.plot(tau, [float(r[key]) for r in sel], styles[di % 4], marker="o",
                        color=COLORS[ctrl], label=f"{LABELS[ctrl]}, delay {delay * 1e3:.0f} ms")
    axes[0].set_ylabel("peak $\\sigma_{x,FR}$ [-]")
    axes[1].set_ylabel("RMSE $\\sigma_{x,FR}$ [-]")
    for ax in axes:
        ax.set_xlabel("powertrain time constant $\\tau$ [ms]")
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
    axes[1].legend(fontsize=6, ncol=1, loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
