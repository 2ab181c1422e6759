"""OpenCV capture in a worker thread, the newest frame kept in one slot.

The worker opens the source, grabs frames as fast as the source delivers them (a recording at
its own frame rate), stamps each with ``time.monotonic()`` when ``grab()`` returns and
overwrites the slot: a slow consumer never builds a backlog, and every frame it never took is
counted as dropped. When the source fails the worker releases it and reopens it after a
back-off that doubles from ``reconnect_initial_s`` up to ``reconnect_max_s``.

OpenCV releases the GIL while it waits for and decodes a frame, so the thread costs the event
loop little; the vision pipeline itself belongs in a child process.
"""

from __future__ import annotations

import enum
import logging
import math
import os
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np
from numpy.typing import NDArray

from dlod.drivers.camera.codec import SourceKind, backend_id, fourcc_to_int, fourcc_to_str
from dlod.drivers.camera.config import CameraConfig
from dlod.drivers.stats import LatencyStats, Percentiles, RateMeter, age_s
from dlod.errors import ConfigError

_logger = logging.getLogger(__name__)

JOIN_POLL_S = 0.01  # how often an async close looks whether the worker has ended
NEWS_CAPACITY = 1000  # failures and reconnects kept for the driver (the oldest go first)
V4L2_SELECT_TIMEOUT_ENV = "OPENCV_VIDEOIO_V4L_SELECT_TIMEOUT"  # OpenCV's V4L2 grab() wait, s


@dataclass(frozen=True, eq=False)
class Frame:
    """One captured frame."""

    index: int  # 0, 1, 2, ... in capture order, across reconnects; a consumer sees gaps
    capture_s: float  # time.monotonic() when the frame was grabbed
    image: NDArray[np.uint8]  # BGR (or grey), as OpenCV delivers it

    @property
    def width_px(self) -> int:
        """Image width."""
        return int(self.image.shape[1])

    @property
    def height_px(self) -> int:
        """Image height."""
        return int(self.image.shape[0])


class SourceState(enum.Enum):
    """Where the worker is."""

    OPENING = "opening"  # before the first open, or reopening after a failure
    STREAMING = "streaming"  # open and delivering frames
    ENDED = "ended"  # a recording reached its end (loop_file is false)
    FAILED = "failed"  # the worker ended on an unexpected error (last_error says which)
    CLOSED = "closed"  # close() was called


@dataclass(frozen=True)
class SourceStats:
    """What the capture thread counts; times in seconds, ``age_s`` infinite before any frame."""

    state: SourceState
    frames: int  # captured since start
    rate_hz: float  # captured in the last second
    dropped: int  # captured but overwritten before the consumer took them
    reconnects: int  # successful reopens after the link failed
    open_failures: int
    read_failures: int  # the link failing while streaming (or a recording ending)
    age_s: float  # of the newest frame
    interval: Percentiles  # between consecutive captures
    width_px: int
    height_px: int
    fourcc: str  # as the source reports it; "" when it does not say
    source_fps_hz: float  # as the source reports it; 0 when it does not say
    last_error: str | None


class Capture(Protocol):
    """The part of ``cv2.VideoCapture`` the worker uses (tests may pass their own)."""

    def isOpened(self) -> bool: ...  # noqa: N802 - OpenCV's names
    def grab(self) -> bool: ...
    def retrieve(self) -> tuple[bool, Any]: ...  # an image, or None
    def get(self, prop_id: int) -> float: ...
    def set(self, prop_id: int, value: float) -> bool: ...
    def release(self) -> None: ...


OpenCapture = Callable[[CameraConfig], Capture]


def open_capture(config: CameraConfig) -> Capture:
    """A ``cv2.VideoCapture`` of the configured source, with timeouts and the asked format."""
    spec = config.spec
    backend = backend_id(config.backend, spec.kind)
    params = [
        cv2.CAP_PROP_OPEN_TIMEOUT_MSEC,
        round(config.open_timeout_s * 1000),
        cv2.CAP_PROP_READ_TIMEOUT_MSEC,
        round(config.read_timeout_s * 1000),
    ]
    if backend != cv2.CAP_FFMPEG:
        params = []  # only FFmpeg takes these at open
    if backend == cv2.CAP_V4L2:
        _bound_v4l2_select(config.read_timeout_s)
    capture: Capture = cv2.VideoCapture(spec.target, backend, params)
    if capture.isOpened() and spec.kind is SourceKind.DEVICE:
        _ask_format(capture, config)
    return capture


def _bound_v4l2_select(read_timeout_s: float) -> None:
    """Bound V4L2's grab() wait (OpenCV's default is 10 s) unless the operator already did.

    OpenCV reads ``OPENCV_VIDEOIO_V4L_SELECT_TIMEOUT`` (whole seconds) when it first opens a
    V4L2 device in the process; later changes have no effect.
    """
    os.environ.setdefault(V4L2_SELECT_TIMEOUT_ENV, str(max(1, math.ceil(read_timeout_s))))


def _ask_format(capture: Capture, config: CameraConfig) -> None:
    """Ask a device for the configured format: fourcc first, then size, then rate (V4L2 order)."""
    if config.fourcc is not None:
        capture.set(cv2.CAP_PROP_FOURCC, fourcc_to_int(config.fourcc))
    if config.width_px is not None:
        capture.set(cv2.CAP_PROP_FRAME_WIDTH, config.width_px)
    if config.height_px is not None:
        capture.set(cv2.CAP_PROP_FRAME_HEIGHT, config.height_px)
    if config.fps_hz is not None:
        capture.set(cv2.CAP_PROP_FPS, config.fps_hz)
    capture.set(cv2.CAP_PROP_BUFFERSIZE, 1)  # fewer frames queued in the driver: fresher ones


class FrameSource:
    """Captures ``config.source`` in a thread and keeps the newest frame.

    ``on_event`` is called from the worker after each new frame and each change of state (to
    wake an event loop); it must not block.
    """

    def __init__(
        self,
        config: CameraConfig,
        *,
        name: str = "camera",
        on_event: Callable[[], None] | None = None,
        opener: OpenCapture = open_capture,
    ) -> None:
        self.config = config
        self.name = name
        self._spec = config.spec
        self._on_event = on_event
        self._opener = opener
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._state = SourceState.OPENING
        self._latest: Frame | None = None
        self._taken = True
        self._next_index = 0
        self._rate = RateMeter()
        self._intervals = LatencyStats(capacity=1000)
        self._counts = {"dropped": 0, "reconnects": 0, "open_failures": 0, "read_failures": 0}
        self._format: tuple[int, int, str, float] = (0, 0, "", 0.0)
        self._last_error: str | None = None
        self._news: deque[tuple[str, str]] = deque(maxlen=NEWS_CAPACITY)  # oldest first
        self._ever_streamed = False

    def start(self) -> FrameSource:
        """Start the worker (once); returns self.

        :raises ~dlod.errors.ConfigError: the source is a recording that does not exist.
        """
        if self._spec.kind is SourceKind.FILE and not Path(str(self._spec.target)).is_file():
            raise ConfigError(None, f"no such recording: {self._spec.target}", key="camera.source")
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=f"{self.name}: capture")
            self._thread.start()
        return self

    def stop(self) -> None:
        """Ask the worker to end (after at most one blocked read); does not wait."""
        self._stop.set()

    def close(self) -> None:
        """Stop the worker and wait for it; safe to call more than once."""
        self.stop()
        if self._thread is not None:
            self._thread.join()
        self._set_state(SourceState.CLOSED)

    @property
    def running(self) -> bool:
        """True while the worker thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def state(self) -> SourceState:
        """The worker's state."""
        return self._state

    @property
    def last_error(self) -> str | None:
        """Why the last open or read failed, if one did."""
        return self._last_error

    def latest(self) -> Frame | None:
        """The newest frame (taken or not), None before the first."""
        return self._latest

    def take(self) -> Frame | None:
        """The newest frame if nobody took it yet (it is then taken), else None."""
        with self._lock:
            if self._taken:
                return None
            self._taken = True
            return self._latest

    def age_s(self, now_s: float | None = None) -> float:
        """How old the newest frame is; infinite before the first."""
        frame = self._latest
        return age_s(None if frame is None else frame.capture_s, now_s)

    def take_news(self) -> list[tuple[str, str]]:
        """The failures and reconnects since the last call, oldest first: ``(counter,
        message)``, the counter ``open_failures``, ``read_failures`` or ``reconnects``."""
        with self._lock:
            news = list(self._news)
            self._news.clear()
        return news

    def stats(self) -> SourceStats:
        """A snapshot of the live statistics."""
        with self._lock:
            width, height, fourcc, fps = self._format
            return SourceStats(
                state=self._state,
                frames=self._rate.count,
                rate_hz=self._rate.rate_hz(time.monotonic()),
                age_s=self.age_s(),
                interval=self._intervals.summary(),
                width_px=width,
                height_px=height,
                fourcc=fourcc,
                source_fps_hz=fps,
                last_error=self._last_error,
                **self._counts,
            )

    def _run(self) -> None:
        """The worker: capture until stopped or a recording ends, then wake the consumer."""
        try:
            self._capture_loop()
        except Exception as error:  # the thread's only way to report: the driver raises it
            _logger.exception("%s: capture failed", self.name)
            with self._lock:
                self._last_error = f"{type(error).__name__}: {error}"
            self._set_state(SourceState.FAILED)
        finally:
            self._notify()

    def _capture_loop(self) -> None:
        """Open, stream, and reopen with back-off until stopped or a recording ends."""
        backoff_s = self.config.reconnect_initial_s
        while not self._stop.is_set():
            capture = self._open()
            if capture is None:
                backoff_s = self._back_off(backoff_s)
                continue
            try:
                captured = self._stream(capture)
            finally:
                capture.release()
            if self._stop.is_set():
                break
            if self._spec.kind is SourceKind.FILE and captured:
                if not self.config.loop_file:
                    self._set_state(SourceState.ENDED)
                    _logger.info("%s: end of recording %s", self.name, self._spec)
                    return
                self._ever_streamed = False  # replaying from the start is no reconnect
                continue
            self._set_state(SourceState.OPENING)
            if captured:
                backoff_s = self.config.reconnect_initial_s
            backoff_s = self._back_off(backoff_s)

    def _back_off(self, wait_s: float) -> float:
        """Wait (unless stopped) and return the next, doubled, wait."""
        self._stop.wait(wait_s)
        return min(2 * wait_s, self.config.reconnect_max_s)

    def _open(self) -> Capture | None:
        """The opened capture, or None (the failure counted and remembered)."""
        try:
            capture = self._opener(self.config)
        except (cv2.error, OSError) as error:
            self._failed("open_failures", f"OpenCV failed to open {self._spec}: {error}")
            return None
        if not capture.isOpened():
            capture.release()
            self._failed("open_failures", f"OpenCV cannot open {self._spec}")
            return None
        with self._lock:
            self._format = _read_format(capture)
            if self._ever_streamed:
                self._counts["reconnects"] += 1
                self._news.append(("reconnects", f"reopened {self._spec}"))
        width, height, fourcc, fps = self._format
        _logger.info(
            "%s: opened %s (%dx%d %s %.1f Hz)", self.name, self._spec, width, height, fourcc, fps
        )
        self._set_state(SourceState.STREAMING)
        return capture

    def _stream(self, capture: Capture) -> int:
        """Grab frames until the source fails or stop(); returns how many were captured."""
        period_s = self._file_period_s(capture)
        started_s = time.monotonic()
        captured = 0
        while not self._stop.is_set():
            if period_s and not self._wait_until(started_s + captured * period_s):
                break
            if not capture.grab():
                self._read_failed(captured)
                break
            capture_s = time.monotonic()
            ok, image = capture.retrieve()
            if not ok or image is None:
                self._read_failed(captured)
                break
            self._publish(np.asarray(image, dtype=np.uint8), capture_s)
            captured += 1
        return captured

    def _wait_until(self, deadline_s: float) -> bool:
        """Sleep until the monotonic deadline; False if stopped first."""
        return not self._stop.wait(max(0.0, deadline_s - time.monotonic()))

    def _file_period_s(self, capture: Capture) -> float:
        """A recording plays at its frame rate (or fps_hz); 0 (as fast as it comes) otherwise."""
        if self._spec.kind is not SourceKind.FILE:
            return 0.0
        fps = self.config.fps_hz or capture.get(cv2.CAP_PROP_FPS)
        return 1.0 / fps if fps > 0 else 0.0

    def _read_failed(self, captured: int) -> None:
        """Count a failed read: the link is lost, or a recording ended."""
        if self._spec.kind is SourceKind.FILE and captured:
            return
        self._failed("read_failures", f"reading {self._spec} failed after {captured} frames")

    def _publish(self, image: NDArray[np.uint8], capture_s: float) -> None:
        """Overwrite the slot with a new frame; the one not taken is dropped."""
        with self._lock:
            previous = self._latest
            if previous is not None:
                self._intervals.add(capture_s - previous.capture_s)
                if not self._taken:
                    self._counts["dropped"] += 1
            self._latest = Frame(self._next_index, capture_s, image)
            self._next_index += 1
            self._taken = False
            self._rate.tick(capture_s)
            self._ever_streamed = True
        self._notify()

    def _failed(self, counter: str, message: str) -> None:
        """Count and remember a failure (the driver reports it as an event)."""
        with self._lock:
            self._counts[counter] += 1
            self._last_error = message
            self._news.append((counter, message))
        _logger.debug("%s: %s", self.name, message)
        self._notify()

    def _set_state(self, state: SourceState) -> None:
        """Change state and wake the consumer."""
        with self._lock:
            changed = state is not self._state
            self._state = state
        if changed:
            self._notify()

    def _notify(self) -> None:
        """Tell the consumer something happened."""
        if self._on_event is not None:
            self._on_event()


def _read_format(capture: Capture) -> tuple[int, int, str, float]:
    """Width, height, fourcc and frame rate as the opened source reports them."""
    width = int(capture.get(cv2.CAP_PROP_FRAME_WIDTH))
    height = int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT))
    fps = capture.get(cv2.CAP_PROP_FPS)
    return width, height, fourcc_to_str(capture.get(cv2.CAP_PROP_FOURCC)), fps if fps > 0 else 0.0
