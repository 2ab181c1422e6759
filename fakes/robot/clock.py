"""Clocks the fake controller runs on: the monotonic wall clock, or simulated time.

The controller asks a clock for the time and to wait until an absolute time; cycle ``k``
starts at ``start + k * cycle``, so waiting never accumulates drift. A simulated clock returns
at once, having advanced to the time asked for; several fakes (plant, robot, sensor) can share
one.
"""

from __future__ import annotations

import threading
import time
from typing import Protocol


class Clock(Protocol):
    """Seconds on some monotonic time line."""

    def now_s(self) -> float:
        """The current time."""
        ...

    def sleep_until(self, t_s: float) -> None:
        """Return at ``t_s`` or, if it has passed, at once."""
        ...


class MonotonicClock:
    """The wall clock: ``time.monotonic``, and sleeps to absolute deadlines."""

    def now_s(self) -> float:
        """Seconds of ``time.monotonic``."""
        return time.monotonic()

    def sleep_until(self, t_s: float) -> None:
        """Sleep until ``t_s`` on the monotonic clock."""
        remaining = t_s - time.monotonic()
        if remaining > 0:
            time.sleep(remaining)


class SimulatedClock:
    """Simulated time: it stands still until someone sleeps past it; thread-safe."""

    def __init__(self, start_s: float = 0.0) -> None:
        self._now_s = start_s
        self._lock = threading.Lock()

    def now_s(self) -> float:
        """The simulated time."""
        with self._lock:
            return self._now_s

    def sleep_until(self, t_s: float) -> None:
        """Advance the simulated time to ``t_s`` (never backwards)."""
        with self._lock:
            self._now_s = max(self._now_s, t_s)
