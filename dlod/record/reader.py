"""Reading a recording back, also one that is still being written or was cut short.

The file is read from the start, record by record (mcap's ``StreamReader``), so it needs no
summary: a recording whose processes were killed, or that is still open, reads up to its last
complete chunk, and ``complete`` says whether the summary and footer were there.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zstandard
from mcap.exceptions import InvalidMagic, McapError
from mcap.records import Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from dlod.errors import RecordingFileError

MAGIC = b"\x89MCAP0\r\n"
"""The first 8 bytes of an MCAP file (version 0)."""
RECORD_SIZE_LIMIT = 1 << 30
"""Bytes: no record of a dlod recording comes near (chunks are about 1 MiB); a larger length
is a damaged file, not a reason to allocate it."""


@dataclass(frozen=True, slots=True)
class RecordedMessage:
    """One message: its topic, MCAP times (wall-clock ns), place in the file and JSON."""

    topic: str
    position: int  # 0, 1, 2, ... over all messages of the file, in file order
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: dict[str, Any]


@dataclass(frozen=True, slots=True)
class TopicInfo:
    """A channel of the recording."""

    topic: str
    schema_name: str
    schema_encoding: str
    message_encoding: str
    metadata: dict[str, str]
    messages: int  # in the part that was read


@dataclass
class Recording:
    """What a file holds: messages by topic (in file order), channels and metadata."""

    path: Path
    complete: bool  # the summary and footer were read: the recorder closed the file
    messages: dict[str, list[RecordedMessage]] = field(default_factory=dict)
    topics: dict[str, TopicInfo] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    schemas: dict[str, dict[str, Any]] = field(default_factory=dict)  # by schema name
    stopped_at: str = ""  # why reading stopped early, for a file that is not complete

    def of(self, topic: str) -> list[RecordedMessage]:
        """The messages of ``topic`` (none if it has none)."""
        return self.messages.get(topic, [])


def read_recording(path: Path | str, topics: Collection[str] | None = None) -> Recording:
    """Read ``path``; decode the messages of ``topics`` (all if None; channels and metadata
    are always read).

    :raises RecordingFileError: the file does not exist, or is not an MCAP file.
    """
    path = Path(path)
    try:
        stream = path.open("rb")
    except OSError as error:
        raise RecordingFileError(path, error.strerror or str(error)) from None
    with stream:
        head = stream.read(len(MAGIC))
        if not head:
            raise RecordingFileError(path, "empty file, not an MCAP recording")
        if head != MAGIC[: len(head)] or len(head) < len(MAGIC):
            raise RecordingFileError(path, "not an MCAP file (no MCAP magic)")
        stream.seek(0)
        reader = StreamReader(stream, record_size_limit=RECORD_SIZE_LIMIT)
        return _read(path, reader, topics)


def _read(path: Path, reader: StreamReader, topics: Collection[str] | None) -> Recording:
    recording = Recording(path, complete=False)
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    counts: dict[int, int] = {}
    position = 0
    records = reader.records
    try:
        for record in records:
            if isinstance(record, Message):
                channel = channels.get(record.channel_id)
                if channel is None:
                    continue
                counts[channel.id] = counts.get(channel.id, 0) + 1
                if topics is None or channel.topic in topics:
                    found = recording.messages.setdefault(channel.topic, [])
                    found.append(_decoded(record, channel, position))
                position += 1
            elif isinstance(record, Channel):
                channels.setdefault(record.id, record)
            elif isinstance(record, Schema):
                schemas.setdefault(record.id, record)
            elif isinstance(record, Metadata):
                recording.metadata[record.name] = dict(record.metadata)
            elif isinstance(record, Footer):
                recording.complete = True
    except InvalidMagic:  # after the footer: the end is damaged, everything before it counts
        recording.complete = False
        recording.stopped_at = "damaged end"
    except (McapError, struct.error, zstandard.ZstdError, ValueError, RuntimeError) as error:
        recording.stopped_at = f"{type(error).__name__}: {error}".rstrip(": ")
    _describe(recording, channels, schemas, counts)
    return recording


def _decoded(record: Message, channel: Channel, position: int) -> RecordedMessage:
    try:
        data = json.loads(record.data)
    except (UnicodeDecodeError, json.JSONDecodeError):
        data = {}
    return RecordedMessage(
        channel.topic,
        position,
        record.log_time,
        record.publish_time,
        record.sequence,
        data if isinstance(data, dict) else {"value": data},
    )


def _describe(
    recording: Recording,
    channels: dict[int, Channel],
    schemas: dict[int, Schema],
    counts: dict[int, int],
) -> None:
    for channel in channels.values():
        found = schemas.get(channel.schema_id)
        name = found.name if found is not None else ""
        recording.topics[channel.topic] = TopicInfo(
            channel.topic,
            name,
            found.encoding if found is not None else "",
            channel.message_encoding,
            dict(channel.metadata),
            counts.get(channel.id, 0),
        )
        if found is not None and found.encoding == "jsonschema" and name not in recording.schemas:
            try:
                recording.schemas[name] = json.loads(found.data)
            except (UnicodeDecodeError, json.JSONDecodeError):
                recording.schemas[name] = {}
