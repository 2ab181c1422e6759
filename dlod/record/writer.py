"""Recording to MCAP without slowing the control loop: :class:`Recorder`.

::

    async with Recorder("run.mcap", metadata={DETECTORS_METADATA: params}) as recorder:
        recorder.record(WRENCH, sample.stamp_s, wrench_message(sample.raw, sample.tared))
        recorder.record_image(frame.capture_s, frame.image)  # JPEG encoded in the child
        ...  # the control loop
    # closed: everything recorded is in the file, with its summary; recorder.stats()

**Two processes.** :meth:`Recorder.record` puts a tuple on an in-process queue and returns: no
serialisation, no I/O, 1-2 µs (the builders of :mod:`dlod.record.messages` take 2-5 µs more).
A sender thread takes batches off the queue and pickles them onto a pipe to a child process,
which owns the file: JSON encoding, base64 for frames, chunk compression (zstd by default) and
the MCAP writer all happen there (:mod:`dlod.record.sink`). The sender holds the GIL only to
pickle a batch, about 8 µs for a tick's ten messages.

The child is a fresh interpreter (``python -P -m dlod.record.sink``), as multiprocessing's
``spawn`` would start it, but not through it: ``spawn`` re-imports the parent's ``__main__``
in the child, which starts a second recorder from any script without a ``__main__`` guard;
and this way the child holds exactly its two pipes.

**Guarantees** (tested in ``tests/test_record.py``):

- *flush*: the child closes the chunk in progress and flushes the file every
  ``flush_interval_s`` (0.5 s; at most 1 s), so what was recorded up to a second ago is in the
  file, readable with a linear scan while the recording goes on (:mod:`dlod.record.reader`).
  The file is flushed to the operating system; ``fsync=True`` also forces it to the disk.
- *the control process dies* (an exception that escapes everything, SIGKILL): the child sees
  its end of the pipe close, writes what had reached it, then the summary and the footer. The
  file is a complete MCAP up to what the sender had sent, which lags the loop by a few ms.
- *both die* (kill -9 of the group, power cut): the file ends without its summary. Everything
  flushed is still read by :func:`dlod.record.reader.read_recording` (``complete`` is False);
  ``mcap recover`` rewrites such a file for Foxglove.
- *signals*: the child runs in a session of its own, so a terminal's Ctrl-C reaches only the
  control process, and it ignores SIGTERM and SIGINT, which systemd sends to every process of
  the service. The control process stops the robot, records why, and closes the recording;
  :meth:`close` is also registered with :mod:`atexit`, for an exception nobody caught.

**Full queue.** Nothing ever waits. When the child falls behind (a slow disk) the queue fills,
and what does not fit is dropped and counted (:class:`RecorderStats`): frames once
``frame_capacity`` are in flight or the queue is half full, per-tick data once it is full, and
events, states and log lines (``Tier.CRITICAL``) only beyond ``CRITICAL_FACTOR`` times its
capacity, when the child is stuck altogether.
"""

from __future__ import annotations

import asyncio
import atexit
import contextlib
import enum
import os
import queue
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from multiprocessing.connection import Connection
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from dlod import __version__
from dlod.errors import OutputError
from dlod.record import schema, sink
from dlod.record.schema import Channel, Tier

CRITICAL_FACTOR = 10
"""Critical messages are refused only beyond this many times the queue's capacity: the child
is then stuck (a disk that does not answer), and memory must stay bounded."""
BATCH_ITEMS = 512
"""Items per pickled batch: a few ticks' worth, one write to the pipe."""
BATCH_FRAMES = 4
"""Frames per batch: about 200 kB of JPEG (4 MB of 640 x 480 BGR), never much memory."""
POLL_S = 0.1
"""The sender wakes at least this often to read the child's reports."""


class RecorderConfig(BaseModel):
    """How a :class:`Recorder` writes (a ``[record]`` section of the cell's TOML file)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    flush_interval_s: float = Field(0.5, gt=0.0, le=1.0)
    """The chunk in progress is closed and the file flushed this often."""
    compression: Literal["zstd", "lz4", "none"] = "zstd"
    """Chunk compression; mcap-python brings zstandard and lz4 with it."""
    chunk_size: int = Field(1 << 20, ge=1 << 10, le=1 << 28)
    """Bytes after which a chunk closes before its flush is due (frames at 25 Hz fill 1 MiB
    in about a second)."""
    queue_capacity: int = Field(20_000, ge=16, le=10_000_000)
    """Messages waiting for the child: about ten seconds of a 100 Hz loop's ticks."""
    frame_capacity: int = Field(25, ge=1, le=10_000)
    """Frames waiting for the child: one second of camera at 25 Hz."""
    fsync: bool = False
    """Force each flush to the disk, not only to the operating system."""
    start_timeout_s: float = Field(10.0, gt=0.0, le=600.0)
    """The child must have opened the file by then (it starts a Python interpreter)."""
    close_timeout_s: float = Field(10.0, gt=0.0, le=600.0)
    """The child must have written the rest and closed the file by then, or it is killed."""


@dataclass(frozen=True)
class RecorderStats:
    """A recorder's counts; ``written`` and ``bytes_written`` as of the child's last report
    (every flush, and at the end)."""

    recorded: int  # messages and frames accepted by record() / record_frame()
    written: int  # messages in the file
    dropped_frames: int
    dropped_data: int
    dropped_critical: int  # only when the child is stuck (CRITICAL_FACTOR)
    queue_depth: int  # messages waiting now
    queue_peak: int
    bytes_written: int
    flushes: int
    running: bool  # the child is recording
    error: str | None  # why it stopped early, if it did

    @property
    def dropped(self) -> int:
        """Messages and frames dropped, all tiers."""
        return self.dropped_frames + self.dropped_data + self.dropped_critical


class _State(enum.Enum):
    NEW = "new"  # built; open() or async with starts it
    OPEN = "open"  # the child has the file open; record() accepts
    CLOSING = "closing"  # close() under way; record() refuses
    CLOSED = "closed"  # the file is complete (or the child failed); close() does nothing


@dataclass
class _Child:
    """The child process and the parent's ends of its two pipes."""

    process: subprocess.Popen[bytes]
    data: Connection  # to the child
    status: Connection  # from the child


_END = ("end",)  # on the queue after the last message


class Recorder:
    """Records channels of :mod:`dlod.record.schema` to an MCAP file in a child process.

    ``clock`` is the clock of the stamps passed to :meth:`record` (``time.monotonic`` or the
    simulated clock's ``now``); the offset to wall time is taken from it at :meth:`open`.
    ``metadata`` are MCAP metadata records written first (name to string pairs), e.g. the
    detectors' parameters (:func:`dlod.record.messages.detectors_metadata`).
    """

    def __init__(
        self,
        path: Path | str,
        config: RecorderConfig | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
        metadata: Mapping[str, Mapping[str, str]] | None = None,
    ) -> None:
        self.path = Path(path)
        self.config = config or RecorderConfig()
        self.clock_offset_ns = 0  # wall-clock ns minus the clock's, from open()
        self._clock = clock
        self._metadata = {name: dict(values) for name, values in (metadata or {}).items()}
        self._state = _State.NEW
        self._queue: queue.SimpleQueue[tuple[Any, ...]] = queue.SimpleQueue()
        self._tiers: dict[str, Tier] = {}
        self._frames_in = 0  # written by the producers only
        self._frames_out = 0  # written by the sender only
        self._recorded = 0
        self._dropped = dict.fromkeys(Tier, 0)
        self._peak = 0
        self._child_counts: dict[str, int] = {}
        self._error: str | None = None
        self._child: _Child | None = None
        self._sender = threading.Thread(
            target=self._send_loop, name=f"dlod recorder {self.path.name}: sender", daemon=True
        )

    # Life cycle

    def open(self) -> Recorder:
        """Start the child and wait until it has the file open.

        :raises OutputError: the file cannot be written, or the child did not start.
        :raises RuntimeError: opened before.
        """
        child = self._start()
        self._take_ready(child, child.status.poll(self.config.start_timeout_s))
        return self

    def close(self) -> RecorderStats:
        """Write everything recorded, the summary and the footer; stop the child. Safe to call
        twice; returns the final counts."""
        child = self._begin_close()
        if child is not None:
            deadline = time.monotonic() + self.config.close_timeout_s
            self._sender.join(max(0.0, deadline - time.monotonic()))
            with contextlib.suppress(subprocess.TimeoutExpired):
                child.process.wait(max(0.0, deadline - time.monotonic()))
            self._end_close(child)
        return self.stats()

    async def aclose(self) -> RecorderStats:
        """:meth:`close` without blocking the event loop."""
        child = self._begin_close()
        if child is not None:
            deadline = time.monotonic() + self.config.close_timeout_s
            while self._sender.is_alive() or child.process.poll() is None:
                if time.monotonic() > deadline:  # a thread and a process: no event to await
                    break
                await asyncio.sleep(0.02)
            self._end_close(child)
        return self.stats()

    def __enter__(self) -> Recorder:
        return self.open()

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()

    async def __aenter__(self) -> Recorder:
        child = self._start()
        deadline = time.monotonic() + self.config.start_timeout_s
        while not child.status.poll(0):  # a pipe from another process
            if time.monotonic() > deadline:
                break
            await asyncio.sleep(0.01)
        self._take_ready(child, child.status.poll(0))
        return self

    async def __aexit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        await self.aclose()

    # Recording (the control loop's side: never blocks, never raises for a full queue)

    def record(self, topic: str, stamp_s: float, message: dict[str, Any]) -> bool:
        """Queue ``message`` for ``topic``, stamped ``stamp_s`` on the recorder's clock.

        Returns False if it was dropped (queue full for its tier) or the recorder is not open.
        The dict is serialised later: do not change it afterwards.

        :raises ValueError: ``topic`` is not a topic of :mod:`dlod.record.schema`.
        """
        tier = self._tiers.get(topic) or self._register(topic)
        if not self._admit(tier):
            return False
        self._queue.put(("m", topic, stamp_s, self._clock(), message))
        return True

    def record_frame(
        self, stamp_s: float, data: bytes, frame_id: str = "camera", image_format: str = "jpeg"
    ) -> bool:
        """Queue a compressed camera frame for ``/camera/jpeg`` (``foxglove.CompressedImage``);
        False if it was dropped."""
        tier = self._tiers.get(schema.CAMERA) or self._register(schema.CAMERA)
        if not self._admit(tier):
            return False
        self._frames_in += 1
        self._queue.put(("f", schema.CAMERA, stamp_s, self._clock(), frame_id, image_format, data))
        return True

    def record_image(
        self, stamp_s: float, image: NDArray[np.uint8], frame_id: str = "camera", quality: int = 85
    ) -> bool:
        """Queue a BGR (or grey) image, as the camera driver delivers it, for ``/camera/jpeg``;
        the child encodes it as JPEG of this ``quality``. False if it was dropped. The array is
        pickled later: do not write into it afterwards."""
        tier = self._tiers.get(schema.CAMERA) or self._register(schema.CAMERA)
        if not self._admit(tier):
            return False
        self._frames_in += 1
        self._queue.put(("i", schema.CAMERA, stamp_s, self._clock(), frame_id, quality, image))
        return True

    def add_metadata(self, name: str, data: Mapping[str, str]) -> bool:
        """Queue an MCAP metadata record (never dropped while the recorder is open)."""
        if self._state is not _State.OPEN:
            return False
        self._queue.put(("d", name, {str(key): str(value) for key, value in data.items()}))
        return True

    # State

    @property
    def is_open(self) -> bool:
        """The recorder accepts messages."""
        return self._state is _State.OPEN

    @property
    def pid(self) -> int | None:
        """The child process's id (None before it starts)."""
        return self._child.process.pid if self._child is not None else None

    def stats(self) -> RecorderStats:
        """The counts so far (see :class:`RecorderStats`)."""
        counts = self._child_counts
        depth = self._queue.qsize() if self._state is _State.OPEN else 0
        child = self._child
        return RecorderStats(
            recorded=self._recorded,
            written=counts.get("written", 0),
            dropped_frames=self._dropped[Tier.FRAME],
            dropped_data=self._dropped[Tier.DATA],
            dropped_critical=self._dropped[Tier.CRITICAL],
            queue_depth=depth,
            queue_peak=max(self._peak, depth),
            bytes_written=counts.get("bytes", 0),
            flushes=counts.get("flushes", 0),
            running=child is not None
            and self._state is not _State.CLOSED
            and child.process.poll() is None,
            error=self._error,
        )

    # Private: the control process's side

    def _register(self, topic: str) -> Tier:
        found = schema.channel(topic)
        if self._state is _State.OPEN:
            self._queue.put(_channel_item(found))
        self._tiers[topic] = found.tier
        return found.tier

    def _admit(self, tier: Tier) -> bool:
        if self._state is not _State.OPEN:
            return False
        depth = self._queue.qsize()
        capacity = self.config.queue_capacity
        if self._error is not None:  # the child is gone: nothing reaches the file
            full = True
        elif tier is Tier.FRAME:
            full = (
                self._frames_in - self._frames_out >= self.config.frame_capacity
                or depth >= capacity // 2
            )
        elif tier is Tier.DATA:
            full = depth >= capacity
        else:
            full = depth >= CRITICAL_FACTOR * capacity
        if full:
            self._dropped[tier] += 1
            return False
        self._recorded += 1
        if depth >= self._peak:
            self._peak = depth + 1
        return True

    def _start(self) -> _Child:
        if self._state is not _State.NEW:
            raise RuntimeError(f"{self.path}: a recorder opens once")
        data_read, data_write = os.pipe()
        status_read, status_write = os.pipe()
        wall_ns, now_s = time.time_ns(), self._clock()
        self.clock_offset_ns = wall_ns - round(now_s * 1e9)
        try:
            process = subprocess.Popen(  # noqa: S603 (our own interpreter and module)
                [sys.executable, "-P", "-m", sink.__name__, str(data_read), str(status_write)],
                pass_fds=(data_read, status_write),
                stdin=subprocess.DEVNULL,
                env=_child_environment(),
                start_new_session=True,  # a terminal's Ctrl-C is for the control process
            )
        except OSError as error:
            for fd in (data_write, status_read):
                os.close(fd)
            raise OutputError(self.path, f"cannot start the recorder: {error}") from None
        finally:
            os.close(data_read)  # the child's ends: a pipe closes when either side is gone
            os.close(status_write)
        child = _Child(
            process, Connection(data_write, readable=False), Connection(status_read, writable=False)
        )
        self._child = child
        metadata = {sink.RECORDING_METADATA: self._recording_metadata(wall_ns), **self._metadata}
        with contextlib.suppress(OSError):  # a child that died at once is reported as such
            child.data.send(
                (str(self.path), self.config.model_dump(), self.clock_offset_ns, metadata)
            )
        return child

    def _recording_metadata(self, wall_ns: int) -> dict[str, str]:
        started = datetime.fromtimestamp(wall_ns / 1e9, tz=UTC)
        return {
            "dlod_version": __version__,
            "clock_offset_ns": str(self.clock_offset_ns),
            "clock": getattr(self._clock, "__qualname__", repr(self._clock)),
            "started_utc": started.isoformat(timespec="milliseconds"),
            "host": socket.gethostname(),
        }

    def _take_ready(self, child: _Child, arrived: bool) -> None:
        report: tuple[str, Any] = ("error", "the recorder did not start in time")
        if arrived:
            try:
                report = child.status.recv()
            except EOFError:
                report = ("error", f"the recorder exited (status {child.process.poll()})")
        if report[0] != "ready":
            self._state = _State.CLOSED
            self._error = str(report[1])
            self._stop(child)
            child.data.close()
            child.status.close()
            raise OutputError(self.path, self._error)
        self._state = _State.OPEN
        for topic in self._tiers:  # topics seen before open
            self._queue.put(_channel_item(schema.channel(topic)))
        self._sender.start()
        atexit.register(self.close)

    def _begin_close(self) -> _Child | None:
        if self._state is not _State.OPEN:
            return None
        self._state = _State.CLOSING
        self._queue.put(_END)
        return self._child

    def _end_close(self, child: _Child) -> None:
        if child.process.poll() is None:
            self._error = self._error or "the recorder did not close in time: killed"
        self._stop(child)  # a sender stuck on a full pipe fails once the child is gone
        self._sender.join()
        self._read_reports()
        child.data.close()
        child.status.close()
        self._state = _State.CLOSED
        atexit.unregister(self.close)

    def _stop(self, child: _Child) -> None:
        if child.process.poll() is None:
            child.process.kill()  # it ignores SIGTERM (see dlod.record.sink.main)
        child.process.wait()

    # Private: the sender thread

    def _send_loop(self) -> None:
        child = self._child
        ended = child is None
        while not ended:
            batch, frames, ended = self._next_batch()
            if batch and self._error is None and child is not None:
                try:
                    child.data.send(batch)
                except OSError as error:  # the child is gone
                    self._error = f"the recorder stopped: {error.strerror or error}"
            self._frames_out += frames
            self._read_reports()

    def _next_batch(self) -> tuple[list[tuple[Any, ...]], int, bool]:
        """Up to BATCH_ITEMS items (BATCH_FRAMES frames), waiting up to POLL_S for the first;
        whether the end marker came."""
        batch: list[tuple[Any, ...]] = []
        frames = 0
        try:
            item = self._queue.get(timeout=POLL_S)
            while True:
                if item is _END:
                    batch.append(("x", self._end_counts()))
                    return batch, frames, True
                batch.append(item)
                frames += item[0] in ("f", "i")
                if len(batch) >= BATCH_ITEMS or frames >= BATCH_FRAMES:
                    break
                item = self._queue.get_nowait()
        except queue.Empty:
            pass
        return batch, frames, False

    def _end_counts(self) -> dict[str, int]:
        return {
            "recorded": self._recorded,
            "dropped_frames": self._dropped[Tier.FRAME],
            "dropped_data": self._dropped[Tier.DATA],
            "dropped_critical": self._dropped[Tier.CRITICAL],
            "queue_peak": self._peak,
        }

    def _read_reports(self) -> None:
        """Take the child's reports (the sender's job while it runs, then close's)."""
        child = self._child
        if child is None or child.status.closed:
            return
        try:
            while child.status.poll(0):
                kind, value = child.status.recv()
                if kind in ("status", "closed"):
                    self._child_counts = dict(value)
                elif kind == "error":
                    self._error = str(value)
        except (EOFError, OSError):  # the child is gone; its last report was read
            if self._state is _State.OPEN and self._error is None:
                self._error = "the recorder's process ended"


def _child_environment() -> dict[str, str]:
    """The environment, with the folder this dlod was imported from first on the path."""
    root = str(Path(sink.__file__).resolve().parents[2])
    path = os.environ.get("PYTHONPATH")
    return {**os.environ, "PYTHONPATH": root if not path else os.pathsep.join((root, path))}


def _channel_item(found: Channel) -> tuple[Any, ...]:
    return (
        "c",
        found.topic,
        found.schema_name,
        found.schema_data,
        dict(found.metadata),
        found.stamp.value,
    )
