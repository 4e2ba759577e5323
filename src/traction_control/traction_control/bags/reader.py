"""Reading rosbag2 bags, complete or cut short.

:func:`open_bag` takes a bag directory (``metadata.yaml`` + storage files) or a storage file
(``.mcap``, ``.db3``):

* a complete bag (metadata.yaml, MCAP with its summary, or sqlite3) is read with rosbags;
* an MCAP file without its summary or without metadata.yaml (the recorder was killed, or the
  directory lost its metadata) is read record by record with mcap's stream reader, up to the
  last complete record: every complete chunk is recovered, the cut-off tail is reported.
  Topics, types, counts, QoS and (when the file has it) the run information are rebuilt from
  the file itself, and :attr:`Bag.recovery` says what was found.

Anything else (no such path, an unknown storage, a file that is not a bag, a bag with other
message encodings) is refused with a :class:`~traction_control.errors.BagError` that says
what was found.
"""

from __future__ import annotations

import abc
import dataclasses
import io
import struct
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

import yaml
from mcap.exceptions import EndOfFile, McapError
from mcap.records import Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from rosbags.interfaces import Qos
from rosbags.rosbag2 import Reader, ReaderError
from rosbags.rosbag2.metadata import parse_qos

from traction_control.bags.typestore import definition
from traction_control.bags.writer import EARLY_METADATA
from traction_control.errors import BagError

MCAP_MAGIC = b"\x89MCAP0\r\n"
_OPCODE_CHUNK, _OPCODE_FOOTER = 0x06, 0x02
_RECORD_PREFIX = struct.Struct("<BQ")  # opcode, record length
READABLE_STORAGES = ("mcap", "sqlite3")


@dataclasses.dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag.

    Attributes:
        name: topic name.
        msgtype: message type, ``pkg/msg/Name``.
        count: messages on the topic (in the readable part of the bag).
        qos: the QoS profiles the topic was offered with, as recorded.
    """

    name: str
    msgtype: str
    count: int
    qos: tuple[Qos, ...] = ()


@dataclasses.dataclass(frozen=True)
class BagMessage:
    """One recorded message.

    Attributes:
        topic: topic name.
        msgtype: message type.
        timestamp_ns: when the recorder received it (its clock) [ns].
        data: the serialized message (CDR), as received.
    """

    topic: str
    msgtype: str
    timestamp_ns: int
    data: bytes


class Bag(abc.ABC):
    """A bag opened for reading (see :func:`open_bag`); use as a context manager.

    Attributes:
        path: what was opened.
        storage: ``mcap`` or ``sqlite3``.
        topics: topic name -> :class:`TopicInfo`.
        custom_data: metadata.yaml's ``custom_data`` (run information), {} when unknown.
        recovery: None for a complete bag; otherwise what was missing and what was recovered.
    """

    path: Path
    storage: str
    topics: dict[str, TopicInfo]
    custom_data: dict[str, str]
    recovery: str | None = None

    @abc.abstractmethod
    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """The messages of ``topics`` (None: all), in the order they were received."""

    def close(self) -> None:  # noqa: B027 - a reader without open files has nothing to do
        """Release the files."""

    def __enter__(self) -> "Bag":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def message_count(self) -> int:
        """Messages in the readable part of the bag."""
        return sum(t.count for t in self.topics.values())

    def describe(self) -> str:
        """What the bag holds, one line per topic."""
        state = "complete" if self.recovery is None else f"recovered: {self.recovery}"
        lines = [f"{self.path}: rosbag2, {self.storage} storage, {self.message_count} messages "
                 f"on {len(self.topics)} topics ({state})"]
        lines += [f"  {t.name}  {t.msgtype}  {t.count}" for t in sorted(self.topics.values(),
                                                                       key=lambda t: t.name)]
        return "\n".join(lines)

    def found(self) -> str:
        """The topics found, in one line (for error messages)."""
        if not self.topics:
            return "no topics"
        return ", ".join(f"{t.name} ({t.msgtype}, {t.count})"
                         for t in sorted(self.topics.values(), key=lambda t: t.name))

    def require(self, needed: Mapping[str, str], purpose: str) -> None:
        """Check that every topic of ``needed`` is there, with its type and messages.

        Args:
            needed: topic -> message type.
            purpose: what needs them (for the message).

        Raises:
            BagError: naming what is missing or of another type, and what the bag has.
        """
        problems = []
        for topic, msgtype in needed.items():
            info = self.topics.get(topic)
            if info is None or info.count == 0:
                problems.append(f"{topic} ({msgtype}) is missing")
            elif info.msgtype != msgtype:
                problems.append(f"{topic} is {info.msgtype}, expected {msgtype}")
        if problems:
            raise BagError(f"{self.path}: {purpose} needs {'; '.join(problems)}. "
                           f"The bag has: {self.found()}")


class _RosbagsBag(Bag):
    """A complete bag, read with rosbags."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._reader = Reader(path)
        self._reader.open()
        self.storage = _storage_of(path)
        self.custom_data = dict(self._reader.storage.metadata.custom or {}) \
            if hasattr(self._reader.storage, "metadata") else {}
        self.topics = {}
        for connection in self._reader.connections:
            qos = tuple(getattr(connection.ext, "offered_qos_profiles", ()) or ())
            old = self.topics.get(connection.topic)
            count = connection.msgcount + (old.count if old else 0)
            self.topics[connection.topic] = TopicInfo(connection.topic, connection.msgtype,
                                                      count, qos)
        encodings = {getattr(c.ext, "serialization_format", "cdr")
                     for c in self._reader.connections}
        if encodings - {"cdr"}:
            raise BagError(f"{path}: serialization {sorted(encodings - {'cdr'})}, expected cdr")

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """As :meth:`Bag.messages`; refused up front (:class:`BagError`) when a topic of
        this stack's own types was recorded with another definition of its type than the
        installed one (another version of traction_msgs): those bytes would not decode, or
        would decode into the wrong fields."""
        wanted = None if topics is None else set(topics)
        connections = [c for c in self._reader.connections
                       if wanted is None or c.topic in wanted]
        if not connections:
            return
        for connection in connections:
            _check_definition(self.path, connection.topic, connection.msgtype,
                              str(connection.digest or ""))
        for connection, timestamp, data in self._reader.messages(connections=connections):
            yield BagMessage(connection.topic, connection.msgtype, timestamp, bytes(data))

    def close(self) -> None:
        if self._reader.is_open:
            self._reader.close()


OWN_PACKAGE = "traction_msgs"


def _check_definition(path: Path, topic: str, msgtype: str, recorded_hash: str) -> None:
    """Refuse a topic of a traction_msgs type whose recorded RIHS01 type hash differs from
    the installed definition's (nothing to check for a bag without type hashes)."""
    if not msgtype.startswith(f"{OWN_PACKAGE}/") or not recorded_hash.startswith("RIHS01_"):
        return
    installed = definition(msgtype)[1]
    if recorded_hash != installed:
        raise BagError(f"{path}: {topic} was recorded with another definition of {msgtype} "
                       f"(type hash {recorded_hash[:19]}..., this installation's "
                       f"{installed[:19]}...): another version of {OWN_PACKAGE} recorded it; "
                       "read it with that version, or record the run again")


def _storage_of(path: Path) -> str:
    """The storage identifier of a bag directory or storage file."""
    if path.is_dir():
        with open(path / "metadata.yaml", encoding="utf-8") as stream:
            info = (yaml.safe_load(stream) or {}).get("rosbag2_bagfile_information", {})
        return str(info.get("storage_identifier", "?"))
    return {".mcap": "mcap", ".db3": "sqlite3"}.get(path.suffix, "?")


class _BoundedFile(io.RawIOBase):
    """Reads a file only up to ``limit`` bytes (the end of its last complete record)."""

    def __init__(self, path: Path, limit: int) -> None:
        self._file = open(path, "rb")
        self._left = limit

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        n = min(len(buffer), self._left)
        if n <= 0:
            return 0
        got = self._file.readinto(memoryview(buffer)[:n])
        self._left -= got or 0
        return got or 0

    def close(self) -> None:
        self._file.close()
        super().close()


@dataclasses.dataclass
class _McapScan:
    """Where an MCAP file's complete records end."""

    size: int            # file size [bytes]
    complete_end: int    # end of the last complete record [bytes]
    chunks: int          # complete chunk records
    footer: bool         # the file was closed (footer present)

    @property
    def cut_off(self) -> int:
        """Bytes after the last complete record [bytes]."""
        return self.size - self.complete_end - (len(MCAP_MAGIC) if self.footer else 0)


def scan_mcap(path: Path) -> _McapScan:
    """Walk an MCAP file's top-level records by their lengths, without reading them.

    Raises:
        BagError: the file does not start with the MCAP magic.
    """
    size = path.stat().st_size
    with open(path, "rb") as stream:
        head = stream.read(len(MCAP_MAGIC))
        if head != MCAP_MAGIC:
            raise BagError(f"{path}: not an MCAP file ({size} bytes, starts with {head!r}, "
                           f"expected {MCAP_MAGIC!r})")
        pos, chunks, footer = len(MCAP_MAGIC), 0, False
        while pos + _RECORD_PREFIX.size <= size:
            stream.seek(pos)
            opcode, length = _RECORD_PREFIX.unpack(stream.read(_RECORD_PREFIX.size))
            end = pos + _RECORD_PREFIX.size + length
            if end > size:
                break
            pos = end
            if opcode == _OPCODE_CHUNK:
                chunks += 1
            elif opcode == _OPCODE_FOOTER:
                footer = True
                break
    return _McapScan(size=size, complete_end=pos, chunks=chunks, footer=footer)


class _RecoveredMcapBag(Bag):
    """An MCAP file read record by record, up to its last complete record."""

    def __init__(self, path: Path, files: list[Path], missing: str) -> None:
        self.path = path
        self.storage = "mcap"
        self._files = files
        self._scans = {f: scan_mcap(f) for f in files}
        self.custom_data = {}
        self._channels: dict[tuple[Path, int], tuple[str, str]] = {}
        self._skipped: dict[str, str] = {}
        self._schemas: dict[tuple[Path, int], Schema] = {}
        self._errors: list[str] = []
        counts: dict[str, int] = {}
        types: dict[str, str] = {}
        qos: dict[str, tuple[Qos, ...]] = {}
        for file in files:
            for record in self._records(file):
                if isinstance(record, Channel):
                    self._add_channel(file, record, types, qos)
                elif isinstance(record, Message):
                    channel = self._channels.get((file, record.channel_id))
                    if channel is not None:
                        counts[channel[0]] = counts.get(channel[0], 0) + 1
                elif isinstance(record, Metadata) and record.name == EARLY_METADATA:
                    self.custom_data.update(record.metadata)  # what was known at the start
                elif isinstance(record, Metadata) and record.name == "rosbag2":
                    self.custom_data.update(_custom_data(record))
        self.topics = {t: TopicInfo(t, types[t], counts.get(t, 0), qos.get(t, ()))
                       for t in types}
        self.recovery = self._describe_recovery(missing)

    def _records(self, file: Path) -> Iterator[object]:
        scan = self._scans[file]
        limit = scan.size if scan.footer else scan.complete_end
        with _BoundedFile(file, limit) as raw:
            reader = StreamReader(io.BufferedReader(raw), skip_magic=False)
            try:
                for record in reader.records:
                    if isinstance(record, Header) and record.profile != "ros2":
                        raise BagError(f"{file}: MCAP profile {record.profile!r}, expected "
                                       f"'ros2' (a rosbag2 MCAP file)")
                    if isinstance(record, Schema):
                        self._schemas[(file, record.id)] = record
                    yield record
            except EndOfFile:
                return  # no footer: the file ends after its last complete record
            except (McapError, struct.error, ValueError) as exc:
                error = f"{file.name}: unreadable record after the good ones ({exc})"
                if error not in self._errors:
                    self._errors.append(error)

    def _add_channel(self, file: Path, channel: Channel, types: dict[str, str],
                     qos: dict[str, tuple[Qos, ...]]) -> None:
        schema = self._schemas.get((file, channel.schema_id))
        if channel.message_encoding != "cdr" or schema is None \
                or schema.encoding not in ("ros2msg", "ros2idl"):
            self._skipped[channel.topic] = (
                f"{channel.topic}: message encoding {channel.message_encoding!r}, schema "
                f"{getattr(schema, 'encoding', None)!r} (expected cdr with ros2msg/ros2idl)")
            return
        self._channels[(file, channel.id)] = (channel.topic, schema.name)
        types.setdefault(channel.topic, schema.name)
        try:
            qos[channel.topic] = tuple(parse_qos(channel.metadata.get("offered_qos_profiles",
                                                                      "")))
        except (ReaderError, KeyError, TypeError):
            qos[channel.topic] = ()

    def _describe_recovery(self, missing: str) -> str:
        parts = [missing]
        for file, scan in self._scans.items():
            if scan.footer:
                parts.append(f"{file.name} is complete ({scan.chunks} chunks)")
            else:
                tail = (f"{scan.cut_off} bytes of a record cut off after them" if scan.cut_off
                        else "nothing cut off after them")
                parts.append(f"{file.name} has no summary (not closed): read its {scan.chunks} "
                             f"complete chunks, {tail}")
        parts += self._errors
        parts += [f"skipped {why}" for why in self._skipped.values()]
        parts.append(f"{self.message_count} messages on {len(self.topics)} topics recovered")
        return "; ".join(parts)

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        wanted = None if topics is None else set(topics)
        for file in self._files:
            for record in self._records(file):
                if isinstance(record, Message):
                    channel = self._channels.get((file, record.channel_id))
                    if channel is not None and (wanted is None or channel[0] in wanted):
                        yield BagMessage(channel[0], channel[1], record.log_time,
                                         bytes(record.data))


def _custom_data(record: Metadata) -> dict[str, str]:
    """custom_data of the rosbag2 metadata an MCAP file carries (written on close)."""
    try:
        info = yaml.safe_load(record.metadata.get("serialized_metadata", "")) or {}
    except yaml.YAMLError:
        return {}
    custom = info.get("custom_data") if isinstance(info, dict) else None
    return {str(k): str(v) for k, v in custom.items()} if isinstance(custom, dict) else {}


def open_bag(path: Path | str) -> Bag:
    """Open a bag directory or a storage file for reading.

    Raises:
        BagError: nothing to read there, saying what was found.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such bag (expected a rosbag2 directory with metadata.yaml, "
                       "or an .mcap / .db3 file)")
    if path.is_dir():
        mcaps = sorted(path.glob("*.mcap"))
        if (path / "metadata.yaml").is_file():
            try:
                return _RosbagsBag(path)
            except (ReaderError, FileNotFoundError, KeyError, yaml.YAMLError) as exc:
                storage = _storage_or_none(path)
                if storage not in (None, "mcap") or not mcaps:
                    raise BagError(_refusal(path, exc, storage)) from None
                return _RecoveredMcapBag(path, mcaps, f"metadata.yaml present but the bag "
                                         f"does not open as a whole ({exc})")
        if mcaps:
            return _RecoveredMcapBag(path, mcaps, "no metadata.yaml (topics and counts rebuilt "
                                     "from the MCAP file)")
        found = sorted(p.name for p in path.iterdir())
        raise BagError(f"{path}: not a rosbag2 bag: no metadata.yaml and no .mcap file "
                       f"(found {found or 'an empty directory'})")
    if path.suffix == ".db3":
        try:
            return _RosbagsBag(path)
        except ReaderError as exc:
            raise BagError(f"{path}: unreadable sqlite3 bag ({exc})") from None
    scan = scan_mcap(path)  # refuses what is not MCAP
    if scan.footer:
        try:
            return _RosbagsBag(path) if path.suffix == ".mcap" else \
                _RecoveredMcapBag(path, [path], "a bare MCAP file")
        except ReaderError as exc:
            return _RecoveredMcapBag(path, [path], f"rosbags cannot open it ({exc})")
    return _RecoveredMcapBag(path, [path], "a bare MCAP file")


def _storage_or_none(path: Path) -> str | None:
    try:
        return _storage_of(path)
    except (OSError, yaml.YAMLError, AttributeError):
        return None


def _refusal(path: Path, exc: BaseException, storage: str | None) -> str:
    if storage is not None and storage not in READABLE_STORAGES:
        return (f"{path}: storage {storage!r} is not readable here (expected one of "
                f"{list(READABLE_STORAGES)}); rosbags: {exc}")
    return f"{path}: unreadable bag ({exc})"
