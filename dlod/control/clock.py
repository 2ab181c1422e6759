"""The control loop's clock: a periodic tick on absolute deadlines, real or simulated.

::

    clock = WallClock(period_s=0.01)
    while running:
        tick = await clock.tick()  # the next deadline; tick.late_s, tick.missed
        ...
    clock.stats()  # ticks, overruns, missed ticks, lateness p50/p99/max

:class:`WallClock` sleeps to absolute deadlines ``start + k * period`` on ``time.monotonic()``,
so the loop never drifts: a late tick does not move the next deadline. asyncio wakes up to about
1 ms late on Linux (the selector's timeout is rounded up to whole milliseconds); that lateness is
measured, not corrected by spinning. A tick that comes more than a whole period late is an
overrun: the deadlines it passed are skipped (counted as missed), never run in a burst.

:class:`SimulatedClock` runs the same loop in simulated time as fast as the work allows: each
tick advances ``now_s`` by one period and calls ``on_advance(now_s)`` first (to step a
simulation), so tests and ``dlod run --sim`` use the loop unchanged.
"""

from __future__ import annotations

import abc
import asyncio
import time
from collections.abc import Callable
from dataclasses import dataclass

from dlod.drivers.stats import LatencyStats, Percentiles


@dataclass(frozen=True)
class Tick:
    """One tick of the loop."""

    index: int  # 0, 1, 2, ...; missed deadlines are skipped, so indexes can jump
    deadline_s: float  # when it was due
    now_s: float  # when it came (monotonic or simulated)
    missed: int  # deadlines skipped before this one (an overrun)

    @property
    def late_s(self) -> float:
        """How late the tick came."""
        return self.now_s - self.deadline_s


@dataclass(frozen=True)
class ClockStats:
    """How the clock kept time; durations in seconds."""

    ticks: int
    overruns: int  # ticks that came more than one period late
    missed: int  # deadlines skipped by overruns
    lateness: Percentiles


class Clock(abc.ABC):
    """A periodic tick for the control loop; ``period_s`` apart on absolute deadlines."""

    def __init__(self, period_s: float) -> None:
        if not period_s > 0:
            raise ValueError(f"the clock's period must be positive, not {period_s}")
        self.period_s = period_s
        self._index = -1
        self._start_s: float | None = None
        self._lateness = LatencyStats(capacity=10_000)
        self._overruns = self._missed = self._ticks = 0

    @abc.abstractmethod
    def now_s(self) -> float:
        """The clock's time now."""

    async def tick(self) -> Tick:
        """Wait for the next deadline and return it (the first tick is due at once)."""
        if self._start_s is None:
            self._start_s = self.now_s()
        index = self._index + 1
        await self._wait_until(self._deadline(index))
        now = self.now_s()
        behind = int((now - self._deadline(index)) // self.period_s)
        missed = max(0, behind)
        index += missed
        self._index = index
        self._ticks += 1
        self._overruns += missed > 0
        self._missed += missed
        tick = Tick(index, self._deadline(index), now, missed)
        self._lateness.add(max(0.0, tick.late_s))
        return tick

    def stats(self) -> ClockStats:
        """Ticks, overruns, missed deadlines and lateness so far."""
        return ClockStats(self._ticks, self._overruns, self._missed, self._lateness.summary())

    def _deadline(self, index: int) -> float:
        return (self._start_s or 0.0) + index * self.period_s

    @abc.abstractmethod
    async def _wait_until(self, deadline_s: float) -> None:
        """Return at (or after) ``deadline_s``."""


class WallClock(Clock):
    """Real time: ``time.monotonic()``, asyncio sleeps to absolute deadlines."""

    def now_s(self) -> float:
        return time.monotonic()

    async def _wait_until(self, deadline_s: float) -> None:
        while (delay_s := deadline_s - time.monotonic()) > 0:  # noqa: ASYNC110 - a timer
            await asyncio.sleep(delay_s)  # again if woken early


class SimulatedClock(Clock):
    """Simulated time: each tick is one period later, at once; ``on_advance(now_s)`` is called
    with the new time before the tick is returned (to step a simulation to it).

    :param start_s: the simulated time of the first tick.
    """

    def __init__(
        self,
        period_s: float,
        *,
        start_s: float = 0.0,
        on_advance: Callable[[float], None] | None = None,
    ) -> None:
        super().__init__(period_s)
        self._now_s = start_s
        self._on_advance = on_advance

    def now_s(self) -> float:
        return self._now_s

    async def _wait_until(self, deadline_s: float) -> None:
        if deadline_s > self._now_s:
            self._now_s = deadline_s
            if self._on_advance is not None:
                self._on_advance(deadline_s)
        await asyncio.sleep(0)  # let the loop's other tasks run, as a real wait would
