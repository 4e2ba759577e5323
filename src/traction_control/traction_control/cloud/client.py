"""The vehicle side of V2X friction: fetch and follow signed maps, upload observations.

No ROS here; the ``v2x_bridge`` node adapts this class. Typical use::

    config = zenoh_config.load_config("config/zenoh/vehicle.json5",
                                      credentials="config/zenoh/certs/credentials/veh-1.json")
    settings = ClientSettings(vehicle_id="veh-1",
                              trusted_keys=(load_public_key("config/zenoh/certs/map_signing.pub"),))
    with FrictionCloudClient.connect(config, settings) as cloud:
        fmap = cloud.fetch_map("A1", 0.0, 500.0)          # -> FrictionMap
        cloud.subscribe_updates("A1", on_update)          # verified MapBody per update
        cloud.upload("A1", 120.0, 121.5, "both", mu=0.3, confidence=0.8)

Every map and update is verified (Ed25519, :mod:`signing`) and validated
(:func:`schema.parse_map_body`, road and range as asked, issued no longer than
``max_map_age_s`` ago, update sequence above the last one seen from that service)
before it reaches the caller; anything else raises :class:`MapRejectedError` (fetch)
or goes to ``on_rejected`` (updates) and is counted in :attr:`rejected`.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import threading
import time
from types import TracebackType
from typing import Any, Callable

import zenoh
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PublicKey

from traction_control.cloud import keys
from traction_control.cloud.errors import (CloudConfigError, CloudRequestError, MapRejectedError,
                                           PayloadError, SignatureError)
from traction_control.cloud.mapping import RoadView, runs_to_friction_map
from traction_control.cloud.schema import MapBody, Observation, parse_map_body
from traction_control.cloud.signing import Verifier
from traction_control.cloud.zenoh_config import open_session
from traction_control.friction.map import FrictionMap

LOG = logging.getLogger("traction_control.cloud.client")


@dataclasses.dataclass(frozen=True)
class ClientSettings:
    """Vehicle-side settings.

    Attributes:
        vehicle_id: this vehicle's identifier (in keys and observations).
        trusted_keys: public keys maps may be signed with.
        query_timeout_s: how long a map query or acknowledged upload may take [s].
        max_map_age_s: maps and updates issued longer ago are rejected [s].
        max_clock_skew_s: maps issued further in the future are rejected [s].
    """

    vehicle_id: str
    trusted_keys: tuple[Ed25519PublicKey, ...]
    query_timeout_s: float = 3.0
    max_map_age_s: float = 60.0
    max_clock_skew_s: float = 30.0

    def __post_init__(self) -> None:
        if not keys.ID_PATTERN.match(self.vehicle_id):
            raise CloudConfigError(f"client: vehicle_id={self.vehicle_id!r} does not match "
                                   f"{keys.ID_PATTERN.pattern}")
        for name in ("query_timeout_s", "max_map_age_s", "max_clock_skew_s"):
            if not 0.0 < getattr(self, name) < 1e6:
                raise CloudConfigError(f"client: {name}={getattr(self, name)} outside (0, 1e6)")


class FrictionCloudClient:
    """A vehicle's connection to the friction cloud.

    Args:
        session: an open Zenoh session (client mode); closed by :meth:`close` only if
            this object opened it (:meth:`connect`).
        settings: identity, trusted keys and limits.
        clock: UNIX time source [s].
    """

    def __init__(self, session: zenoh.Session, settings: ClientSettings,
                 clock: Callable[[], float] = time.time, *, owns_session: bool = False) -> None:
        self.session = session
        self.settings = settings
        self.clock = clock
        self.verifier = Verifier(settings.trusted_keys)
        self.rejected: dict[str, int] = {}
        self._owns = owns_session
        self._lock = threading.RLock()
        self._last_seq = 0
        self._update_seq: dict[tuple[str, str], int] = {}
        # (service, road): when the newest map accepted from it was issued [s, UNIX]
        self._map_issued: dict[tuple[str, str], float] = {}
        self._subscribers: list[zenoh.Subscriber[Any]] = []

    @classmethod
    def connect(cls, config: zenoh.Config, settings: ClientSettings) -> "FrictionCloudClient":
        """Open a Zenoh session with ``config`` and wrap it.

        Raises:
            CloudConnectionError: no router reachable, TLS or credentials refused.
        """
        return cls(open_session(config, f"vehicle {settings.vehicle_id}"), settings,
                   owns_session=True)

    def close(self) -> None:
        """Undeclare subscriptions; close the session if this client opened it."""
        for sub in self._subscribers:
            sub.undeclare()
        self._subscribers.clear()
        if self._owns:
            self.session.close()

    def __enter__(self) -> "FrictionCloudClient":
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # -- verification -------------------------------------------------------------------
    def _reject(self, reason: str, detail: str) -> MapRejectedError:
        with self._lock:
            self.rejected[reason] = self.rejected.get(reason, 0) + 1
        LOG.warning("rejected friction map/update (%s): %s", reason, detail)
        return MapRejectedError(f"{reason}: {detail}")

    def verify(self, envelope: bytes, *, kind: str, road: str) -> MapBody:
        """Verify the signature, parse and validate a map or update for ``road``.

        Raises:
            MapRejectedError: naming why (the body is never returned).
        """
        try:
            body = parse_map_body(self.verifier.open(envelope), kind=kind)
        except SignatureError as exc:
            raise self._reject("signature", str(exc)) from None
        except PayloadError as exc:
            raise self._reject(exc.reason, exc.detail) from None
        if body.road != road:
            raise self._reject("key_mismatch", f"{kind} of road {body.road} where {road} was asked")
        age = self.clock() - body.issued_s
        if age > self.settings.max_map_age_s:
            raise self._reject("stale", f"{kind} issued {age:.1f} s ago, limit "
                               f"{self.settings.max_map_age_s} s")
        if -age > self.settings.max_clock_skew_s:
            raise self._reject("future", f"{kind} issued {-age:.1f} s in the future")
        return body

    # -- maps ---------------------------------------------------------------------------
    def fetch_body(self, road: str, start_m: float, end_m: float) -> MapBody:
        """The verified map body of ``road`` on [start_m, end_m) [m].

        A map issued before the newest one this client accepted from the same service for
        the road is rejected as ``replayed`` (a replay within the age limit, or a replica
        that lags); a newer map whose sequence number is below the updates seen from that
        service means it restarted afresh, and its updates count from the map's number.

        Raises:
            CloudRequestError: the service refused the request or nobody answered.
            MapRejectedError: every answer failed verification.
        """
        keys.check_id(road, "road")
        selector = f"{keys.map_key(road)}?start_m={start_m!r};end_m={end_m!r}"
        replies = self.session.get(selector, target=zenoh.QueryTarget.ALL,
                                   consolidation=zenoh.ConsolidationMode.NONE,
                                   timeout=self.settings.query_timeout_s)
        errors: list[str] = []
        rejections: list[str] = []
        for reply in replies:
            if reply.ok is None:
                errors.append(reply.err.payload.to_bytes().decode("utf-8", "replace")[:300]
                              if reply.err is not None else "error reply")
                continue
            try:
                body = self.verify(reply.ok.payload.to_bytes(), kind="map", road=road)
            except MapRejectedError as exc:
                rejections.append(str(exc))
                continue
            if body.start_m != float(start_m) or body.end_m != float(end_m):
                rejections.append(str(self._reject(
                    "key_mismatch", f"map of [{body.start_m}, {body.end_m}) where "
                    f"[{start_m}, {end_m}) was asked")))
                continue
            key = (body.service_id, road)
            with self._lock:
                newest = self._map_issued.get(key, -math.inf)
                replayed = body.issued_s < newest  # a replay, or a replica that lags behind
                if not replayed:
                    self._map_issued[key] = body.issued_s
                    if body.seq < self._update_seq.get(key, -1):
                        # a newer map counting from lower: the service restarted afresh
                        self._update_seq[key] = body.seq
            if replayed:
                rejections.append(str(self._reject(
                    "replayed", f"map of {body.service_id} issued at {body.issued_s:.3f}, "
                    f"before the one it sent at {newest:.3f}")))
                continue
            return body
        if rejections:
            raise MapRejectedError(f"map of {road}: every reply was rejected: "
                                   + "; ".join(rejections))
        if errors:
            raise CloudRequestError(f"map of {road}: service refused: " + "; ".join(errors))
        raise CloudRequestError(f"map of {road}: no reply within "
                                f"{self.settings.query_timeout_s} s (no service serves it?)")

    def fetch_map(self, road: str, start_m: float, end_m: float, *,
                  one_sided: str = "omit") -> FrictionMap:
        """The verified map of ``road`` on [start_m, end_m) [m] as a :class:`FrictionMap`."""
        body = self.fetch_body(road, start_m, end_m)
        return runs_to_friction_map(body.left, body.right, one_sided=one_sided)

    def fetch_view(self, road: str, start_m: float, end_m: float) -> RoadView:
        """A :class:`RoadView` to keep current with :meth:`subscribe_updates`."""
        return RoadView(self.fetch_body(road, start_m, end_m))

    def subscribe_updates(self, road: str, on_update: Callable[[MapBody], None],
                          on_rejected: Callable[[str], None] | None = None) -> None:
        """Call ``on_update`` (from a Zenoh thread) with every verified update of ``road``.

        Updates whose sequence number is not above the last one seen from the same
        service are rejected as ``replayed``.
        """
        keys.check_id(road, "road")

        def handle(sample: zenoh.Sample) -> None:
            try:
                body = self.verify(sample.payload.to_bytes(), kind="update", road=road)
                with self._lock:
                    last = self._update_seq.get((body.service_id, road), -1)
                    if body.seq <= last:
                        raise self._reject("replayed", f"update seq {body.seq} of "
                                           f"{body.service_id} not above {last}")
                    self._update_seq[(body.service_id, road)] = body.seq
            except MapRejectedError as exc:
                if on_rejected is not None:
                    on_rejected(str(exc))
                return
            on_update(body)

        self._subscribers.append(self.session.declare_subscriber(keys.updates_key(road), handle))

    # -- observations -------------------------------------------------------------------
    def observation(self, road: str, start_m: float, end_m: float, side: str, *, mu: float,
                    confidence: float, stamp_s: float | None = None) -> Observation:
        """A new observation with the next sequence number (``max(last + 1, now [us])``)."""
        now = self.clock()
        with self._lock:
            self._last_seq = max(self._last_seq + 1, int(now * 1e6))
            seq = self._last_seq
        return Observation(vehicle_id=self.settings.vehicle_id, seq=seq,
                           stamp_s=now if stamp_s is None else float(stamp_s), road=road,
                           start_m=float(start_m), end_m=float(end_m), side=side, mu=float(mu),
                           confidence=float(confidence))

    def upload(self, road: str, start_m: float, end_m: float, side: str, *, mu: float,
               confidence: float, stamp_s: float | None = None) -> Observation:
        """Put one observation (fire and forget); returns what was sent.

        Raises:
            PayloadError: the observation is out of range (nothing is sent).
        """
        obs = self.observation(road, start_m, end_m, side, mu=mu, confidence=confidence,
                               stamp_s=stamp_s)
        self.session.put(keys.observation_key(road, self.settings.vehicle_id), obs.to_json())
        return obs

    def send_raw(self, road: str, payload: bytes, *, acknowledged: bool = True) -> dict[str, Any]:
        """Send ``payload`` as an observation of ``road`` unchecked (diagnostics, tests).

        Returns:
            The service's acknowledgement when ``acknowledged``, else ``{}``.
        """
        key = keys.observation_key(road, self.settings.vehicle_id)
        if not acknowledged:
            self.session.put(key, payload)
            return {}
        return self._query_ack(key, payload)

    def submit(self, road: str, start_m: float, end_m: float, side: str, *, mu: float,
               confidence: float, stamp_s: float | None = None) -> dict[str, Any]:
        """Send one observation and wait until the service has committed or refused it.

        Returns:
            ``{"accepted": True, "update_seq": n}`` or ``{"accepted": False, "reason": r, ...}``.

        Raises:
            PayloadError: out of range locally (nothing sent).
            CloudRequestError: no acknowledgement in time.
        """
        obs = self.observation(road, start_m, end_m, side, mu=mu, confidence=confidence,
                               stamp_s=stamp_s)
        return self._query_ack(keys.observation_key(road, self.settings.vehicle_id),
                               obs.to_json())

    def _query_ack(self, key: str, payload: bytes) -> dict[str, Any]:
        for reply in self.session.get(key, payload=payload,
                                      timeout=self.settings.query_timeout_s):
            if reply.ok is not None:
                try:
                    ack = json.loads(reply.ok.payload.to_bytes())
                except ValueError:
                    continue
                if isinstance(ack, dict) and "accepted" in ack:
                    return ack
        raise CloudRequestError(f"no acknowledgement on {key} within "
                                f"{self.settings.query_timeout_s} s")

    def stats(self, service_id: str) -> dict[str, Any]:
        """The counters of one service (operators; vehicles are refused by the ACL).

        Raises:
            CloudRequestError: no answer in time.
        """
        for reply in self.session.get(keys.stats_key(service_id),
                                      timeout=self.settings.query_timeout_s):
            if reply.ok is not None:
                stats = json.loads(reply.ok.payload.to_bytes())
                if isinstance(stats, dict):
                    return stats
        raise CloudRequestError(f"no stats from service {service_id} within "
                                f"{self.settings.query_timeout_s} s")
