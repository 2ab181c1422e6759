"""Running a fake server on the caller's event loop, or on a private loop in a thread."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
from collections.abc import Callable, Iterator
from types import TracebackType
from typing import Self, TypeVar

import can

from fakes.ft_sensor.device import FakeFtSensor

_T = TypeVar("_T")
_logger = logging.getLogger(__name__)
THREAD_TIMEOUT_S = 5.0
"""Longest wait for a loop thread to start, stop or run a call; far above what any takes."""


class LoopServer:
    """``async with`` serves on the running loop; ``with`` starts a loop thread of its own.

    Subclasses implement :meth:`_open` and :meth:`_shut`, which run on the server's loop.
    """

    def __init__(self, name: str) -> None:
        self._name = name
        self._loop: asyncio.AbstractEventLoop | None = None
        self._loop_thread_id: int | None = None
        self._thread: threading.Thread | None = None
        self._running = False
        self._closed = False

    async def start(self) -> None:
        """Start serving on the running loop."""
        if self._loop is not None or self._closed:
            raise RuntimeError(f"{self._name} can be started once")
        self._loop = asyncio.get_running_loop()
        self._loop_thread_id = threading.get_ident()
        await self._open()
        self._running = True

    async def aclose(self) -> None:
        """Stop serving and close every connection; safe to call twice."""
        self._close_on_loop()
        await asyncio.sleep(0)  # closed transports release their sockets on the next pass

    def start_in_thread(self) -> Self:
        """Start serving on a new event loop in a daemon thread."""
        loop = asyncio.new_event_loop()
        self._thread = threading.Thread(
            target=self._run_loop, args=(loop,), name=self._name, daemon=True
        )
        self._thread.start()
        try:
            asyncio.run_coroutine_threadsafe(self.start(), loop).result(THREAD_TIMEOUT_S)
        except BaseException:
            self._stop_thread(loop)
            raise
        return self

    def close(self) -> None:
        """Stop serving; safe to call twice and from any thread."""
        loop = self._loop
        if loop is None or loop.is_closed():
            self._closed = True
            return
        if self._thread is not None:
            if self._thread.is_alive():
                self._call(self._close_on_loop)
                self._stop_thread(loop)
        else:
            self._call(self._close_on_loop)

    def __enter__(self) -> Self:
        return self.start_in_thread()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    async def __aenter__(self) -> Self:
        await self.start()
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        await self.aclose()

    async def _open(self) -> None:
        raise NotImplementedError

    def _shut(self) -> None:
        raise NotImplementedError

    def _call(self, fn: Callable[[], _T]) -> _T:
        """Run ``fn`` on the server's loop and return its result, from any thread."""
        loop = self._loop
        if loop is None:
            raise RuntimeError(f"{self._name} is not started")
        if threading.get_ident() == self._loop_thread_id:
            return fn()

        async def run() -> _T:
            return fn()

        return asyncio.run_coroutine_threadsafe(run(), loop).result(THREAD_TIMEOUT_S)

    def _close_on_loop(self) -> None:
        self._closed = True
        if self._running:
            self._running = False
            self._shut()

    def _run_loop(self, loop: asyncio.AbstractEventLoop) -> None:
        asyncio.set_event_loop(loop)
        try:
            loop.run_forever()
        finally:
            loop.run_until_complete(loop.shutdown_asyncgens())
            loop.close()

    def _stop_thread(self, loop: asyncio.AbstractEventLoop) -> None:
        loop.call_soon_threadsafe(loop.stop)
        if self._thread is not None:
            self._thread.join(THREAD_TIMEOUT_S)


class DueTimer:
    """Hands the sensor's late frames (delayed replies, the stream) to ``emit`` when due."""

    def __init__(
        self,
        sensor: FakeFtSensor,
        emit: Callable[[list[can.Message]], None],
        loop: asyncio.AbstractEventLoop,
    ) -> None:
        self._sensor = sensor
        self._emit = emit
        self._loop = loop
        self._handle: asyncio.TimerHandle | None = None

    def poke(self) -> None:
        """Schedule the next call for the sensor's next due time (call after every receive)."""
        self.cancel()
        due_s = self._sensor.next_due_s()
        if due_s is not None:
            delay_s = max(0.0, due_s - self._sensor.clock())
            self._handle = self._loop.call_later(delay_s, self._fire)

    def cancel(self) -> None:
        """Stop calling ``emit``."""
        if self._handle is not None:
            self._handle.cancel()
            self._handle = None

    def _fire(self) -> None:
        self._handle = None
        with log_errors("the sensor's timed frames"):
            frames = self._sensor.due()
            if frames:
                self._emit(frames)
        self.poke()


@contextlib.contextmanager
def log_errors(what: str) -> Iterator[None]:
    """Log and swallow an exception, so one bad frame or callback cannot stop a server."""
    try:
        yield
    except Exception:
        _logger.exception("fake F/T sensor: %s failed", what)
