"""The ``v2x_bridge``'s connection to the friction cloud, in a worker thread (no ROS here).

:class:`CloudLink` owns one :class:`~traction_control.cloud.client.FrictionCloudClient` and
does everything that may block on the network, so the node's executor never waits:

* connects, and retries every ``retry_period_s`` while no session can be opened (a session
  that lost its router is reconnected by Zenoh itself, subscriptions included);
* keeps a verified :class:`~traction_control.cloud.mapping.RoadView` of the stretch of road
  the node asks for (:meth:`CloudLink.want`), fetched again when the vehicle nears its end,
  every ``refresh_period_s`` and whenever the link comes back (updates may have been missed);
  live updates are applied as they arrive (the client verifies each; refused ones are
  counted, never applied);
* submits queued observations one by one, acknowledged by the service.

The link is *up* while the session has a router (``session.info.routers_zid()``).
The node reads :meth:`CloudLink.snapshot` from its own thread.
"""

from __future__ import annotations

import collections
import dataclasses
import logging
import math
import threading
import time
from typing import Callable, Iterable

from traction_control.cloud.client import FrictionCloudClient
from traction_control.cloud.errors import (CloudError, CloudRequestError, MapRejectedError,
                                           PayloadError)
from traction_control.cloud.mapping import RoadView
from traction_control.cloud.schema import MapBody
from traction_control.estimation.observations import Observation
from traction_control.friction.map import FrictionMap

LOG = logging.getLogger("traction_control.v2x_link")
_POLL_S = 0.05  # [s] worker loop period when idle
MAX_PENDING_UPLOADS = 20_000
"""Observations kept for upload while the link is down (2.5 km of road on both wheel
tracks at 0.25 m cells); beyond it the oldest are dropped, counted as ``uploads_dropped``
(older than the service's ``max_observation_age_s``, 600 s, they would be refused anyway)."""


@dataclasses.dataclass(frozen=True)
class LinkSettings:
    """What the link follows and how persistently.

    Attributes:
        road: road identifier (one key-expression chunk).
        refresh_period_s: the held stretch is fetched again this often [s].
        retry_period_s: wait after a failed connect, fetch or upload [s].
        one_sided: where the cloud knows one wheel track only: ``omit`` or ``copy``.
    """

    road: str
    refresh_period_s: float = 30.0
    retry_period_s: float = 1.0
    one_sided: str = "omit"


@dataclasses.dataclass(frozen=True)
class LinkSnapshot:
    """The link's state at one instant (times on the monotonic clock [s]).

    Attributes:
        link_up: a session with a router is open.
        detail: why the link is down or the last request failed ('' when fine).
        friction_map: the verified map of the held stretch, or None.
        version: +1 whenever the held map changes (fetch or update).
        map_seq: the service's update counter of the held map.
        service_id: issuer of the held map.
        issued_s: when the service issued the held map or its last update (UNIX) [s].
        received_s: when it was fetched or last updated (monotonic) [s].
        window: held stretch [start, end) [m]; (nan, nan) when none.
        counters: fetches, fetch_failures, updates, uploads_sent, uploads_accepted,
            uploads_refused (by the service), uploads_invalid (not sent), uploads_done
            (sent or dropped), upload_failures (retried), uploads_pending, maps_rejected,
            worker_errors (unexpected failures of a round; the worker retries),
            uploads_dropped (the oldest, beyond :data:`MAX_PENDING_UPLOADS` queued).
        rejected: refused maps/updates per reason (signature, stale, replayed, ...).
    """

    link_up: bool
    detail: str
    friction_map: FrictionMap | None
    version: int
    map_seq: int
    service_id: str
    issued_s: float
    received_s: float
    window: tuple[float, float]
    counters: dict[str, int]
    rejected: dict[str, int]


class CloudLink:
    """A worker thread that keeps a road's verified map and uploads observations.

    Args:
        connect: opens a client (raises :class:`CloudError` when it cannot); called again
            after each failure.
        settings: road and periods.
        clock: monotonic time [s].
    """

    def __init__(self, connect: Callable[[], FrictionCloudClient], settings: LinkSettings,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._connect = connect
        self.settings = settings
        self._clock = clock
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._client: FrictionCloudClient | None = None
        self._view: RoadView | None = None
        self._map: FrictionMap | None = None
        self._version = 0
        self._issued_s = math.nan
        self._received_s = math.nan
        self._window: tuple[float, float] | None = None
        self._wanted: tuple[float, float, float] | None = None  # start, needed end, fetch end
        self._refresh_at = math.inf
        self._retry_at = 0.0
        self._link_up = False
        self._detail = "not connected yet"
        self._uploads: collections.deque[Observation] = collections.deque()
        self._heard_while_fetching: list[MapBody] | None = None  # updates during a fetch
        self._uploading = 0
        self.counters: collections.Counter[str] = collections.Counter()
        self._thread = threading.Thread(target=self._run, name="v2x-link", daemon=True)

    # ---------------------------------------------------------------- node side
    def start(self) -> None:
        """Start the worker."""
        self._thread.start()

    def want(self, start_m: float, needed_end_m: float, fetch_end_m: float) -> None:
        """Ask for the road from ``start_m`` to at least ``needed_end_m`` [m]; when that is
        not held, [start_m, fetch_end_m) is fetched."""
        with self._lock:
            self._wanted = (start_m, needed_end_m, max(fetch_end_m, needed_end_m))
        if self._needs_fetch():
            self._wake.set()

    def upload(self, observations: Iterable[Observation]) -> int:
        """Queue observations for acknowledged submission; returns how many were queued."""
        items = list(observations)
        with self._lock:
            self._uploads.extend(items)
            excess = len(self._uploads) - MAX_PENDING_UPLOADS
            for _ in range(max(excess, 0)):
                self._uploads.popleft()
            if excess > 0:
                self.counters["uploads_dropped"] += excess
        self._wake.set()
        return len(items)

    def pending(self) -> int:
        """Observations queued or being sent."""
        with self._lock:
            return len(self._uploads) + self._uploading

    def snapshot(self) -> LinkSnapshot:
        """The current state (copies; safe to keep)."""
        with self._lock:
            client = self._client
            counters = dict(self.counters)
            counters["uploads_pending"] = len(self._uploads) + self._uploading
            view = self._view
            rejected = dict(client.rejected) if client is not None else {}
            counters["maps_rejected"] = sum(rejected.values())
            return LinkSnapshot(
                link_up=self._link_up, detail=self._detail, friction_map=self._map,
                version=self._version, map_seq=view.seq if view else 0,
                service_id=view.service_id if view else "", issued_s=self._issued_s,
                received_s=self._received_s,
                window=self._window if self._window else (math.nan, math.nan),
                counters=counters, rejected=rejected)

    def close(self, flush_timeout_s: float = 0.0) -> None:
        """Wait up to ``flush_timeout_s`` [s] for queued uploads, stop, close the session."""
        deadline = self._clock() + flush_timeout_s
        while self.pending() and self._link_up and self._clock() < deadline \
                and self._thread.is_alive():
            time.sleep(0.02)
        self._stop.set()
        self._wake.set()
        if self._thread.is_alive():
            self._thread.join(timeout=10.0)
        with self._lock:
            client, self._client = self._client, None
        if client is not None:
            client.close()

    # ---------------------------------------------------------------- worker
    def _run(self) -> None:
        while not self._stop.is_set():
            self._wake.wait(_POLL_S)
            self._wake.clear()
            if self._stop.is_set():
                break
            if self._clock() < self._retry_at:
                continue
            try:
                self._work()
            except Exception as exc:  # the worker must outlive any one failure
                self._count("worker_errors")
                LOG.exception("v2x link worker: %s", exc)
                self._fail(f"worker error, retrying: {type(exc).__name__}: {exc}"[:300])

    def _work(self) -> None:
        """One round: connect if needed, follow the router, fetch, send uploads."""
        client = self._client or self._open()
        if client is None:
            return
        up = bool(client.session.info.routers_zid())
        if up and not self._link_up:
            self._refresh_at = 0.0  # back (or first time): fetch again
        with self._lock:
            self._link_up = up
            if not up:
                self._detail = "no router of the friction cloud reachable"
        if not up:
            return
        if self._needs_fetch():
            self._fetch(client)
        self._send_uploads(client)

    def _open(self) -> FrictionCloudClient | None:
        try:
            client = self._connect()
            client.subscribe_updates(self.settings.road, self._on_update, self._on_rejected)
        except CloudError as exc:
            self._fail(f"cannot connect: {exc}")
            return None
        with self._lock:
            self._client = client
        LOG.info("connected to the friction cloud (road %s)", self.settings.road)
        return client

    def _count(self, name: str) -> None:
        with self._lock:
            self.counters[name] += 1

    def _fail(self, detail: str) -> None:
        with self._lock:
            self._detail = detail
        self._retry_at = self._clock() + self.settings.retry_period_s
        LOG.warning("%s", detail)

    def _needs_fetch(self) -> bool:
        with self._lock:
            wanted, window = self._wanted, self._window
        if wanted is None:
            return False
        if window is None or self._clock() >= self._refresh_at:
            return True
        return wanted[0] < window[0] or wanted[1] > window[1]

    def _fetch(self, client: FrictionCloudClient) -> None:
        """Fetch the wanted stretch. Updates that arrive meanwhile go to the view held until
        then, and those newer than the fetched map are applied to it as well (else the new
        view would drop them until the next refresh)."""
        with self._lock:
            assert self._wanted is not None
            start, _, end = self._wanted
            self._heard_while_fetching = []
        try:
            body = client.fetch_body(self.settings.road, start, end)
        except (MapRejectedError, CloudRequestError, PayloadError) as exc:
            with self._lock:
                self._heard_while_fetching = None
            self._count("fetch_failures")
            self._fail(f"map of [{start:.1f}, {end:.1f}) m: {exc}")
            return
        view = RoadView(body)
        with self._lock:
            heard, self._heard_while_fetching = self._heard_while_fetching or [], None
            for update in sorted(heard, key=lambda u: u.seq):
                try:
                    view.apply(update)  # ignores those the map already has (seq not above)
                except MapRejectedError:  # another service's update of this road
                    pass
        fmap = view.friction_map(one_sided=self.settings.one_sided)
        with self._lock:
            self._view, self._map = view, fmap
            self._window = (start, end)
            self._version += 1
            self._received_s = self._clock()
            self._issued_s = body.issued_s
            self._detail = ""
            self.counters["fetches"] += 1
        self._refresh_at = self._clock() + self.settings.refresh_period_s

    def _on_update(self, body: MapBody) -> None:  # a Zenoh thread
        with self._lock:
            if self._heard_while_fetching is not None:
                self._heard_while_fetching.append(body)
            view = self._view
            if view is None:
                return
            try:
                changed = view.apply(body)
            except MapRejectedError:  # another service's update of this road
                self.counters["updates_ignored"] += 1
                return
            if changed:
                self._map = view.friction_map(one_sided=self.settings.one_sided)
                self._version += 1
                self._received_s = self._clock()
                self._issued_s = body.issued_s
                self.counters["updates"] += 1

    def _on_rejected(self, reason: str) -> None:  # a Zenoh thread; counted by the client
        LOG.warning("refused a friction update: %s", reason)

    def _send_uploads(self, client: FrictionCloudClient) -> None:
        road = self.settings.road
        while not self._stop.is_set():
            with self._lock:
                if not self._uploads:
                    return
                obs = self._uploads.popleft()
                self._uploading = 1
            try:
                ack = client.submit(road, obs.start_m, obs.end_m, obs.side, mu=obs.mu,
                                    confidence=obs.confidence, stamp_s=obs.stamp_s)
            except PayloadError as exc:  # out of range here: never sent
                self._count("uploads_invalid")
                LOG.warning("observation not sent: %s", exc)
            except CloudRequestError as exc:  # no acknowledgement: queued again
                with self._lock:
                    self._uploads.appendleft(obs)
                    self._uploading = 0
                self._count("upload_failures")
                self._fail(f"upload: {exc}")
                return
            except Exception:  # this one cannot be sent: not retried, and not lost silently
                self._count("uploads_invalid")
                LOG.exception("observation not sent: %s", obs)
            else:
                self._count("uploads_sent")
                self._count("uploads_accepted" if ack.get("accepted") else "uploads_refused")
            with self._lock:
                self._uploading = 0
                self.counters["uploads_done"] += 1
