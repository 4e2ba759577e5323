"""The plant simulator's ``timing.csv``: one row per sample of a graph run.

Written by :meth:`traction_control.nodes.timing.TimingStats.write_csv` with these columns:

* ``tick_s``: when the sample went out, from the first sample [s];
* ``interval_ms``: the time since the previous sample went out [ms] (NaN for the first);
* ``sample_time_s``: the sample's stamp, simulated time [s];
* ``on_time``: 1 when its command came before the next tick (lockstep: always), else 0;
* ``latency_ms``: from the sample going out to its command arriving [ms] (NaN: none came).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from traction_control.errors import TractionError

TIMING_COLUMNS = ("tick_s", "interval_ms", "sample_time_s", "on_time", "latency_ms")


def read_timing(path: Path) -> dict[str, np.ndarray]:
    """The columns of a ``timing.csv`` as arrays (``on_time`` as bool, the rest float).

    Raises:
        OSError: the file cannot be read.
        TractionError: its header is not :data:`TIMING_COLUMNS`, or a value is not a number.
    """
    with open(path, encoding="utf-8", newline="") as stream:
        rows = list(csv.reader(stream))
    if not rows or tuple(rows[0]) != TIMING_COLUMNS:
        raise TractionError(f"{path}: expected the columns {', '.join(TIMING_COLUMNS)}")
    body, width = rows[1:], len(TIMING_COLUMNS)
    malformed = TractionError(f"{path}: a row is not {width} numbers")
    if any(len(row) != width for row in body):
        raise malformed
    try:
        values = np.array(body, dtype=float).reshape(len(body), width)
    except ValueError:
        raise malformed from None
    columns = {name: values[:, i] for i, name in enumerate(TIMING_COLUMNS)}
    columns["on_time"] = columns["on_time"] == 1.0
    return columns
