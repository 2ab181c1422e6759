"""The camera as an asyncio newest-frame stream.

::

    async with Camera(config) as camera:
        frame = await camera.next_frame()  # the newest frame not seen yet
        async for frame in camera:  # each newest frame; skipped ones count as dropped
            ...
        frame = camera.fresh()  # for a control loop: newest, or LinkLostError if stale

Capture runs in a :class:`~dlod.drivers.camera.source.FrameSource` thread; the worker wakes
the loop with ``call_soon_threadsafe``, and what it reports (a failed open or read, a
reconnect, a recording's end) becomes a :class:`CameraEvent` there. A watchdog task reports
the link lost when the newest frame gets older than ``max_frame_age_s``, and restored when
frames come back.
"""

from __future__ import annotations

import asyncio
import contextlib
import enum
import logging
import time
from collections.abc import AsyncIterator
from dataclasses import dataclass

from dlod.drivers.base import Device, DeviceEvent
from dlod.drivers.camera.config import CameraConfig
from dlod.drivers.camera.source import (
    JOIN_POLL_S,
    Frame,
    FrameSource,
    OpenCapture,
    SourceState,
    open_capture,
)
from dlod.drivers.stats import DeviceStats, LatencyStats
from dlod.errors import DeviceError, DeviceTimeoutError, LinkLostError

_logger = logging.getLogger(__name__)

WATCHDOG_CHECKS_PER_AGE = 4  # the watchdog looks this often per max_frame_age_s


class CameraEventKind(enum.Enum):
    """What happened."""

    OPEN_FAILED = "open failed"  # the source did not open (the worker tries again, backing off)
    READ_FAILED = "read failed"  # the link failed while streaming (the worker reopens)
    RECONNECTED = "reconnected"  # frames again after a reopen
    LINK_LOST = "link lost"  # the newest frame is older than max_frame_age_s: act on it
    LINK_RESTORED = "link restored"  # fresh frames again
    ENDED = "ended"  # a recording reached its end
    FAILED = "failed"  # the worker ended on an unexpected error


_FAILURES = {
    "open_failures": CameraEventKind.OPEN_FAILED,
    "read_failures": CameraEventKind.READ_FAILED,
}
"""The source's failure counters and the events they are."""


@dataclass(frozen=True)
class CameraEvent(DeviceEvent):
    """One event of the camera; ``error`` is set for every problem."""


@dataclass(frozen=True, kw_only=True)
class CameraStats(DeviceStats):
    """Live statistics of a camera; times in seconds, ``age_s`` infinite before any frame.

    ``received``: frames captured; ``interval``: between consecutive captures; ``latency``:
    capture to the consumer (:meth:`Camera.next_frame`); ``link_losses``: times the newest
    frame got older than ``max_frame_age_s``.
    """

    state: SourceState
    dropped: int  # captured but overwritten before the consumer took them
    reconnects: int  # successful reopens after the link failed
    open_failures: int
    read_failures: int  # the link failing while streaming (or a recording ending)
    width_px: int
    height_px: int
    fourcc: str  # as the source reports it; "" when it does not say
    source_fps_hz: float  # as the source reports it; 0 when it does not say
    last_error: str | None


class Camera(Device[Frame]):
    """A camera's newest frames, for one consumer on one event loop.

    :param config: the ``[camera]`` section.
    :param name: the device name in errors, logs and thread and task names.
    :param opener: builds the capture (``cv2.VideoCapture`` by default).
    """

    def __init__(
        self, config: CameraConfig, *, name: str = "camera", opener: OpenCapture = open_capture
    ) -> None:
        super().__init__(name, _logger)
        self.config = config
        self._source = FrameSource(config, name=name, on_event=self._from_worker, opener=opener)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._wake = asyncio.Event()
        self._watchdog: asyncio.Task[None] | None = None
        self._stale = False
        self._link_losses = 0
        self._latency = LatencyStats(capacity=1000)
        self._reported = self._source.state

    async def open(self) -> None:
        """Start capturing and wait for the first frame.

        :raises ~dlod.errors.DeviceTimeoutError: no frame within ``open_timeout_s``; the
            cause carries OpenCV's last complaint.
        :raises ~dlod.errors.ConfigError: the source is a recording that does not exist.
        :raises ~dlod.errors.DeviceError: the capture thread failed on an unexpected error.
        """
        await super().open()

    async def _open(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._source.start()
        await self._first_frame()
        self._watchdog = self._loop.create_task(self._watch(), name=f"{self.name}: watchdog")

    async def _close(self) -> None:
        """Stop the watchdog and the worker and wait for both."""
        self._wake.set()
        if self._watchdog is not None:
            self._watchdog.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._watchdog
        self._source.stop()
        try:
            await self._worker_ended()
        finally:
            self._wake.set()
        self._source.close()  # joins at once: the worker has ended
        # (cancelled, close() leaves the stopped worker to end after its blocked read on its
        # own: joining here would block the event loop, and the RSI replies with it)

    async def next_frame(self, timeout_s: float | None = None) -> Frame:
        """The newest frame not returned before; waits for one (across reconnects).

        :raises ~dlod.errors.DeviceTimeoutError: none within ``timeout_s``.
        :raises ~dlod.errors.LinkLostError: the camera was closed or the recording ended.
        :raises ~dlod.errors.DeviceError: the driver is not open, or the capture thread failed
            on an unexpected error.
        """
        if not self._opened:
            raise self._not_open()
        self._raise_if_over()
        try:
            async with asyncio.timeout(timeout_s):
                while (frame := self._source.take()) is None:
                    self._raise_if_over()
                    self._wake.clear()
                    await self._wake.wait()
        except TimeoutError:
            raise DeviceTimeoutError(self.name, "a new frame", timeout_s or 0.0) from None
        self._latency.add(time.monotonic() - frame.capture_s)
        return frame

    def __aiter__(self) -> AsyncIterator[Frame]:
        return self._frames()

    @property
    def max_age_s(self) -> float:
        """A frame older than ``max_frame_age_s`` is stale."""
        return self.config.max_frame_age_s

    @property
    def stale(self) -> bool:
        """True while the watchdog sees the newest frame older than ``max_frame_age_s``."""
        return self._stale

    def stats(self) -> CameraStats:
        """The live statistics (rates, drops, reconnects, age of the newest frame)."""
        source = self._source.stats()
        return CameraStats(
            device=self.name,
            link_up=source.state is SourceState.STREAMING and not self._stale,
            received=source.frames,
            rate_hz=source.rate_hz,
            age_s=source.age_s,
            interval=source.interval,
            latency=self._latency.summary(),
            link_losses=self._link_losses,
            dropped_events=self._dropped_events,
            state=source.state,
            dropped=source.dropped,
            reconnects=source.reconnects,
            open_failures=source.open_failures,
            read_failures=source.read_failures,
            width_px=source.width_px,
            height_px=source.height_px,
            fourcc=source.fourcc,
            source_fps_hz=source.source_fps_hz,
            last_error=source.last_error,
        )

    def _newest(self) -> tuple[Frame, float] | None:
        frame = self._source.latest()
        return None if frame is None else (frame, frame.capture_s)

    def _why_silent(self) -> str:
        return f"; {self._source.last_error or 'no error reported'}"

    async def _frames(self) -> AsyncIterator[Frame]:
        """Each newest frame until close() or the end of a recording."""
        while True:
            try:
                yield await self.next_frame()
            except LinkLostError:
                if self._closed or self._source.state is SourceState.ENDED:
                    return
                raise

    async def _first_frame(self) -> None:
        """Wait until the source delivers a frame (without taking it)."""
        timeout_s = self.config.open_timeout_s
        try:
            async with asyncio.timeout(timeout_s):
                while self._source.latest() is None:
                    self._raise_if_over()
                    self._wake.clear()
                    await self._wake.wait()
        except TimeoutError:
            reason = self._source.last_error or "no frame arrived"
            request = f"opening {self.config.source}"
            raise DeviceTimeoutError(self.name, request, timeout_s, reason) from None

    async def _worker_ended(self) -> None:
        """Wait, without blocking the loop, for the worker to end (at most one blocked read)."""
        while self._source.running:
            self._wake.clear()
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(JOIN_POLL_S):
                    await self._wake.wait()

    def _raise_if_over(self) -> None:
        """LinkLostError once no frame can come any more; DeviceError if capture failed."""
        if self._closed:
            raise LinkLostError(self.name, "the camera is closed")
        if self._source.state is SourceState.ENDED:
            raise LinkLostError(self.name, f"the recording {self.config.source} ended")
        if self._source.state is SourceState.FAILED:
            raise DeviceError(self.name, f"capture failed: {self._source.last_error}")

    async def _watch(self) -> None:
        """Report the newest frame getting too old (link lost), and fresh frames again."""
        max_age_s = self.config.max_frame_age_s
        while True:
            await asyncio.sleep(max_age_s / WATCHDOG_CHECKS_PER_AGE)
            age = self._source.age_s()
            if age > max_age_s and not self._stale:
                self._stale = True
                self._link_losses += 1
                why = self._source.last_error or self._source.state.value
                message = f"no frame for {age * 1000:.0f} ms ({why})"
                self._event(
                    CameraEventKind.LINK_LOST, message, LinkLostError(self.name, message, age)
                )
            elif age <= max_age_s and self._stale:
                self._stale = False
                self._event(CameraEventKind.LINK_RESTORED, "frames again")

    def _from_worker(self) -> None:
        """Called in the worker thread: wake the consumer, and look at the news on the loop."""
        if self._loop is None:
            return
        with contextlib.suppress(RuntimeError):  # the loop is closed: nobody is waiting
            self._loop.call_soon_threadsafe(self._worker_news)

    def _worker_news(self) -> None:
        """On the loop: wake the consumer; each new failure, reconnect or end is an event."""
        self._wake.set()
        state_before, state = self._reported, self._source.state
        self._reported = state
        for counter, message in self._source.take_news():  # in the order they happened
            if counter == "reconnects":
                self._event(CameraEventKind.RECONNECTED, message)
            else:
                kind = _FAILURES[counter]
                self._event(kind, message, DeviceError(self.name, message))
        error = self._source.last_error or "no error reported"
        if state is not state_before and state is SourceState.ENDED:
            self._event(CameraEventKind.ENDED, f"the recording {self.config.source} ended")
        if state is not state_before and state is SourceState.FAILED:
            message = f"capture failed: {error}"
            self._event(CameraEventKind.FAILED, message, DeviceError(self.name, message))

    def _event(self, kind: CameraEventKind, message: str, error: DeviceError | None = None) -> None:
        self._emit(CameraEvent(self.name, kind, message, time.monotonic(), error))
