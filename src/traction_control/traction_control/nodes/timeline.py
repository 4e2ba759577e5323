"""Where a node's time goes: the start, end and CPU time of each callback and publish.

With the common parameter ``timeline_dir`` set, a node's :class:`~.diagnostics.Diagnostics`
holds a :class:`Timeline`: every callback of its subscriptions (decoding included), of its
timers made through the diagnostics (its status, watchdogs, the plant's tick) and every
publish of its publishers is noted with its start and end on ``CLOCK_MONOTONIC`` (one clock
for every process of the machine, so the nodes' files line up) and the CPU time its thread
spent in it (``CLOCK_THREAD_CPUTIME_ID``; a wall time well above it is time the thread
waited for a CPU). At shutdown the node writes ``<timeline_dir>/<node name>.csv``, which
:mod:`traction_control.analysis.timeline` reads. Off (the default) nothing is wrapped.

Each event also carries the stamp of its message (``stamp_ns``), read from the CDR bytes
where a message goes as bytes and begins with a ``std_msgs/Header`` or a time, as every
control message and ``/clock`` do (0 where it is not known): in the stack a step's
messages carry the stamp of its sample, so the analysis can follow one sample through the
nodes. It costs two clock reads at each end of an event, about 1 us here; rclpy's own ``/clock``
subscription (sim time) is not among the events. The thread CPU clock is read from the
scheduler's clock, not from CLOCK_MONOTONIC: on this VM one event in seven of a lockstep
run came out with more CPU than wall time, by up to 0.09 ms (2026-12-14, 8801 events; the
run's CPU time summed to 0.65 of its wall time), and in another run one callback of 0.52 ms
by 0.49 ms. So a single event's CPU time is rough; the medians over steps are what the
analysis shows.
"""

from __future__ import annotations

import struct
import time
from array import array
from pathlib import Path
from typing import Any, Callable

from traction_control.analysis.timeline import COLUMNS, KINDS
from traction_control.errors import ConfigError

CALLBACK, PUBLISH, TIMER = KINDS
_TIME = struct.Struct("<iI")  # builtin_interfaces/Time after the 4-byte CDR header (LE)
MAX_EVENTS = 2_000_000  # per node: about 80 MB; 20 minutes of the lockstep graph at 2x


def node_timeline(node_name: str, directory: str) -> "Timeline | None":
    """The timeline of node ``node_name`` for its parameter ``timeline_dir`` (None when it
    is ''), the folder made now.

    Raises:
        ConfigError: the folder cannot be made (naming the parameter).
    """
    if not directory:
        return None
    try:
        Path(directory).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"{node_name}: timeline_dir={directory!r}: cannot make the folder "
                          f"({exc}): expected a writable directory, or '' for no "
                          "timeline") from exc
    return Timeline(Path(directory) / f"{node_name}.csv")


def stamp_of(data: object) -> int:
    """The stamp [ns] at the start of a little-endian CDR message (a Header's or a Time);
    0 for anything else (a message object, too short, big-endian)."""
    if isinstance(data, bytes) and len(data) >= 12 and data[1] == 1:
        sec, nanosec = _TIME.unpack_from(data, 4)
        return sec * 1_000_000_000 + nanosec
    return 0


class Timeline:
    """The events of one node, kept in arrays until :meth:`write`.

    Args:
        path: the CSV file written at shutdown.
        max_events: events kept at most; later ones are counted in :attr:`dropped`.
    """

    def __init__(self, path: Path, max_events: int = MAX_EVENTS) -> None:
        self.path = path
        self.max_events = max_events
        self.dropped = 0  # events past max_events, not kept
        self._names: list[tuple[str, str]] = []    # (kind, topic) per id
        self._ids = array("H")
        self._start, self._end, self._cpu = array("q"), array("q"), array("q")
        self._stamp = array("q")

    def _name_id(self, kind: str, topic: str) -> int:
        key = (kind, topic)
        if key not in self._names:
            self._names.append(key)
        return self._names.index(key)

    def note(self, name_id: int, start_ns: int, end_ns: int, cpu_ns: int,
             stamp_ns: int = 0) -> None:
        """Keep one event (``name_id`` from :meth:`callback` or :meth:`publisher`)."""
        if len(self._ids) >= self.max_events:
            self.dropped += 1
            return
        self._ids.append(name_id)
        self._start.append(start_ns)
        self._end.append(end_ns)
        self._cpu.append(cpu_ns)
        self._stamp.append(stamp_ns)

    def callback(self, topic: str, callback: Callable[[Any], None]) -> Callable[[Any], None]:
        """``callback`` noting each of its calls as a callback on ``topic`` (with the stamp
        of the message it is given)."""
        return self._timed(CALLBACK, topic, callback)

    def timer(self, name: str, callback: Callable[[], None]) -> Callable[[], None]:
        """``callback`` (a timer's) noting each of its calls as the timer ``name``."""
        return self._timed(TIMER, name, callback)

    def _timed(self, kind: str, name: str, callback: Callable[..., None]
               ) -> Callable[..., None]:
        name_id = self._name_id(kind, name)
        note, wall, cpu = self.note, time.monotonic_ns, time.thread_time_ns

        def timed(*msg: Any) -> None:  # a subscription's message, or nothing (a timer)
            start, cpu_start = wall(), cpu()
            try:
                callback(*msg)
            finally:
                note(name_id, start, wall(), cpu() - cpu_start, stamp_of(msg[0]) if msg else 0)
        return timed

    def publisher(self, publisher: Any) -> "TimedPublisher":
        """``publisher`` noting each publish on its topic."""
        return TimedPublisher(publisher, self, self._name_id(PUBLISH, publisher.topic_name))

    def __len__(self) -> int:
        return len(self._ids)

    def write(self) -> Path:
        """Write the events to :attr:`path` (its folder made if needed); returns the path."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "w", encoding="utf-8") as out:
            out.write(",".join(COLUMNS) + "\n")
            for i, name_id in enumerate(self._ids):
                kind, topic = self._names[name_id]
                out.write(f"{kind},{topic},{self._start[i]},{self._end[i]},{self._cpu[i]},"
                          f"{self._stamp[i]}\n")
        return self.path


class TimedPublisher:
    """An rclpy publisher whose :meth:`publish` is noted on a :class:`Timeline`; every
    other attribute is the publisher's."""

    def __init__(self, publisher: Any, timeline: Timeline, name_id: int) -> None:
        self.publisher = publisher
        self._note = timeline.note
        self._name_id = name_id

    def publish(self, msg: Any) -> None:
        """Publish ``msg`` (a message or its bytes) and note the call."""
        start, cpu_start = time.monotonic_ns(), time.thread_time_ns()
        try:
            self.publisher.publish(msg)
        finally:
            self._note(self._name_id, start, time.monotonic_ns(),
                       time.thread_time_ns() - cpu_start, stamp_of(msg))

    def __getattr__(self, name: str) -> Any:
        return getattr(self.publisher, name)
