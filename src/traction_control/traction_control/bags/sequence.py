"""Counting what a recorder received per topic, and what it missed, from ``sequence`` fields.

The stack's messages begin with ``std_msgs/Header header`` and ``uint64 sequence`` (the
publisher's sample counter, +1 per message). :func:`sequence_of` reads that counter straight
from the serialized CDR bytes, so the recorder writes messages without deserializing them.
Layout after the 4-byte encapsulation header: ``int32 sec``, ``uint32 nanosec``, ``string
frame_id`` (uint32 length including the NUL, then the bytes), padding to the alignment of a
uint64 (8 bytes in classic CDR, 4 in XCDR2), then the uint64.
"""

from __future__ import annotations

import dataclasses
import struct

_ENCAPSULATION_BYTES = 4
# representation identifier (second byte): classic CDR BE/LE, PLAIN_CDR2 BE/LE, DELIMIT_CDR2
_CDR1 = {0x00: ">", 0x01: "<"}
_CDR2 = {0x06: ">", 0x07: "<", 0x08: ">", 0x09: "<", 0x0A: ">", 0x0B: "<"}


def sequence_of(raw: bytes) -> int | None:
    """The ``sequence`` field of a serialized message that starts with Header + uint64.

    Args:
        raw: the message as CDR bytes (encapsulation header included).

    Returns:
        The counter, or None when the bytes are too short or of an unknown encapsulation.
    """
    if len(raw) < _ENCAPSULATION_BYTES + 12:
        return None
    kind = raw[1]
    if kind in _CDR1:
        order, align = _CDR1[kind], 8
    elif kind in _CDR2:
        order, align = _CDR2[kind], 4
    else:
        return None
    body = memoryview(raw)[_ENCAPSULATION_BYTES:]
    (length,) = struct.unpack_from(order + "I", body, 8)
    offset = 12 + length
    offset += -offset % align
    if offset + 8 > len(body):
        return None
    return int(struct.unpack_from(order + "Q", body, offset)[0])


@dataclasses.dataclass
class TopicCount:
    """What arrived on one topic.

    Attributes:
        received: messages received.
        first: first sequence seen (None: the type has none).
        last: highest sequence seen.
        missed: sequence numbers skipped between the first and the last one received.
        repeated: messages whose sequence did not advance (a restarted or second publisher).
    """

    received: int = 0
    first: int | None = None
    last: int | None = None
    missed: int = 0
    repeated: int = 0

    def add(self, sequence: int | None) -> None:
        """Count one message with its ``sequence`` (None: not counted for gaps)."""
        self.received += 1
        if sequence is None:
            return
        if self.last is None:
            self.first = self.last = sequence
        elif sequence > self.last:
            self.missed += sequence - self.last - 1
            self.last = sequence
        else:
            self.repeated += 1

    def summary(self) -> dict[str, int | None]:
        """JSON-ready counts."""
        return dataclasses.asdict(self)


class SequenceCounter:
    """Per-topic :class:`TopicCount`; ``sequenced`` names the topics whose type has one."""

    def __init__(self) -> None:
        self.topics: dict[str, TopicCount] = {}
        self.sequenced: set[str] = set()

    def add_topic(self, topic: str, sequenced: bool) -> None:
        """Start counting ``topic``."""
        self.topics.setdefault(topic, TopicCount())
        if sequenced:
            self.sequenced.add(topic)

    def add(self, topic: str, raw: bytes) -> None:
        """Count one serialized message of ``topic``."""
        sequence = sequence_of(raw) if topic in self.sequenced else None
        self.topics.setdefault(topic, TopicCount()).add(sequence)

    def lines(self) -> list[str]:
        """One line per topic: received, and missed where the type has a sequence."""
        out = []
        for topic, count in sorted(self.topics.items()):
            line = f"{topic}: {count.received} received"
            if topic in self.sequenced and count.first is not None:
                line += (f", sequence {count.first}..{count.last}, {count.missed} missed"
                         + (f", {count.repeated} not advancing" if count.repeated else ""))
                if count.first > 1:
                    line += f" (recording began after sequence {count.first - 1})"
            out.append(line)
        return out

    def total_missed(self) -> int:
        """Messages missed over every topic."""
        return sum(c.missed for c in self.topics.values())
