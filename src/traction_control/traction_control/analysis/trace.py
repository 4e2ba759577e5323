"""A run's time series: one row per control step, columns named with their units."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from traction_control.errors import TractionError

COLUMNS = (
    "time_s",                 # time of the control step [s]
    "torque_driver_nm",       # driver request T_m,F,driver [N m]
    "torque_mod_nm",          # command T_m,F,mod [N m]
    "torque_actual_nm",       # motor torque T_m,F delivered (plant) [N m]
    "speed_mps",              # vehicle speed V (plant) [m/s]
    "speed_est_mps",          # V estimated from rear wheels + accelerometer [m/s]
    "position_m",             # travelled distance of the front axle (plant) [m]
    "position_est_m",         # estimated travelled distance [m]
    "accel_mps2",             # vehicle acceleration (plant) [m/s^2]
    "omega_fl_radps", "omega_fr_radps", "omega_rl_radps", "omega_rr_radps",  # [rad/s]
    "wheel_speed_fl_mps", "wheel_speed_fr_mps",  # omega R of the front wheels [m/s]
    "slip_fl", "slip_fr",     # slip ratio (9) of the plant [-]
    "sigma_ref_fl", "sigma_ref_fr",  # reference slip (18) at the true mu and load [-]
    "ctrl_sigma_ref_fl", "ctrl_sigma_ref_fr",  # reference the controller used now [-]
    "mu_fl", "mu_fr",         # true friction under the front wheels [-]
    "fz_fl_n", "fz_fr_n",     # true front vertical loads [N]
    "mode",                   # controller mode index (see traction_control.control.command.MODES)
    "solver_ok",              # 1 solved, 0 failed, -1 not run
    "solve_ms",               # solver wall time [ms]
)


class Trace:
    """Columns of equal length; build row by row, then freeze into arrays."""

    def __init__(self) -> None:
        self._rows: list[tuple[float, ...]] = []
        self._arrays: dict[str, np.ndarray] | None = None

    def append(self, **values: float) -> None:
        """Add one row; every column of :data:`COLUMNS` must be given."""
        try:
            self._rows.append(tuple([float(values[c]) for c in COLUMNS]))
        except KeyError:
            raise TractionError(f"trace row misses {sorted(set(COLUMNS) - set(values))}") from None
        self._arrays = None

    def add_values(self, values: Sequence[float]) -> None:
        """Add one row from its values in the order of :data:`COLUMNS`."""
        if len(values) != len(COLUMNS):
            raise TractionError(f"trace row of {len(values)} values for {len(COLUMNS)} columns")
        self._rows.append(tuple(map(float, values)))
        self._arrays = None

    def __len__(self) -> int:
        return len(self._rows) if self._arrays is None else len(self._arrays["time_s"])

    def __getitem__(self, column: str) -> np.ndarray:
        return self.arrays()[column]

    def arrays(self) -> dict[str, np.ndarray]:
        """All columns as arrays."""
        if self._arrays is None:
            data = np.array(self._rows, dtype=float).reshape(-1, len(COLUMNS))
            self._arrays = {c: data[:, i] for i, c in enumerate(COLUMNS)}
        return self._arrays

    def write_csv(self, path: Path) -> None:
        """Write as CSV with a header row (full double precision)."""
        arrays = self.arrays()
        with open(path, "w", newline="", encoding="utf-8") as stream:
            writer = csv.writer(stream)
            writer.writerow(COLUMNS)
            for i in range(len(self)):
                writer.writerow([repr(float(arrays[c][i])) for c in COLUMNS])

    @classmethod
    def read_csv(cls, path: Path) -> "Trace":
        """Read a CSV written by :meth:`write_csv`."""
        trace = cls()
        with open(path, newline="", encoding="utf-8") as stream:
            reader = csv.DictReader(stream)
            if reader.fieldnames is None or set(COLUMNS) - set(reader.fieldnames):
                raise TractionError(f"{path}: not a trace (columns {reader.fieldnames})")
            for row in reader:
                trace.append(**{c: float(row[c]) for c in COLUMNS})
        return trace

    @classmethod
    def from_rows(cls, rows: Iterable[dict[str, float]]) -> "Trace":
        """Build from dictionaries."""
        trace = cls()
        for row in rows:
            trace.append(**row)
        return trace
