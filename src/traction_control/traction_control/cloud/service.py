"""The cloud friction service: fuses vehicles' observations and serves signed maps.

The service runs inside one Zenoh session (a router by default, so vehicles connect to
it directly, and other routers can mesh with it). For each road it serves (all roads
when ``roads`` is empty) it declares:

- a subscriber on ``traction/friction/<road>/obs/*``: fire-and-forget observations;
- a queryable on the same keys: an observation sent as query payload is answered with
  ``{"accepted": true, "update_seq": n}`` or ``{"accepted": false, "reason": ...}``
  once it is committed (or refused);
- a queryable on ``traction/friction/<road>/map``: selector parameters ``start_m`` and
  ``end_m`` [m] (``end_m - start_m`` at most ``max_query_span_m``) give the range; the
  reply is a signed map body (:mod:`traction_control.cloud.schema`); a bad request gets
  an error reply ``{"reason": ..., "detail": ...}``;
- after every accepted observation, a signed update on
  ``traction/friction/<road>/updates`` with the new state of the changed cells.

Refused payloads are logged (the first 20 of each reason, then every 100th) and
counted per reason; the counters and the store's totals are served on
``traction/service/<service_id>/stats``. Nothing a vehicle sends can stop the service:
every handler catches :class:`PayloadError` and keeps serving.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import sqlite3
import threading
import time
from typing import Any, Callable

import zenoh

from traction_control.cloud import keys
from traction_control.cloud.errors import CloudConfigError, PayloadError
from traction_control.cloud.schema import (MAX_DISTANCE_M, MAX_MAP_SPAN_M, REFUSAL_REASONS,
                                           MapBody, check_freshness, parse_observation)
from traction_control.cloud.signing import Signer
from traction_control.cloud.store import FrictionStore

LOG = logging.getLogger("traction_control.cloud.service")


@dataclasses.dataclass(frozen=True)
class ServiceSettings:
    """What a service serves and what it accepts.

    Attributes:
        service_id: identifier of this service (in maps, updates and the stats key).
        roads: roads this service owns (its shard); empty = every road.
        max_observation_age_s: older observations are refused as ``stale`` [s].
        max_clock_skew_s: observations stamped further ahead are refused as ``future`` [s].
        max_query_span_m: longest map range one query may ask for [m].
        prune_period_s: how often forgotten cells are deleted [s].
    """

    service_id: str = "svc-1"
    roads: tuple[str, ...] = ()
    max_observation_age_s: float = 600.0
    max_clock_skew_s: float = 30.0
    max_query_span_m: float = MAX_MAP_SPAN_M
    prune_period_s: float = 60.0

    def __post_init__(self) -> None:
        for name, value in (("service_id", self.service_id),
                            *((f"roads[{i}]", r) for i, r in enumerate(self.roads))):
            if not keys.ID_PATTERN.match(value):
                raise CloudConfigError(f"service settings: {name}={value!r} does not match "
                                       f"{keys.ID_PATTERN.pattern}")
        for name in ("max_observation_age_s", "max_clock_skew_s", "max_query_span_m",
                     "prune_period_s"):
            value = getattr(self, name)
            if not 0.0 < value < 1e9:
                raise CloudConfigError(f"service settings: {name}={value} outside (0, 1e9)")


class FrictionService:
    """Serves one shard of roads from a :class:`FrictionStore` over a Zenoh session.

    Args:
        session: an open Zenoh session (the service does not close it).
        store: the persistent store.
        signer: signs every map and update.
        settings: shard and limits.
        clock: UNIX time source [s] (tests may pass a fake).
    """

    def __init__(self, session: zenoh.Session, store: FrictionStore, signer: Signer,
                 settings: ServiceSettings, clock: Callable[[], float] = time.time) -> None:
        self.session = session
        self.store = store
        self.signer = signer
        self.settings = settings
        self.clock = clock
        self.refused: dict[str, int] = {reason: 0 for reason in REFUSAL_REASONS}
        self.accepted_since_start = 0
        self.store_errors = 0
        self._lock = threading.Lock()
        self._entities: list[Any] = []
        self._stop = threading.Event()
        self._pruner: threading.Thread | None = None

    # -- life cycle -----------------------------------------------------------------
    def start(self) -> None:
        """Declare the subscribers and queryables and start the pruning thread."""
        roads = self.settings.roads or ("*",)
        s = self.session
        for road in roads:
            obs = keys.observation_key(road, "*")
            self._entities.append(s.declare_subscriber(obs, self._on_sample))
            self._entities.append(s.declare_queryable(obs, self._on_observation_query))
            self._entities.append(s.declare_queryable(keys.map_key(road), self._on_map_query))
        self._entities.append(s.declare_queryable(keys.stats_key(self.settings.service_id),
                                                  self._on_stats_query))
        self._pruner = threading.Thread(target=self._prune_loop, name="friction-prune",
                                        daemon=True)
        self._pruner.start()
        LOG.info("friction service %s serving roads %s (cell %.3f m, key id %s)",
                 self.settings.service_id, ",".join(roads), self.store.params.cell_m,
                 self.signer.key_id)

    def stop(self) -> None:
        """Undeclare everything and stop pruning (the store stays open)."""
        self._stop.set()
        for entity in reversed(self._entities):
            entity.undeclare()
        self._entities.clear()
        if self._pruner is not None:
            self._pruner.join(timeout=5.0)

    def _prune_loop(self) -> None:
        while not self._stop.wait(self.settings.prune_period_s):
            deleted = self.store.prune(self.clock())
            if deleted:
                LOG.info("forgot %d decayed cells", deleted)

    # -- observations ---------------------------------------------------------------
    def submit(self, key: str, payload: bytes) -> dict[str, Any]:
        """Check, fuse, commit and publish one observation received on ``key``.

        Returns:
            ``{"accepted": True, "update_seq": n}`` or
            ``{"accepted": False, "reason": r, "detail": d}``; the counters are updated.
        """
        try:
            road, vehicle = keys.parse_observation_key(key)
            obs = parse_observation(payload)
            if obs.road != road or obs.vehicle_id != vehicle:
                raise PayloadError("key_mismatch", f"payload road/vehicle {obs.road}/"
                                   f"{obs.vehicle_id} differ from key {road}/{vehicle}")
            if self.settings.roads and road not in self.settings.roads:
                raise PayloadError("key_mismatch", f"road {road} is not served here")
            now = self.clock()
            check_freshness(obs, now_s=now, max_age_s=self.settings.max_observation_age_s,
                            max_skew_s=self.settings.max_clock_skew_s)
            with self._lock:
                accepted = self.store.accept(obs, now)  # committed when this returns
                self.accepted_since_start += 1
                self._publish_update(accepted.road, accepted.start_m, accepted.end_m,
                                     accepted.update_seq, now)
        except PayloadError as exc:
            self._count_refusal(key, exc)
            return {"accepted": False, "reason": exc.reason, "detail": exc.detail}
        except sqlite3.Error as exc:  # disk full, I/O error: not the vehicle's fault
            with self._lock:
                self.store_errors += 1
            LOG.error("observation on %s not stored: %s", key[:160], exc)
            return {"accepted": False, "reason": "store_error", "detail": str(exc)}
        return {"accepted": True, "update_seq": accepted.update_seq}

    def _count_refusal(self, key: str, exc: PayloadError) -> None:
        with self._lock:
            count = self.refused.get(exc.reason, 0) + 1
            self.refused[exc.reason] = count
        if count <= 20 or count % 100 == 0:
            LOG.warning("refused payload on %s (%s, #%d): %s", key[:160], exc.reason, count,
                        exc.detail)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.PUT:
            return
        self.submit(str(sample.key_expr), sample.payload.to_bytes())

    def _on_observation_query(self, query: zenoh.Query) -> None:
        payload = query.payload.to_bytes() if query.payload is not None else b""
        result = self.submit(str(query.key_expr), payload)
        query.reply(query.key_expr, json.dumps(result).encode())

    def _publish_update(self, road: str, start_m: float, end_m: float, seq: int,
                        now: float) -> None:
        left, right = self.store.runs(road, start_m, end_m, now)
        body = MapBody(kind="update", service_id=self.settings.service_id, road=road, seq=seq,
                       issued_s=now, cell_m=self.store.params.cell_m, start_m=start_m,
                       end_m=end_m, left=left, right=right)
        self.session.put(keys.updates_key(road), self.signer.sign(body.to_json()))

    # -- maps -----------------------------------------------------------------------
    def map_envelope(self, road: str, start_m: float, end_m: float) -> bytes:
        """The signed map of ``road`` on [start_m, end_m) as served now."""
        now = self.clock()
        with self._lock:
            seq = self.store.update_seq()
            left, right = self.store.runs(road, start_m, end_m, now)
        body = MapBody(kind="map", service_id=self.settings.service_id, road=road, seq=seq,
                       issued_s=now, cell_m=self.store.params.cell_m, start_m=start_m,
                       end_m=end_m, left=left, right=right)
        return self.signer.sign(body.to_json())

    def _map_range(self, query: zenoh.Query) -> tuple[str, float, float]:
        road = keys.check_id(keys.parse_road_key(str(query.key_expr), "map"), "road")
        if self.settings.roads and road not in self.settings.roads:
            raise PayloadError("key_mismatch", f"road {road} is not served here")
        params = query.parameters
        values = []
        for name in ("start_m", "end_m"):
            text = params.get(name)
            if text is None:
                raise PayloadError("missing_field", f"map query: parameter {name} is missing")
            try:
                value = float(text)
            except ValueError:
                raise PayloadError("bad_type", f"map query: {name}={text[:40]!r} is not a "
                                   "number") from None
            values.append(value)
        start_m, end_m = values
        if not (0.0 <= start_m < end_m <= MAX_DISTANCE_M):
            raise PayloadError("out_of_range", f"map query: need 0 <= start_m < end_m <= "
                               f"{MAX_DISTANCE_M}, got [{start_m}, {end_m})")
        if end_m - start_m > self.settings.max_query_span_m:
            raise PayloadError("out_of_range", f"map query: span {end_m - start_m} m exceeds "
                               f"{self.settings.max_query_span_m} m")
        return road, start_m, end_m

    def _on_map_query(self, query: zenoh.Query) -> None:
        try:
            road, start_m, end_m = self._map_range(query)
        except PayloadError as exc:
            self._count_refusal(str(query.selector), exc)
            query.reply_err(json.dumps({"reason": exc.reason, "detail": exc.detail}).encode())
            return
        query.reply(query.key_expr, self.map_envelope(road, start_m, end_m))

    # -- stats ----------------------------------------------------------------------
    def stats(self) -> dict[str, Any]:
        """Counters: accepted (total in the store and since start), refused per reason."""
        with self._lock:
            refused = dict(self.refused)
            since_start = self.accepted_since_start
        return {"service_id": self.settings.service_id, "roads": list(self.settings.roads),
                "accepted_total": self.store.accepted_count(),
                "accepted_since_start": since_start, "refused": refused,
                "store_errors": self.store_errors, "cells": self.store.cell_count(),
                "update_seq": self.store.update_seq(),
                "key_id": self.signer.key_id, "cell_m": self.store.params.cell_m}

    def _on_stats_query(self, query: zenoh.Query) -> None:
        query.reply(query.key_expr, json.dumps(self.stats()).encode())
