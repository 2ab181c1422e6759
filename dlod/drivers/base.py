"""What every driver is: a device opened once by ``async with``, whose newest value, events
and statistics are read the same way whatever the device.

::

    async with FtDriver(config) as ft:  # open() ... close(), close() safe twice
        sample = ft.fresh()  # newest value, or LinkLostError when too old
        ft.add_event_listener(queue.put_nowait)  # each DeviceEvent as it happens (keep it short)
        event = await ft.next_event(timeout_s=1)  # or read them from the device's own queue
        ft.stats().as_dict()  # DeviceStats: rates, latencies, counters, age

A driver subclasses :class:`Device`, implements ``_open``, ``_close``, ``_newest`` and
``stats``, and calls ``self._emit(...)`` for each event.
"""

from __future__ import annotations

import abc
import asyncio
import enum
import logging
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType
from typing import Generic, Self, TypeVar

from dlod.drivers.stats import DeviceStats, age_s
from dlod.errors import DeviceError, DeviceTimeoutError, LinkLostError

EVENTS_KEPT = 256
"""Unread events a device keeps; the oldest goes first (counted as dropped)."""

LOG_INTERVAL_S = 1.0
"""At most one log line per event kind in this interval; the next says how many it left out
(the events themselves are all kept and counted)."""

Value = TypeVar("Value")


@dataclass(frozen=True)
class DeviceEvent:
    """One thing that happened on a device's link; ``error`` is set for every problem.

    Drivers subclass it to add what they know (the packet's IPOC, the status word); ``kind``
    is the driver's own enum.
    """

    device: str
    kind: enum.Enum
    message: str
    stamp_s: float  # time.monotonic()
    error: DeviceError | None = None


EventListener = Callable[[DeviceEvent], None]


class _EventLog:
    """A device's events: a bounded queue for readers, listeners called at once, rate-limited
    log lines. Used on the event loop only."""

    def __init__(self, device: str, logger: logging.Logger) -> None:
        self._device = device
        self._logger = logger
        self._queue: deque[DeviceEvent] = deque()
        self._wake: asyncio.Event | None = None
        self._listeners: list[EventListener] = []
        self._logged_s: dict[enum.Enum, float] = {}
        self._not_logged: dict[enum.Enum, int] = {}
        self.dropped = 0

    def emit(self, event: DeviceEvent) -> None:
        """Keep the event, hand it to each listener, log it (errors as warnings)."""
        if len(self._queue) >= EVENTS_KEPT:
            self._queue.popleft()
            self.dropped += 1
        self._queue.append(event)
        if self._wake is not None:
            self._wake.set()
        for listener in self._listeners:
            try:
                listener(event)
            except Exception:  # a failing listener must not stop the driver
                self._logger.exception("%s: event listener failed", self._device)
        self._log(event)

    def add_listener(self, listener: EventListener) -> None:
        self._listeners.append(listener)

    def pending(self) -> list[DeviceEvent]:
        events = list(self._queue)
        self._queue.clear()
        return events

    async def next(self, timeout_s: float | None) -> DeviceEvent:
        if self._wake is None:
            self._wake = asyncio.Event()
        try:
            async with asyncio.timeout(timeout_s):
                while not self._queue:
                    self._wake.clear()
                    await self._wake.wait()
        except TimeoutError:
            raise DeviceTimeoutError(self._device, "an event", timeout_s or 0.0) from None
        return self._queue.popleft()

    def log_left_out(self) -> None:
        """Log how many events of each kind the rate limit left out since their last line."""
        for kind, left_out in self._not_logged.items():
            self._logger.info("%s: %s: %d more not logged", self._device, kind.value, left_out)
        self._not_logged.clear()

    def _log(self, event: DeviceEvent) -> None:
        kind = event.kind
        if event.stamp_s - self._logged_s.get(kind, -math.inf) < LOG_INTERVAL_S:
            self._not_logged[kind] = self._not_logged.get(kind, 0) + 1
            return
        self._logged_s[kind] = event.stamp_s
        left_out = self._not_logged.pop(kind, 0)
        more = f" ({left_out} more not logged)" if left_out else ""
        level = logging.WARNING if event.error is not None else logging.INFO
        self._logger.log(level, "%s: %s: %s%s", self._device, kind.value, event.message, more)


class Device(abc.ABC, Generic[Value]):
    """A device driver; opened once, by :meth:`open` or ``async with``.

    :param name: the device's name in errors, events, logs, task and thread names.
    :param logger: where its events are logged.
    """

    def __init__(self, name: str, logger: logging.Logger) -> None:
        self.name = name
        self._events = _EventLog(name, logger)
        self._opened = False
        self._closed = False

    # -- life cycle ---------------------------------------------------------------------------

    async def open(self) -> None:
        """Open the link and bring the device up; on failure everything is released.

        :raises ~dlod.errors.DeviceError: the device does not come up, or the driver was
            opened before (a driver opens once: make a new one).
        """
        if self._opened or self._closed:
            raise DeviceError(self.name, "a driver opens once: make a new one")
        self._opened = True
        try:
            await self._open()
        except BaseException:
            await self.close()
            raise

    async def close(self) -> None:
        """Take the device down and release everything; safe to call more than once."""
        if self._closed:
            return
        self._closed = True
        try:
            await self._close()
        finally:
            self._events.log_left_out()

    @property
    def is_open(self) -> bool:
        """Between a successful :meth:`open` and :meth:`close`."""
        return self._opened and not self._closed

    async def __aenter__(self) -> Self:
        await self.open()
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        await self.close()

    # -- the newest value ---------------------------------------------------------------------

    @property
    def latest(self) -> Value | None:
        """The newest value, however old (None before the first)."""
        newest = self._newest()
        return None if newest is None else newest[0]

    def fresh(self, max_age_s: float | None = None) -> Value:
        """The newest value if it is at most ``max_age_s`` old (default: the device's limit).

        :raises ~dlod.errors.LinkLostError: no value yet, or the newest is older
            (``silence_s`` says how old).
        """
        limit_s = self.max_age_s if max_age_s is None else max_age_s
        newest = self._newest()
        age = age_s(None if newest is None else newest[1])
        if newest is None or age > limit_s:
            what = "no value yet" if newest is None else f"newest is {age * 1e3:.0f} ms old"
            raise LinkLostError(
                self.name, f"{what} (limit {limit_s * 1e3:.0f} ms){self._why_silent()}", age
            )
        return newest[0]

    def age_s(self) -> float:
        """How old the newest value is (infinite before the first); cheap, for every tick."""
        newest = self._newest()
        return age_s(None if newest is None else newest[1])

    @property
    @abc.abstractmethod
    def max_age_s(self) -> float:
        """How old the newest value may be before the device counts as silent."""

    # -- events and statistics ----------------------------------------------------------------

    def add_event_listener(self, listener: EventListener) -> None:
        """Call ``listener(event)`` on the event loop for each event (keep it short)."""
        self._events.add_listener(listener)

    def pending_events(self) -> list[DeviceEvent]:
        """Every event not yet read, oldest first (they count as read)."""
        return self._events.pending()

    async def next_event(self, timeout_s: float | None = None) -> DeviceEvent:
        """The oldest event not yet read; waits for one.

        :raises ~dlod.errors.DeviceTimeoutError: none within ``timeout_s``.
        """
        return await self._events.next(timeout_s)

    @abc.abstractmethod
    def stats(self) -> DeviceStats:
        """A snapshot of the live statistics (also before open and after close)."""

    # -- for subclasses -----------------------------------------------------------------------

    @abc.abstractmethod
    async def _open(self) -> None:
        """Bring the device up (open() has checked it is the first time)."""

    @abc.abstractmethod
    async def _close(self) -> None:
        """Release everything (close() has checked it is the first time)."""

    @abc.abstractmethod
    def _newest(self) -> tuple[Value, float] | None:
        """The newest value and its monotonic stamp, or None."""

    def _why_silent(self) -> str:
        """What the driver knows about a silence, as ``"; reason"`` (empty by default)."""
        return ""

    def _emit(self, event: DeviceEvent) -> None:
        """Record one event (on the event loop)."""
        self._events.emit(event)

    def _not_open(self) -> DeviceError:
        """The error for a call that needs the device open."""
        state = "closed" if self._closed else "not open"
        return DeviceError(self.name, f"the driver is {state} (use async with ...)")

    @property
    def _dropped_events(self) -> int:
        return self._events.dropped
