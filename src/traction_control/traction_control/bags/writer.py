"""Writing rosbag2 bags: MCAP storage, metadata version 9, small chunks flushed as they close.

rosbags writes the bag (``metadata.yaml`` and ``<name>.mcap`` in the bag directory, profile
``ros2``, CDR messages, one schema per type with its full ``ros2msg`` definition, the QoS a
topic was offered in its channel's metadata). On top of it, :class:`ChunkedMcapStorage`
closes a chunk once it holds ``chunk_bytes`` (rosbags' own limit is 1 MiB) or when
:meth:`BagWriter.flush` is called, and hands every closed chunk to the operating system at
once. A writer killed with SIGKILL therefore leaves a file whose every complete chunk reads
(:mod:`.reader` recovers them); only the summary, the chunk index and ``metadata.yaml`` are
missing, and those are written on a clean :meth:`BagWriter.close`. The ``custom_data`` given
at creation (the run information) is also written at once, as an MCAP Metadata record named
:data:`EARLY_METADATA`, so that a killed recorder's bag still says what was run.
"""

from __future__ import annotations

import functools
from io import BytesIO
from pathlib import Path
from typing import Final, Mapping, Sequence

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.storage_mcap import McapWriter, write_record, write_string, write_uint32

from traction_control.bags.typestore import definition
from traction_control.errors import BagError

DEFAULT_CHUNK_BYTES = 64 * 1024  # [bytes] about 8 control steps of the whole stack
BAG_VERSION: Final = 9
EARLY_METADATA = "traction.custom_data"  # MCAP Metadata record: custom_data at creation
_MCAP_METADATA_OPCODE = 0x0C


class ChunkedMcapStorage(McapWriter):
    """rosbags' MCAP storage with a chunk size of its own; each closed chunk is flushed.

    Args:
        path: the bag directory.
        compression: rosbags' compression mode (none here).
        chunk_bytes: uncompressed chunk size at which a chunk is closed [bytes].
    """

    def __init__(self, path: Path, compression: CompressionMode, *, chunk_bytes: int) -> None:
        super().__init__(path, compression)
        self.chunk_bytes = chunk_bytes
        self.chunks_closed = 0

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        """Add a message to the pending chunk; close the chunk once it is full."""
        super().write(connection, timestamp, data)
        if self.chunk.bio.tell() >= self.chunk_bytes:
            self.close_chunk()

    def close_chunk(self) -> None:
        """Write the pending chunk and its message indexes, and flush them to the file."""
        super().close_chunk()
        self.bio.flush()
        self.chunks_closed += 1

    def has_pending_messages(self) -> bool:
        """True when the pending chunk holds messages not yet written."""
        return bool(self.chunk.msgs)

    def write_metadata(self, name: str, entries: Mapping[str, str]) -> None:
        """Write an MCAP Metadata record (name, string map) now, between chunks, and flush."""
        body, record = BytesIO(), BytesIO()
        for key, value in entries.items():
            write_string(body, key)
            write_string(body, value)
        write_string(record, name)
        write_uint32(record, body.tell())
        record.write(body.getbuffer())
        write_record(self.bio, _MCAP_METADATA_OPCODE, record)
        self.bio.flush()


class BagWriter:
    """A new rosbag2 bag (MCAP, version 9) of serialized messages.

    Args:
        path: bag directory to create (must not exist).
        chunk_bytes: MCAP chunk size [bytes]; what a SIGKILL can lose is at most one chunk
            plus what :meth:`flush` has not been asked to write.
        custom_data: strings for metadata.yaml's ``custom_data`` (run information).

    Raises:
        BagError: the path exists or cannot be created.
    """

    def __init__(self, path: Path | str, *, chunk_bytes: int = DEFAULT_CHUNK_BYTES,
                 custom_data: Mapping[str, str] | None = None) -> None:
        self.path = Path(path)
        if chunk_bytes < 1:
            raise BagError(f"chunk_bytes={chunk_bytes}: expected at least 1 byte")
        try:
            self._writer = Writer(self.path, version=BAG_VERSION,
                                  storage_plugin=StoragePlugin.MCAP)
            # rosbags builds the storage from this class table; a partial stands in for
            # the class (the stubs ask for a class)
            self._writer.STORAGE_PLUGINS = {
                StoragePlugin.MCAP: functools.partial(  # type: ignore[dict-item]
                    ChunkedMcapStorage, chunk_bytes=chunk_bytes)}
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise BagError(f"cannot create bag {self.path}: {exc}") from None
        for key, value in (custom_data or {}).items():
            self._writer.set_custom_data(key, value)
        if custom_data:
            self.storage.write_metadata(EARLY_METADATA, dict(custom_data))
        self._connections: dict[str, Connection] = {}
        self.messages = 0

    @property
    def storage(self) -> ChunkedMcapStorage:
        """The open MCAP storage."""
        storage = self._writer.storage
        if not isinstance(storage, ChunkedMcapStorage):
            raise BagError(f"bag {self.path} is closed")
        return storage

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[Qos] = ()) -> None:
        """Register ``topic`` with its type's definition and hash and the offered QoS.

        Raises:
            BagError: the type is unknown, or the topic is registered already.
        """
        if topic in self._connections:
            raise BagError(f"topic {topic} is in bag {self.path} already")
        msgdef, rihs01 = definition(msgtype)
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, msgdef=msgdef, rihs01=rihs01, offered_qos_profiles=list(qos))

    def topics(self) -> dict[str, str]:
        """Registered topics and their types."""
        return {t: c.msgtype for t, c in self._connections.items()}

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Append one serialized message received at ``timestamp_ns`` [ns].

        Raises:
            BagError: the topic was not registered.
        """
        connection = self._connections.get(topic)
        if connection is None:
            raise BagError(f"topic {topic} was not added to bag {self.path}")
        self._writer.write(connection, timestamp_ns, data)
        self.messages += 1

    def flush(self) -> None:
        """Write the pending chunk now, if it holds messages."""
        storage = self._writer.storage
        if isinstance(storage, ChunkedMcapStorage) and storage.has_pending_messages():
            storage.close_chunk()

    def set_custom_data(self, key: str, value: str) -> None:
        """Set a ``custom_data`` entry of metadata.yaml (written on close)."""
        self._writer.set_custom_data(key, value)

    def close(self) -> None:
        """Write the last chunk, the MCAP summary and metadata.yaml (idempotent)."""
        if self._writer.storage is not None:
            self._writer.close()
