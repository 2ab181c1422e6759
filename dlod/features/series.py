"""The bounded history of one feature: a preallocated ring of (stamp, value, valid)."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

_T = TypeVar("_T", bound=np.generic)


@dataclass(frozen=True, slots=True)
class FeatureSample:
    """One sample of a feature: monotonic stamp in s, value in the feature's unit, validity.

    ``value`` of an invalid sample is not to be used (NaN where there is none); ``reason``
    says why it is invalid (empty for a valid one).
    """

    t_s: float
    value: float
    valid: bool
    reason: str = ""


@dataclass(frozen=True, slots=True)
class FeatureSeries:
    """The samples of a feature since some time, oldest first (copies, not views).

    ``complete`` is False when samples at or after the time asked for were already dropped
    from the bounded history: the arrays then start with the oldest sample still kept.
    """

    name: str
    t_s: NDArray[np.float64]
    value: NDArray[np.float64]
    valid: NDArray[np.bool_]
    complete: bool

    def __len__(self) -> int:
        return len(self.t_s)


class FeatureRing:
    """The last ``capacity`` samples of one feature; O(1) per sample, nothing allocated.

    Stamps must not decrease: a sample older than the newest is refused (:meth:`append` returns
    False). ``count`` is the number of samples ever appended; the sample of sequence number
    ``s`` (0-based) is kept while ``count - capacity <= s < count``.
    """

    def __init__(self, name: str, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"a feature history holds at least 1 sample, not {capacity}")
        self.name = name
        self.capacity = capacity
        self._t = np.zeros(capacity)
        self._value = np.zeros(capacity)
        self._valid = np.zeros(capacity, dtype=np.bool_)
        self.count = 0
        self._newest_s = -math.inf
        self._dropped_s = -math.inf  # stamp of the newest sample overwritten so far
        self.reason = ""  # why the newest sample is invalid

    def append(self, t_s: float, value: float, valid: bool, reason: str = "") -> bool:
        """Keep a sample, overwriting the oldest when full; False (and nothing kept) if
        ``t_s`` is older than the newest sample's stamp."""
        if t_s < self._newest_s:
            return False
        slot = self.count % self.capacity
        if self.count >= self.capacity:
            self._dropped_s = float(self._t[slot])
        self._t[slot] = t_s
        self._value[slot] = value
        self._valid[slot] = valid
        self.count += 1
        self._newest_s = t_s
        self.reason = reason
        return True

    def latest(self) -> FeatureSample | None:
        """The newest sample, None before the first."""
        if self.count == 0:
            return None
        slot = (self.count - 1) % self.capacity
        return FeatureSample(
            float(self._t[slot]), float(self._value[slot]), bool(self._valid[slot]), self.reason
        )

    def at(self, seq: int) -> FeatureSample | None:
        """The sample of sequence number ``seq``, None if it is no longer (or not yet) kept."""
        if not self.oldest_seq <= seq < self.count:
            return None
        return next(self.from_seq(seq))[1]

    def from_seq(self, seq: int) -> Iterator[tuple[int, FeatureSample]]:
        """The kept samples of sequence number ``seq`` on, with their numbers, oldest first."""
        for s in range(max(seq, self.oldest_seq), self.count):
            slot = s % self.capacity
            t_s, value, valid = self._t[slot], self._value[slot], self._valid[slot]
            yield s, FeatureSample(float(t_s), float(value), bool(valid))

    @property
    def oldest_seq(self) -> int:
        """Sequence number of the oldest sample kept (``count`` when empty)."""
        return max(0, self.count - self.capacity)

    def since(self, t_s: float = -math.inf) -> FeatureSeries:
        """Every kept sample stamped at or after ``t_s``, oldest first."""
        stamps = self._ordered(self._t)
        first = int(np.searchsorted(stamps, t_s, side="left"))
        return FeatureSeries(
            self.name,
            stamps[first:].copy(),
            self._ordered(self._value)[first:].copy(),
            self._ordered(self._valid)[first:].copy(),
            complete=self.count <= self.capacity or t_s > self._dropped_s,
        )

    def _ordered(self, ring: NDArray[_T]) -> NDArray[_T]:
        """The kept part of ``ring``, oldest first (a view when it has not wrapped)."""
        if self.count <= self.capacity:
            return ring[: self.count]
        start = self.count % self.capacity
        return np.concatenate((ring[start:], ring[:start]))
