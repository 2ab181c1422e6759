"""The recorder's child process: the MCAP file, JSON encoding and compression.

``python -P -m dlod.record.sink DATA_FD STATUS_FD``, started by :mod:`dlod.record.writer`.
Only the standard library and ``mcap`` are imported here, so the child starts quickly (OpenCV
when the first image to encode comes). The parent sends ``(path, options, clock_offset_ns,
metadata)`` first, then batches of items:

- ``("c", topic, schema_name, schema_json, metadata, stamp)``: a channel, before its first
  message;
- ``("m", topic, stamp_s, publish_s, payload)``: a message, a dict the child encodes as JSON;
- ``("f", topic, stamp_s, publish_s, frame_id, format, data)``: a compressed image;
- ``("i", topic, stamp_s, publish_s, frame_id, quality, image)``: an image to encode as JPEG;
- ``("d", name, data)``: a metadata record;
- ``("x", stats)``: the end; ``stats`` (the parent's counts) go into ``dlod.recording.end``.

The child reports on a second pipe: ``("ready", None)`` once the file is open, or
``("error", text)``; ``("status", counts)`` after each flush; ``("closed", counts)`` at the end.
"""

from __future__ import annotations

import base64
import enum
import json
import os
import select
import signal
import sys
import time
from collections.abc import Mapping, Sequence
from multiprocessing.connection import Connection
from typing import IO, Any

from mcap.writer import CompressionType, Writer

from dlod import __version__

RECORDING_METADATA = "dlod.recording"
END_METADATA = "dlod.recording.end"
SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"
_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}
_NS = 1_000_000_000


class _Closed(Exception):  # noqa: N818 (internal signal: the parent sent the end)
    pass


def main(arguments: Sequence[str]) -> None:
    """``python -m dlod.record.sink DATA_FD STATUS_FD``: the pipes from and to the parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    data = Connection(int(arguments[0]), writable=False)
    status = Connection(int(arguments[1]), readable=False)
    try:
        path, options, clock_offset_ns, metadata = data.recv()
    except EOFError:  # the parent is gone already
        return
    run(path, options, clock_offset_ns, metadata, data, status)


def run(
    path: str,
    options: Mapping[str, Any],
    clock_offset_ns: int,
    metadata: Mapping[str, Mapping[str, str]],
    data: Connection,
    status: Connection,
) -> None:
    """Record until the parent ends the recording or is gone.

    SIGINT and SIGTERM are ignored (see :func:`main`): a terminal's Ctrl-C and systemd's stop
    signal reach every process of the service, and the parent then stops the robot and closes
    the recording. The parent being gone shows as the end of the data pipe, or (should another
    process hold that pipe open) as a new parent process id.
    """
    try:
        sink = _Sink(path, options, clock_offset_ns, metadata)
    except OSError as error:
        _send(status, ("error", error.strerror or str(error)), block=True)
        return
    _send(status, ("ready", None), block=True)
    interval = float(options["flush_interval_s"])
    parent = os.getppid()
    next_flush = time.monotonic() + interval
    try:
        while True:
            if data.poll(max(0.0, next_flush - time.monotonic())):
                sink.take(data.recv())
            if time.monotonic() >= next_flush:
                sink.flush()
                _send(status, ("status", sink.counts()), block=False)
                next_flush = time.monotonic() + interval
                if os.getppid() != parent:  # orphaned: what is in the pipe is all there is
                    while data.poll(0):
                        sink.take(data.recv())
                    break
    except (EOFError, _Closed):  # the parent is gone (its end closed mid-batch), or the end
        pass
    except OSError as error:  # the file: disk full, removed device
        _send(status, ("error", error.strerror or str(error)), block=False)
    except Exception as error:  # noqa: BLE001 (a bug here must not cost the file its end)
        _send(status, ("error", f"recorder failed: {error!r}"), block=False)
    try:
        sink.finish()
    except OSError as error:
        _send(status, ("error", error.strerror or str(error)), block=False)
        return
    _send(status, ("closed", sink.counts()), block=True)


class _Sink:
    """The MCAP writer and the channels registered so far."""

    def __init__(
        self,
        path: str,
        options: Mapping[str, Any],
        clock_offset_ns: int,
        metadata: Mapping[str, Mapping[str, str]],
    ) -> None:
        self._file: IO[bytes] = open(path, "wb")  # noqa: SIM115 (closed in finish)
        self._fsync = bool(options["fsync"])
        self._offset_ns = clock_offset_ns
        self._writer = Writer(
            self._file,
            chunk_size=int(options["chunk_size"]),
            compression=_COMPRESSION[str(options["compression"])],
        )
        self._writer.start(profile="", library=f"dlod {__version__}")
        self._channels: dict[str, tuple[int, str]] = {}
        self._schemas: dict[tuple[str, bytes], int] = {}
        self._sequence: dict[int, int] = {}
        self._written = 0
        self._bytes = 0
        self._unencodable = 0
        self._flushes = 0
        self._end: dict[str, str] = {}
        for name, values in metadata.items():
            self._writer.add_metadata(name, dict(values))

    def take(self, batch: Sequence[tuple[Any, ...]]) -> None:
        """Write a batch of items.

        :raises _Closed: the batch ended the recording.
        """
        for item in batch:
            kind = item[0]
            if kind == "m":
                self._message(item[1], item[2], item[3], item[4])
            elif kind == "f":
                _, topic, stamp_s, publish_s, frame_id, image_format, data = item
                payload = {
                    "frame_id": frame_id,
                    "format": image_format,
                    "data": base64.b64encode(data).decode("ascii"),
                }
                self._message(topic, stamp_s, publish_s, payload)
            elif kind == "i":
                _, topic, stamp_s, publish_s, frame_id, quality, image = item
                data = _jpeg(image, quality)
                if data is None:
                    self._unencodable += 1
                    continue
                payload = {
                    "frame_id": frame_id,
                    "format": "jpeg",
                    "data": base64.b64encode(data).decode("ascii"),
                }
                self._message(topic, stamp_s, publish_s, payload)
            elif kind == "c":
                self._channel(*item[1:])
            elif kind == "d":
                self._writer.add_metadata(item[1], dict(item[2]))
            elif kind == "x":
                self._end = {key: str(value) for key, value in item[1].items()}
                raise _Closed

    def flush(self) -> None:
        """Close the chunk in progress and push everything to the file (and the disk)."""
        self._writer.flush()  # type: ignore[no-untyped-call]
        if self._fsync:
            os.fsync(self._file.fileno())
        self._flushes += 1

    def finish(self) -> None:
        """Write the end's metadata, the summary and the footer; close the file."""
        counts = {key: str(value) for key, value in self.counts().items() if key != "bytes"}
        self._writer.add_metadata(END_METADATA, {**counts, **self._end})
        self._writer.finish()  # type: ignore[no-untyped-call]
        self._file.flush()
        if self._fsync:
            os.fsync(self._file.fileno())
        self._bytes = self._file.tell()
        self._file.close()

    def counts(self) -> dict[str, int]:
        """Messages written, bytes in the file, flushes, messages that were not JSON."""
        return {
            "written": self._written,
            "bytes": self._bytes if self._file.closed else self._file.tell(),
            "flushes": self._flushes,
            "unencodable": self._unencodable,
        }

    def _channel(
        self, topic: str, schema_name: str, schema: bytes, metadata: Mapping[str, str], stamp: str
    ) -> None:
        if topic in self._channels:
            return
        key = (schema_name, schema)
        if key not in self._schemas:
            self._schemas[key] = self._writer.register_schema(schema_name, SCHEMA_ENCODING, schema)
        channel_id = self._writer.register_channel(
            topic, MESSAGE_ENCODING, self._schemas[key], dict(metadata)
        )
        self._channels[topic] = (channel_id, stamp)

    def _message(
        self, topic: str, stamp_s: float, publish_s: float, payload: Mapping[str, Any]
    ) -> None:
        if topic not in self._channels:  # never registered: the parent's mistake, not ours
            self._unencodable += 1
            return
        channel_id, stamp = self._channels[topic]
        log_ns = self._ns(stamp_s)
        if stamp == "stamp_s":
            message = {"stamp_s": stamp_s, **payload}
        else:
            message = {"timestamp": {"sec": log_ns // _NS, "nsec": log_ns % _NS}, **payload}
        try:
            data = _encode(message)
        except (TypeError, ValueError):
            self._unencodable += 1
            return
        sequence = self._sequence.get(channel_id, 0)
        self._sequence[channel_id] = sequence + 1
        self._writer.add_message(
            channel_id, log_time=log_ns, data=data, publish_time=self._ns(publish_s),
            sequence=sequence,
        )  # fmt: skip
        self._written += 1

    def _ns(self, stamp_s: float) -> int:
        return max(0, round(stamp_s * _NS) + self._offset_ns)


def _jpeg(image: Any, quality: int) -> bytes | None:  # noqa: ANN401 (a numpy array)
    """The image as JPEG; OpenCV is imported on the first one."""
    from dlod.drivers.camera.codec import encode_jpeg

    return encode_jpeg(image, quality)


def _encode(message: Mapping[str, Any]) -> bytes:
    """Compact JSON; NaN and infinities (not JSON) become null."""
    try:
        text = json.dumps(message, separators=(",", ":"), allow_nan=False, default=_plain)
    except ValueError:
        text = json.dumps(_finite(message), separators=(",", ":"), allow_nan=False)
    return text.encode()


def _plain(value: object) -> object:
    """numpy scalars and arrays, enums; anything else is refused (TypeError)."""
    if isinstance(value, enum.Enum):
        return value.value
    for method in ("tolist", "item"):  # numpy, without importing it
        if hasattr(value, method):
            return getattr(value, method)()
    raise TypeError(f"{type(value).__name__} is not JSON")


def _finite(value: object) -> object:
    if not isinstance(value, str | bytes | int | float | Mapping | list | tuple | None):
        value = _plain(value)
    if isinstance(value, float):
        return value if value - value == 0.0 else None  # NaN and inf fail this
    if isinstance(value, Mapping):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(item) for item in value]
    return value


def _send(connection: Connection, message: tuple[str, Any], block: bool) -> None:
    """Report to the parent; never blocks unless ``block`` (the pipe has room for a report)."""
    try:
        if not block and not select.select([], [connection.fileno()], [], 0)[1]:
            return
        connection.send(message)
    except (OSError, ValueError):  # the parent is gone
        pass


if __name__ == "__main__":
    main(sys.argv[1:])
