"""The in-process fake camera: renders the scene at a fixed rate, paced by a clock, in a thread.

The clock is injectable: :class:`MonotonicClock` paces to the wall clock, :class:`ManualClock`
to a simulated time that the caller advances. Consumers always get the newest frame, never a
backlog (``latest``, ``wait_frame``, iteration).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from types import TracebackType
from typing import Protocol

from fakes.camera.render import Renderer, Rendering
from fakes.scene import SceneSnapshot

_logger = logging.getLogger(__name__)

DEFAULT_RATE_HZ = 25.0  # the frame rate of a PAL-era CCD camera like the paper's, and of webcams
_POLL_S = 0.05  # how often blocked waits look for close(): bounds the time close() takes


class Clock(Protocol):
    """What paces the camera: a time in seconds and a wait for a deadline that close() can end."""

    def now_s(self) -> float:
        """The current time of this clock."""
        ...

    def wait_until(self, deadline_s: float, stop: threading.Event) -> bool:
        """Block until now_s() >= deadline_s (True) or until stop is set (False)."""
        ...


class MonotonicClock:
    """Wall-clock pacing on time.monotonic()."""

    def now_s(self) -> float:
        """Seconds of time.monotonic()."""
        return time.monotonic()

    def wait_until(self, deadline_s: float, stop: threading.Event) -> bool:
        """Sleep until the deadline unless stop is set first."""
        while (remaining := deadline_s - time.monotonic()) > 0:
            if stop.wait(remaining):
                return False
        return not stop.is_set()


class ManualClock:
    """Simulated time that only moves when told to; thread-safe."""

    def __init__(self, start_s: float = 0.0) -> None:
        self._now_s = start_s
        self._changed = threading.Condition()

    def now_s(self) -> float:
        """The simulated time."""
        with self._changed:
            return self._now_s

    def advance(self, dt_s: float) -> None:
        """Move time forward by dt_s (>= 0) and wake the waiters whose deadline has come."""
        if dt_s < 0:
            raise ValueError(f"time cannot go back: dt_s = {dt_s}")
        with self._changed:
            self._now_s += dt_s
            self._changed.notify_all()

    def wait_until(self, deadline_s: float, stop: threading.Event) -> bool:
        """Block until the simulated time reaches the deadline, or stop is set."""
        with self._changed:
            while self._now_s < deadline_s:
                if stop.is_set():
                    return False
                self._changed.wait(_POLL_S)
        return not stop.is_set()


@dataclass(frozen=True)
class Frame:
    """One frame as the camera delivered it."""

    index: int  # 0, 1, 2, ... in the order rendered; gaps never occur, consumers may skip
    stamp_s: float  # the camera clock's time of capture (monotonic, or simulated)
    rendering: Rendering  # image, reference, ground truth and the scene time


class FakeCameraError(RuntimeError):
    """The fake camera stopped because its scene source or renderer raised."""


class FakeCamera:
    """Renders ``scene_source()`` at ``rate_hz`` on its clock, in a thread, newest frame kept.

    ``scene_source`` is called from the camera's thread; it must return a snapshot that nobody
    changes afterwards (SceneSnapshot holds arrays: hand over copies).
    """

    def __init__(
        self,
        scene_source: Callable[[], SceneSnapshot],
        renderer: Renderer,
        *,
        rate_hz: float = DEFAULT_RATE_HZ,
        clock: Clock | None = None,
    ) -> None:
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ValueError(f"rate_hz must be positive and finite, not {rate_hz}")
        self.renderer = renderer
        self.period_s = 1.0 / rate_hz
        self.clock: Clock = clock or MonotonicClock()
        self._scene_source = scene_source
        self._stop = threading.Event()
        self._new_frame = threading.Condition()
        self._latest: Frame | None = None
        self._error: BaseException | None = None
        self._thread: threading.Thread | None = None
        self.frames_skipped = 0  # ticks missed because rendering took longer than a period

    def start(self) -> FakeCamera:
        """Start rendering (once); returns self."""
        if self._stop.is_set():
            raise FakeCameraError("the camera was closed")
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="fake camera: render")
            self._thread.start()
        return self

    def close(self) -> None:
        """Stop rendering and wait for the thread; safe to call more than once."""
        self._stop.set()
        with self._new_frame:
            self._new_frame.notify_all()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
            if self.frames_skipped:
                rendered = self._latest.index + 1 if self._latest is not None else 0
                _logger.warning(
                    "fake camera: %d frames rendered, %d ticks skipped (rendering took longer "
                    "than a period)",
                    rendered,
                    self.frames_skipped,
                )

    def __enter__(self) -> FakeCamera:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        """True once close() was called or the camera failed."""
        return self._stop.is_set()

    def latest(self) -> Frame | None:
        """The newest frame, None before the first.

        :raises FakeCameraError: the camera failed.
        """
        with self._new_frame:
            self._raise_error()
            return self._latest

    def wait_frame(self, after_index: int = -1, timeout_s: float | None = None) -> Frame | None:
        """The newest frame once its index exceeds ``after_index``; None on timeout or close.

        :raises FakeCameraError: the camera failed.
        """
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        with self._new_frame:
            while True:
                self._raise_error()
                frame = self._latest
                if frame is not None and frame.index > after_index:
                    return frame
                if self._stop.is_set():
                    return None
                wait_s = _POLL_S if deadline is None else min(_POLL_S, deadline - time.monotonic())
                if wait_s <= 0:
                    return None
                self._new_frame.wait(wait_s)

    def __iter__(self) -> Iterator[Frame]:
        """Each newest frame once (frames that came and went meanwhile are skipped), until close."""
        index = -1
        while (frame := self.wait_frame(index)) is not None:
            index = frame.index
            yield frame

    def _run(self) -> None:
        deadline_s = self.clock.now_s()
        index = 0
        try:
            while self.clock.wait_until(deadline_s, self._stop):
                stamp_s = self.clock.now_s()
                rendering = self.renderer.render(self._scene_source())
                self._publish(Frame(index, stamp_s, rendering))
                index += 1
                deadline_s = self._next_deadline(deadline_s)
        except Exception as error:  # the thread's only way to report: consumers re-raise it
            _logger.exception("fake camera stopped")
            with self._new_frame:
                self._error = error
                self._stop.set()
                self._new_frame.notify_all()

    def _publish(self, frame: Frame) -> None:
        with self._new_frame:
            self._latest = frame
            self._new_frame.notify_all()

    def _next_deadline(self, deadline_s: float) -> float:
        """The next tick on the absolute schedule, skipping ticks that have already passed."""
        deadline_s += self.period_s
        now_s = self.clock.now_s()
        if deadline_s <= now_s:
            missed = math.floor((now_s - deadline_s) / self.period_s) + 1
            deadline_s += missed * self.period_s
            while deadline_s <= now_s:  # rounding
                deadline_s += self.period_s
                missed += 1
            self.frames_skipped += missed
        return deadline_s

    def _raise_error(self) -> None:
        if self._error is not None:
            raise FakeCameraError("the fake camera failed") from self._error
