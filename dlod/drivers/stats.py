"""Live statistics every driver keeps: event rates, latency percentiles, counters, value age.

All times are ``time.monotonic()`` seconds unless a name says otherwise. Nothing here allocates
per event beyond a fixed ring buffer, so drivers can update statistics inside a packet handler.
"""

from __future__ import annotations

import enum
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, fields

import numpy as np

Clock = Callable[[], float]


class RateMeter:
    """Events per second over the last ``window_s`` (and the total count)."""

    def __init__(self, window_s: float = 1.0, clock: Clock = time.monotonic) -> None:
        self._window_s = window_s
        self._clock = clock
        self._times: deque[float] = deque()
        self.count = 0

    def tick(self, now_s: float | None = None) -> None:
        """Count one event (at ``now_s``, by default now)."""
        now = self._clock() if now_s is None else now_s
        self.count += 1
        self._times.append(now)
        self._forget(now)

    def rate_hz(self, now_s: float | None = None) -> float:
        """Events per second in the last window."""
        now = self._clock() if now_s is None else now_s
        self._forget(now)
        return len(self._times) / self._window_s

    def _forget(self, now: float) -> None:
        start = now - self._window_s
        while self._times and self._times[0] < start:
            self._times.popleft()


@dataclass(frozen=True)
class Percentiles:
    """A summary of recent durations, in seconds."""

    count: int
    p50_s: float
    p99_s: float
    p999_s: float
    max_s: float

    def as_ms(self) -> dict[str, float | int]:
        """The summary in milliseconds, for printing and JSON."""
        return {
            "count": self.count,
            "p50_ms": self.p50_s * 1e3,
            "p99_ms": self.p99_s * 1e3,
            "p99.9_ms": self.p999_s * 1e3,
            "max_ms": self.max_s * 1e3,
        }


class LatencyStats:
    """The last ``capacity`` durations in a ring buffer; percentiles on demand."""

    def __init__(self, capacity: int = 10_000) -> None:
        self._values = np.zeros(capacity)
        self._next = 0
        self.count = 0
        self.max_s = 0.0

    def add(self, duration_s: float) -> None:
        """Record one duration."""
        self._values[self._next] = duration_s
        self._next = (self._next + 1) % len(self._values)
        self.count += 1
        self.max_s = max(self.max_s, duration_s)

    def summary(self) -> Percentiles:
        """p50, p99, p99.9 of the kept durations and the maximum since start (all 0 if none)."""
        kept = self._values[: min(self.count, len(self._values))]
        if not len(kept):
            return Percentiles(0, 0.0, 0.0, 0.0, 0.0)
        p50, p99, p999 = np.percentile(kept, [50, 99, 99.9])
        return Percentiles(self.count, float(p50), float(p99), float(p999), self.max_s)


def age_s(stamp_s: float | None, now_s: float | None = None) -> float:
    """How old a value stamped ``stamp_s`` (monotonic) is; infinite if there is none yet."""
    if stamp_s is None:
        return float("inf")
    return (time.monotonic() if now_s is None else now_s) - stamp_s


@dataclass(frozen=True, kw_only=True)
class DeviceStats:
    """What every driver's statistics have, under the same names; drivers add their own.

    ``received`` counts values (robot packets, F/T samples, frames), ``rate_hz`` is their rate
    over the last second, ``interval`` the time between consecutive ones, ``latency`` the
    driver's own delay (each driver's docstring says from where to where), ``age_s`` that of
    the newest value (infinite before the first).
    """

    device: str
    link_up: bool
    received: int
    rate_hz: float
    age_s: float
    interval: Percentiles
    latency: Percentiles
    link_losses: int
    dropped_events: int  # unread events the device let go (its queue was full)

    def as_dict(self) -> dict[str, object]:
        """Plain values for JSON: durations in ms (``age_s`` as ``age_ms``, None when there is
        none), percentiles as ``{name}_ms`` dicts, enums by value, tuples as lists."""
        out: dict[str, object] = {}
        for field in fields(self):
            out.update(_plain(field.name, getattr(self, field.name)))
        return out


def _plain(name: str, value: object) -> dict[str, object]:
    """One statistic as JSON-ready ``{key: value}``."""
    if isinstance(value, Percentiles):
        return {f"{name}_ms": value.as_ms()}
    if isinstance(value, float) and name.endswith("_s"):
        return {f"{name[:-2]}_ms": None if math.isinf(value) else round(value * 1e3, 3)}
    if isinstance(value, enum.Enum):
        return {name: value.value}
    if isinstance(value, tuple):
        return {name: list(value)}
    return {name: value}
