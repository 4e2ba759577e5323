"""``bench.png``: the distributions and runs it draws, and the file written with and without
the realtime graph."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from traction_control.analysis.bench import GOALS
from traction_control.analysis.bench_plot import loop_runs, plot_bench, share_at_most

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_the_distribution_is_the_share_of_steps_at_most_each_time() -> None:
    x, share = share_at_most(np.array([0.3, 0.1, 0.2, 0.2]))
    assert x.tolist() == [0.1, 0.2, 0.2, 0.3]
    assert share.tolist() == [0.25, 0.5, 0.75, 1.0]
    x, share = share_at_most(np.array([]))
    assert x.size == 0 and share.size == 0


def test_the_loops_drawn_are_those_measured_in_their_order() -> None:
    closed_loop = {"inprocess_realtime_factors": [21.0, 19.5],
                   "lockstep_realtime_factors": [2.1, 1.9, 2.2],
                   "lockstep_composed_realtime_factors": [], "lockstep_realtime_factor": 2.1}
    assert loop_runs(closed_loop) == [("inprocess", "in process", [21.0, 19.5]),
                                      ("lockstep", "lockstep graph", [2.1, 1.9, 2.2])]


def test_the_figure_is_written_with_and_without_the_realtime_graph(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    times = {preset: {"fast": rng.lognormal(-2.3, 0.3, 500),
                      "reference": rng.lognormal(3.6, 0.3, 500)}
             for preset in ("simulation", "experiment")}
    bench = {"configuration": "preview",
             "closed_loop": {"inprocess_realtime_factors": [21.0, 19.5, 22.0],
                             "lockstep_floor_realtime_factors": [3.8, 3.9, 3.7],
                             "lockstep_realtime_factors": [2.1, 1.9, 2.2]},
             "realtime": {"rate_hz": 200.0, "deadline_misses": 2}}
    n = 400
    timing = {"tick_s": 0.005 * np.arange(n), "latency_ms": np.full(n, 1.5),
              "on_time": np.ones(n, dtype=bool)}
    timing["on_time"][[100, 300]] = False
    timing["latency_ms"][300] = np.nan  # never answered
    plot_bench(bench, times, GOALS, tmp_path / "with.png", timing)
    plot_bench(dict(bench, realtime=None), times, GOALS, tmp_path / "without.png", None)
    for name in ("with.png", "without.png"):
        data = (tmp_path / name).read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 20_000, name
