"""The camera as an asyncio newest-frame stream.

::

    async with Camera(config) as camera:
        frame = await camera.next_frame()  # the newest frame not seen yet
        async for frame in camera:  # each newest frame; skipped ones count as dropped
            ...
        frame = camera.fresh_frame()  # for a control loop: newest, or LinkLostError if stale

Capture runs in a :class:`~dlod.drivers.camera.source.FrameSource` thread; the worker wakes
the loop with ``call_soon_threadsafe``. A watchdog task logs when the newest frame gets older
than ``max_frame_age_s`` and when frames come back.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
from collections.abc import AsyncIterator

from dlod.drivers.base import Device
from dlod.drivers.camera.config import CameraConfig
from dlod.drivers.camera.source import (
    JOIN_POLL_S,
    CameraStats,
    Frame,
    FrameSource,
    OpenCapture,
    SourceState,
    open_capture,
)
from dlod.errors import DeviceError, DeviceTimeoutError, LinkLostError

_logger = logging.getLogger(__name__)

WATCHDOG_CHECKS_PER_AGE = 4  # the watchdog looks this often per max_frame_age_s


class Camera(Device):
    """A camera's newest frames, for one consumer on one event loop.

    :param config: the ``[camera]`` section.
    :param name: the device name in errors, logs and thread and task names.
    :param opener: builds the capture (``cv2.VideoCapture`` by default).
    """

    def __init__(
        self, config: CameraConfig, *, name: str = "camera", opener: OpenCapture = open_capture
    ) -> None:
        self.config = config
        self.name = name
        self._opener = opener
        self._source: FrameSource | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._wake = asyncio.Event()
        self._watchdog: asyncio.Task[None] | None = None
        self._stale = False
        self._stale_events = 0
        self._closed = False

    async def open(self) -> None:
        """Start capturing and wait for the first frame.

        :raises ~dlod.errors.DeviceTimeoutError: no frame within ``open_timeout_s``; the
            cause carries OpenCV's last complaint.
        :raises ~dlod.errors.ConfigError: the source is a recording that does not exist.
        :raises ~dlod.errors.DeviceError: the capture thread failed on an unexpected error.
        """
        if self._source is not None or self._closed:
            raise RuntimeError(f"{self.name}: open() once per Camera")
        self._loop = asyncio.get_running_loop()
        self._source = FrameSource(
            self.config, name=self.name, on_event=self._from_worker, opener=self._opener
        )
        self._source.start()
        try:
            await self._first_frame()
        except BaseException:
            await self.close()
            raise
        self._watchdog = self._loop.create_task(self._watch(), name=f"{self.name}: watchdog")

    async def close(self) -> None:
        """Stop the watchdog and the worker and wait for both; safe to call more than once."""
        if self._closed:
            return
        self._closed = True
        self._wake.set()
        if self._watchdog is not None:
            self._watchdog.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._watchdog
        if self._source is not None:
            self._source.stop()
            try:
                await self._worker_ended(self._source)
            finally:
                self._wake.set()
            self._source.close()  # joins at once: the worker has ended
            # (cancelled, close() leaves the stopped worker to end after its blocked read on its
            # own: joining here would block the event loop, and the RSI replies with it)

    async def next_frame(self, timeout_s: float | None = None) -> Frame:
        """The newest frame not returned before; waits for one (across reconnects).

        :raises ~dlod.errors.DeviceTimeoutError: none within ``timeout_s``.
        :raises ~dlod.errors.LinkLostError: the camera was closed or the recording ended.
        :raises ~dlod.errors.DeviceError: the capture thread failed on an unexpected error.
        """
        source = self._opened()
        self._raise_if_over(source)
        try:
            async with asyncio.timeout(timeout_s):
                while (frame := source.take()) is None:
                    self._raise_if_over(source)
                    self._wake.clear()
                    await self._wake.wait()
        except TimeoutError:
            raise DeviceTimeoutError(self.name, "a new frame", timeout_s or 0.0) from None
        return frame

    def fresh_frame(self) -> Frame:
        """The newest frame (seen or not) if it is at most ``max_frame_age_s`` old.

        :raises ~dlod.errors.LinkLostError: no frame yet, or the newest is too old.
        """
        source = self._opened()
        frame = source.latest()
        age = source.age_s()
        if frame is None or age > self.config.max_frame_age_s:
            raise LinkLostError(
                self.name,
                f"no frame for {age * 1000:.0f} ms (limit {self.config.max_frame_age_s * 1000:.0f}"
                f" ms; {source.last_error or 'no error reported'})",
                silence_s=age,
            )
        return frame

    def __aiter__(self) -> AsyncIterator[Frame]:
        return self._frames()

    @property
    def stale(self) -> bool:
        """True while the watchdog sees the newest frame older than ``max_frame_age_s``."""
        return self._stale

    def stats(self) -> CameraStats:
        """The live statistics (rates, drops, reconnects, age of the newest frame)."""
        return dataclasses.replace(self._opened().stats(), stale_events=self._stale_events)

    async def _frames(self) -> AsyncIterator[Frame]:
        """Each newest frame until close() or the end of a recording."""
        while True:
            try:
                yield await self.next_frame()
            except LinkLostError:
                if self._closed or self._opened().state is SourceState.ENDED:
                    return
                raise

    async def _first_frame(self) -> None:
        """Wait until the source delivers a frame (without taking it)."""
        source = self._opened()
        timeout_s = self.config.open_timeout_s
        try:
            async with asyncio.timeout(timeout_s):
                while source.latest() is None:
                    self._raise_if_over(source)
                    self._wake.clear()
                    await self._wake.wait()
        except TimeoutError:
            reason = source.last_error or "no frame arrived"
            request = f"opening {source.config.source}"
            raise DeviceTimeoutError(self.name, request, timeout_s, reason) from None

    async def _worker_ended(self, source: FrameSource) -> None:
        """Wait, without blocking the loop, for the worker to end (at most one blocked read)."""
        while source.running:
            self._wake.clear()
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(JOIN_POLL_S):
                    await self._wake.wait()

    def _raise_if_over(self, source: FrameSource) -> None:
        """LinkLostError once no frame can come any more; DeviceError if capture failed."""
        if self._closed:
            raise LinkLostError(self.name, "the camera is closed")
        if source.state is SourceState.ENDED:
            raise LinkLostError(self.name, f"the recording {source.config.source} ended")
        if source.state is SourceState.FAILED:
            raise DeviceError(self.name, f"capture failed: {source.last_error}")

    async def _watch(self) -> None:
        """Log (and count) the newest frame getting too old, and frames coming back."""
        source = self._opened()
        max_age_s = self.config.max_frame_age_s
        while True:
            await asyncio.sleep(max_age_s / WATCHDOG_CHECKS_PER_AGE)
            age = source.age_s()
            if age > max_age_s and not self._stale:
                self._stale = True
                self._stale_events += 1
                _logger.warning(
                    "%s: stale: no frame for %.0f ms (%s)",
                    self.name,
                    age * 1000,
                    source.last_error or source.state.value,
                )
            elif age <= max_age_s and self._stale:
                self._stale = False
                _logger.info("%s: frames again", self.name)

    def _from_worker(self) -> None:
        """Called in the worker thread: wake the consumer on the loop."""
        if self._loop is None:
            return
        with contextlib.suppress(RuntimeError):  # the loop is closed: nobody is waiting
            self._loop.call_soon_threadsafe(self._wake.set)

    def _opened(self) -> FrameSource:
        """The source, or RuntimeError before open()."""
        if self._source is None:
            raise RuntimeError(f"{self.name}: not open (use async with Camera(...))")
        return self._source
