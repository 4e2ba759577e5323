"""The service's friction store: one SQLite file, WAL mode, every acceptance committed.

Tables (``store_version`` 1):

- ``meta(key, value)``: ``store_version``, ``cell_m`` (fixed at creation: a store made
  with one cell size refuses another), ``update_seq`` (the counter carried by maps and
  updates; it survives restarts, so clients never see it go back).
- ``cells(road, side, idx, mu, weight, w_at_s, n_obs, last_obs_s, valid_until_s)``:
  the fused state of :class:`traction_control.cloud.fusion.Cell`, side 0 left, 1 right.
- ``observations(...)``: every accepted observation, as received (the audit log; the
  map can be recomputed from it).
- ``vehicles(vehicle_id, last_seq, last_stamp_s)``: the replay guard.

An observation is accepted by one transaction (replay check, log row, cells, counter)
that is committed with ``synchronous=FULL`` before the caller counts or acknowledges
it, so a process killed at any point loses no accepted observation and leaves no half
update behind.
"""

from __future__ import annotations

import dataclasses
import math
import sqlite3
import threading
from pathlib import Path

from traction_control.cloud import fusion
from traction_control.cloud.errors import PayloadError, StoreError
from traction_control.cloud.fusion import Cell, FusionParams
from traction_control.cloud.schema import Observation, SideRun

STORE_VERSION = 1
SIDE_INDEX = {"left": (0,), "right": (1,), "both": (0, 1)}

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS cells (
    road TEXT NOT NULL, side INTEGER NOT NULL, idx INTEGER NOT NULL,
    mu REAL NOT NULL, weight REAL NOT NULL, w_at_s REAL NOT NULL,
    n_obs INTEGER NOT NULL, last_obs_s REAL NOT NULL, valid_until_s REAL NOT NULL,
    PRIMARY KEY (road, side, idx)) WITHOUT ROWID;
CREATE INDEX IF NOT EXISTS cells_valid ON cells (valid_until_s);
CREATE TABLE IF NOT EXISTS observations (
    id INTEGER PRIMARY KEY AUTOINCREMENT, vehicle_id TEXT NOT NULL, seq INTEGER NOT NULL,
    stamp_s REAL NOT NULL, road TEXT NOT NULL, start_m REAL NOT NULL, end_m REAL NOT NULL,
    side TEXT NOT NULL, mu REAL NOT NULL, confidence REAL NOT NULL, received_s REAL NOT NULL);
CREATE TABLE IF NOT EXISTS vehicles (
    vehicle_id TEXT PRIMARY KEY, last_seq INTEGER NOT NULL, last_stamp_s REAL NOT NULL);
"""


@dataclasses.dataclass(frozen=True)
class Accepted:
    """What one committed observation changed.

    Attributes:
        update_seq: the store's update counter after the commit [-].
        road: the road.
        start_m, end_m: cell-aligned range of the changed cells [m].
    """

    update_seq: int
    road: str
    start_m: float
    end_m: float


class FrictionStore:
    """Cells, observation log and replay guard in one SQLite file.

    Args:
        path: the database file (created with its parent directory if missing);
            ``":memory:"`` for a throw-away store.
        params: fusion parameters; ``params.cell_m`` must match the store's.

    Raises:
        StoreError: the file is not a store of this version or has another cell size.
    """

    def __init__(self, path: str | Path, params: FusionParams) -> None:
        self.params = params
        self.path = str(path)
        if self.path != ":memory:":
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        try:
            self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=FULL")
            self._db.executescript(_SCHEMA)
            self._init_meta()
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"friction store {self.path}: {exc}") from None

    def _init_meta(self) -> None:
        meta = dict(self._db.execute("SELECT key, value FROM meta").fetchall())
        if not meta:
            self._db.execute("BEGIN IMMEDIATE")
            self._db.executemany("INSERT INTO meta VALUES (?, ?)", [
                ("store_version", str(STORE_VERSION)), ("cell_m", repr(self.params.cell_m)),
                ("update_seq", "0")])
            self._db.execute("COMMIT")
            return
        if meta.get("store_version") != str(STORE_VERSION):
            raise StoreError(f"friction store {self.path}: store_version "
                             f"{meta.get('store_version')}, expected {STORE_VERSION}")
        if float(meta.get("cell_m", "nan")) != self.params.cell_m:
            raise StoreError(f"friction store {self.path}: made with cell_m={meta.get('cell_m')}"
                             f" m, asked for {self.params.cell_m} m (use a new file)")

    def close(self) -> None:
        """Close the database (committed data is already on disk)."""
        with self._lock:
            self._db.close()

    def update_seq(self) -> int:
        """The current update counter [-]."""
        with self._lock:
            row = self._db.execute("SELECT value FROM meta WHERE key='update_seq'").fetchone()
        return int(row[0])

    def last_seq(self, vehicle_id: str) -> int | None:
        """The last accepted sequence number of a vehicle, or None."""
        with self._lock:
            row = self._db.execute("SELECT last_seq FROM vehicles WHERE vehicle_id=?",
                                   (vehicle_id,)).fetchone()
        return None if row is None else int(row[0])

    def accepted_count(self) -> int:
        """Number of observations ever accepted (rows of the log)."""
        with self._lock:
            return int(self._db.execute("SELECT COUNT(*) FROM observations").fetchone()[0])

    def cell_count(self) -> int:
        """Number of stored cells (both sides, every road)."""
        with self._lock:
            return int(self._db.execute("SELECT COUNT(*) FROM cells").fetchone()[0])

    def accept(self, obs: Observation, now_s: float) -> Accepted:
        """Fuse one checked observation and commit it, or refuse it as a replay.

        Args:
            obs: a parsed, fresh observation.
            now_s: receipt time [s, UNIX].

        Raises:
            PayloadError: ``replayed`` when ``obs.seq`` is not above the vehicle's last.
        """
        p = self.params
        indices = fusion.cell_range(obs.start_m, obs.end_m, p.cell_m)
        with self._lock:
            db = self._db
            db.execute("BEGIN IMMEDIATE")
            try:
                row = db.execute("SELECT last_seq FROM vehicles WHERE vehicle_id=?",
                                 (obs.vehicle_id,)).fetchone()
                if row is not None and obs.seq <= int(row[0]):
                    raise PayloadError("replayed", f"observation of {obs.vehicle_id} seq "
                                       f"{obs.seq} is not above the last accepted {row[0]}")
                db.execute("INSERT INTO vehicles VALUES (?, ?, ?) ON CONFLICT(vehicle_id) DO "
                           "UPDATE SET last_seq=excluded.last_seq, "
                           "last_stamp_s=excluded.last_stamp_s",
                           (obs.vehicle_id, obs.seq, obs.stamp_s))
                db.execute("INSERT INTO observations (vehicle_id, seq, stamp_s, road, start_m, "
                           "end_m, side, mu, confidence, received_s) VALUES "
                           "(?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                           (obs.vehicle_id, obs.seq, obs.stamp_s, obs.road, obs.start_m,
                            obs.end_m, obs.side, obs.mu, obs.confidence, now_s))
                for side in SIDE_INDEX[obs.side]:
                    for idx in indices:
                        ov = fusion.overlap(idx, obs.start_m, obs.end_m, p.cell_m)
                        w = fusion.observation_weight(obs.confidence, obs.stamp_s, now_s, ov, p)
                        if w <= 0.0:
                            continue
                        old = self._cell(obs.road, side, idx)
                        new = fusion.fuse(old, mu=obs.mu, weight=w, stamp_s=obs.stamp_s,
                                          now_s=now_s, params=p)
                        db.execute("INSERT OR REPLACE INTO cells VALUES (?,?,?,?,?,?,?,?,?)",
                                   (obs.road, side, idx, new.mu, new.weight, new.w_at_s,
                                    new.n_obs, new.last_obs_s, fusion.valid_until(new, p)))
                db.execute("UPDATE meta SET value=CAST(value AS INTEGER)+1 "
                           "WHERE key='update_seq'")
                seq = int(db.execute("SELECT value FROM meta WHERE key='update_seq'")
                          .fetchone()[0])
                db.execute("COMMIT")
            except BaseException:
                db.execute("ROLLBACK")
                raise
        return Accepted(update_seq=seq, road=obs.road, start_m=indices.start * p.cell_m,
                        end_m=indices.stop * p.cell_m)

    def _cell(self, road: str, side: int, idx: int) -> Cell | None:
        row = self._db.execute("SELECT mu, weight, w_at_s, n_obs, last_obs_s FROM cells "
                               "WHERE road=? AND side=? AND idx=?", (road, side, idx)).fetchone()
        if row is None:
            return None
        return Cell(mu=row[0], weight=row[1], w_at_s=row[2], n_obs=row[3], last_obs_s=row[4])

    def runs(self, road: str, start_m: float, end_m: float,
             now_s: float) -> tuple[tuple[SideRun, ...], tuple[SideRun, ...]]:
        """Runs of equal cells per side on [start_m, end_m), decayed to ``now_s``.

        Cells whose decayed weight is below ``w_min`` are left out (forgotten). Adjacent
        cells merge into one run when their mu agree to 0.001 and their confidence to
        0.01; a run reports the smallest confidence, ``n_obs``, ``last_obs_s`` and
        ``valid_until_s`` of its cells. Run edges are clipped to [start_m, end_m].
        """
        p = self.params
        i0 = math.floor(start_m / p.cell_m + 1e-9)
        i1 = math.ceil(end_m / p.cell_m - 1e-9)
        with self._lock:
            rows = self._db.execute(
                "SELECT side, idx, mu, weight, w_at_s, n_obs, last_obs_s, valid_until_s "
                "FROM cells WHERE road=? AND idx>=? AND idx<? ORDER BY side, idx",
                (road, i0, i1)).fetchall()
        out: list[list[SideRun]] = [[], []]
        last_idx = [-2, -2]
        for side, idx, mu, weight, w_at_s, n_obs, last_obs_s, until in rows:
            cell = Cell(mu=mu, weight=weight, w_at_s=w_at_s, n_obs=n_obs, last_obs_s=last_obs_s)
            w = fusion.decayed_weight(cell, now_s, p)
            if w < p.w_min:
                continue
            run = SideRun(start_m=max(idx * p.cell_m, start_m),
                          end_m=min((idx + 1) * p.cell_m, end_m), mu=round(mu, 3),
                          confidence=round(fusion.confidence(w), 4), n_obs=n_obs,
                          last_obs_s=last_obs_s, valid_until_s=until)
            runs = out[side]
            if runs and last_idx[side] == idx - 1 and runs[-1].mu == run.mu \
                    and abs(runs[-1].confidence - run.confidence) <= 0.01:
                prev = runs[-1]
                runs[-1] = SideRun(start_m=prev.start_m, end_m=run.end_m, mu=prev.mu,
                                   confidence=min(prev.confidence, run.confidence),
                                   n_obs=min(prev.n_obs, run.n_obs),
                                   last_obs_s=min(prev.last_obs_s, run.last_obs_s),
                                   valid_until_s=min(prev.valid_until_s, run.valid_until_s))
            else:
                runs.append(run)
            last_idx[side] = idx
        return tuple(out[0]), tuple(out[1])

    def prune(self, now_s: float) -> int:
        """Delete forgotten cells (``valid_until_s < now_s``); returns how many."""
        with self._lock:
            cur = self._db.execute("DELETE FROM cells WHERE valid_until_s < ?", (now_s,))
            return int(cur.rowcount)
