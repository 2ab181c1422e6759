"""Online detection of damped oscillations, P(a, b, c) (paper section 4.4, Figure 10).

An online extremum search with hysteresis A_min / 2: a running maximum becomes an extremum once
the signal has fallen A_min / 2 below it (a minimum likewise), so consecutive extrema alternate.
Half of A_min, not A_min, so that the n_min-th extremum of a strongly damped ringing is known
while the swing after it is still smaller than A_min; A_min itself is required between
consecutive extrema of a chain.

The paper detects an oscillation "when there are n_min consecutive extrema, each having a
temporal distance of at least T_min and an elongational distance of at least A_min to the
preceding one". Here the first of the n_min extrema is the chain's *pivot*, where the ringing
starts: after a release from a steady or rising level it is the old level, which is the first
extremum of the ringing. Counting it makes the detection come one swing earlier, which matters
for strongly damped DLOs. Chains are cut where a motion is not part of one oscillation:

- an extremum less than A_min or T_min from the previous one, or reached by a swing longer than
  T_max (if given), starts a new chain as its pivot;
- two consecutive swings whose times differ by more than a factor three are not of one
  oscillation: a slow one before a fast one is the motion before the ringing (the ramp of a
  pressing contact that then slips off), a fast one before a slow one is a jump before a ramp.
  The extremum between them becomes the pivot. A swing's time runs from where the signal left
  the previous extremum (its departure: the last sample within A_min / 4 of it) to the next
  extremum, so a rest before the ringing does not count;
- after three times the latest swing of a chain (at least T_min) without a new extremum while
  the signal rests (the pending extremum has not moved for as long either), the chain is over
  and the search starts afresh from the current sample (a quiet spell), so that the rest before
  the next ringing is its pivot. A signal that keeps moving (a ramp, a slow swing) is followed as
  before.

One event per episode: when a chain reaches n_min extrema, unless this episode has had its
event. An episode ends at a quiet spell or at a swing of another time scale (more than three
times longer or shorter than the latest swing of a chain); chains cut by A_min, T_min or T_max
alone are the same episode, so a steady vibration near those limits is reported once.

Estimates from the pivot and the last three extrema v1, v2, v3 of the chain (for n_min = 3, the
pivot is v1):

- change_index: the pivot's departure; level_before (a): the mean of the T_min samples ending
  there.
- level_after: the centre of the oscillation. With the decay ratio q = -(v3 - v2) / (v2 - v1)
  of successive swings it is v2 + (v3 - v2) / (1 + q), exact for a geometrically decaying
  alternation (Aitken's Δ² extrapolation).
- damping (c), per sample: -ln(q) / (t3 - t2); period: twice the mean time between extrema
  after the pivot.
- amplitude (b): the largest distance of v1, v2, v3 from the centre, signed like the first
  swing.

Limits: the estimates with n_min = 3 include the pivot, which is an extremum of the ringing only
for a release without a jump (a cosine from the old level). For Table 1's own model, a sine from
rest, and for a release that drops further than it rings, the centre and damping come out biased
(the damping can even look like growth); n_min >= 4 estimates from the ringing's own extrema.
An oscillation that starts in the direction the signal was already moving (a step up, no pause,
then ringing upwards) has its first peak as pivot, a quarter period late; so does a release that
comes before the previous ringing has fallen below A_min / 4 and rested (about 2 s for a
hose ringing at 2.5 Hz and 5 mN·m). Ringing around a moving centre (the robot keeps pushing)
is found, but the estimates assume a steady centre: the damping can come out as growth.

Cost: O(1) per sample; a chain keeps only its pivot and its last three extrema.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from dlod.detect.events import OscillationEvent
from dlod.detect.filters import MovingAverage
from dlod.detect.params import OscillationParams
from dlod.errors import InvalidSampleError

SUSTAINED_RATIO = 0.05
"""|ln q| below this means sustained (damping sign 0): amplitude within ~5 % per half period."""
SLOW_SWING = 3
"""Swings of one oscillation take similar times: within this factor of the one before."""
QUIET_SWINGS = 3
"""After this many times the latest swing of a chain (at least T_min) without an extremum, the
search starts afresh."""


class _Extremum:
    """A running maximum or minimum; once confirmed, an extremum of the signal."""

    __slots__ = ("confirmed_at", "departure", "index", "is_max", "level", "value")

    def __init__(self, is_max: bool, value: float, index: int, level: float) -> None:
        self.is_max = is_max
        self.value = value
        self.index = index
        self.departure = index  # last sample within a_min / 4 of value before the next swing
        self.level = level  # mean of the t_min samples ending at departure
        self.confirmed_at = index  # the sample that left it by a_min / 2

    def track(self, x: float, i: int, level: float, band: float) -> None:
        """Follow the signal beyond the value, or note it staying near."""
        beyond = x >= self.value if self.is_max else x <= self.value
        if beyond:
            self.value, self.index = x, i
        if beyond or abs(x - self.value) <= band:
            self.departure, self.level = i, level

    def left_by(self, x: float, hysteresis: float) -> bool:
        return x <= self.value - hysteresis if self.is_max else x >= self.value + hysteresis


@dataclass(frozen=True, slots=True)
class OscillationInternals:
    """The extremum search after the newest sample; levels in the feature's unit."""

    samples: int  # fed since the last reset
    pending_max: float | None  # the running maximum that may become the next extremum
    pending_min: float | None  # the running minimum likewise
    chain: int  # extrema in the current chain, its pivot included
    swing_time: int  # samples the latest swing of a chain took (0 before the first)
    reported: bool  # this episode of oscillation has had its event

    def to_dict(self) -> dict[str, float | int | bool | None]:
        """The fields by name, for JSON."""
        return {name: getattr(self, name) for name in self.__slots__}


class OscillationDetector:
    """Online P(a, b, c) detector; feed one sample at a time with :meth:`update`;
    :meth:`internals` shows the extremum search."""

    def __init__(self, params: OscillationParams) -> None:
        self.params = params
        self._mean = MovingAverage(params.t_min)
        self.reset()

    def reset(self) -> None:
        """Forget every sample, as if newly built."""
        self._count = 0
        self._mean.reset()
        self._high: _Extremum | None = None  # candidates for the next extremum
        self._low: _Extremum | None = None
        self._swing_time = 0  # samples the latest swing of a chain took, kept across chains
        self._checked_at = 0  # the latest confirmation or quiet spell
        self._reported = False  # this episode of oscillation has had its event
        self._end_chain()

    def update(self, x: float) -> OscillationEvent | None:
        """Add sample ``x``; return the event it completes, if any.

        :raises InvalidSampleError: for NaN, inf or |x| > 1e15; the detector is unchanged.
        """
        i = self._count
        InvalidSampleError.check(x, i)
        self._count = i + 1
        level = self._mean.update(x)
        a_min = self.params.a_min
        if self._is_quiet(i):
            self._quiet_spell(i)
        if self._high is None and self._low is None:  # the search starts here, either way
            self._high = _Extremum(True, x, i, level)
            self._low = _Extremum(False, x, i, level)
            return None
        for candidate in (self._high, self._low):
            if candidate is not None:
                candidate.track(x, i, level, a_min / 4)
        for candidate in (self._high, self._low):
            if candidate is not None and candidate.left_by(x, a_min / 2):
                candidate.confirmed_at = self._checked_at = i
                # the swing away from it is the hunt for the opposite extremum
                opposite = _Extremum(not candidate.is_max, x, i, level)
                self._high, self._low = (None, opposite) if candidate.is_max else (opposite, None)
                return self._add(candidate, i)
        return None

    def internals(self) -> OscillationInternals:
        """The state of the extremum search after the newest sample (for recordings)."""
        return OscillationInternals(
            samples=self._count,
            pending_max=self._high.value if self._high is not None else None,
            pending_min=self._low.value if self._low is not None else None,
            chain=self._members,
            swing_time=self._swing_time,
            reported=self._reported,
        )

    def _quiet_limit(self) -> int:
        return QUIET_SWINGS * max(self._swing_time, self.params.t_min)

    def _is_quiet(self, i: int) -> bool:
        """No extremum for a while, and the pending one has not moved either: at rest."""
        if self._swing_time == 0 or i - self._checked_at <= self._quiet_limit():
            return False
        pending = self._high if self._low is None else self._low if self._high is None else None
        return pending is not None and i - pending.index > self._quiet_limit()

    def _quiet_spell(self, i: int) -> None:
        """The chain and the episode are over; the search starts afresh from here."""
        self._end_chain()
        self._high = self._low = None
        self._checked_at = i
        self._reported = False

    def _end_chain(self) -> None:
        self._pivot: _Extremum | None = None  # the first extremum of the chain
        self._recent: deque[_Extremum] = deque(maxlen=3)  # its last three (pivot included)
        self._members = 0
        self._last_swing = 0  # samples the latest swing took
        self._later_spacing = 0  # samples between the extrema after the pivot

    def _start_chain(self, pivot: _Extremum) -> None:
        self._end_chain()
        self._pivot = pivot
        self._recent.append(pivot)
        self._members = 1

    def _add(self, extremum: _Extremum, i: int) -> OscillationEvent | None:
        p = self.params
        if not self._recent:
            self._start_chain(extremum)
            return None
        previous = self._recent[-1]
        spacing = extremum.index - previous.index
        swing = extremum.index - previous.departure
        if self._swing_time and not _similar(swing, self._swing_time):
            self._reported = False  # a motion of another time scale: a new episode
        too_small = abs(extremum.value - previous.value) < p.a_min
        if too_small or spacing < p.t_min or (p.t_max is not None and swing > p.t_max):
            self._start_chain(extremum)
            return None
        if self._members >= 2 and not _similar(swing, self._last_swing):
            self._start_chain(previous)  # the two swings are not of one oscillation
        self._recent.append(extremum)
        self._members += 1
        if self._members > 2:
            self._later_spacing += spacing
        self._last_swing = self._swing_time = swing
        if self._members < p.n_min or self._reported or self._pivot is None:
            return None
        self._reported = True
        return self._event(i, self._pivot)

    def _event(self, i: int, pivot: _Extremum) -> OscillationEvent:
        e1, e2, e3 = self._recent
        ratio = -(e3.value - e2.value) / (e2.value - e1.value)
        centre = e2.value + (e3.value - e2.value) / (1 + ratio)
        damping = -math.log(ratio) / (e3.index - e2.index)
        swing = -1 if pivot.is_max else 1
        shift = centre - pivot.level
        amplitude = max(abs(e.value - centre) for e in self._recent)
        return OscillationEvent(
            index=i,
            change_index=pivot.departure,
            signature=(
                0 if abs(shift) < self.params.a_min / 2 else (1 if shift > 0 else -1),
                swing,
                0 if abs(math.log(ratio)) < SUSTAINED_RATIO else (1 if ratio < 1 else -1),
            ),
            level_before=pivot.level,
            level_after=centre,
            amplitude=swing * amplitude,
            damping=damping,
            period=2 * self._later_spacing / (self._members - 2) if self._members > 2 else 0.0,
            extrema=self._members,
        )


def _similar(swing: int, other: int) -> bool:
    """Swings of one oscillation: durations within a factor SLOW_SWING of each other."""
    return swing <= SLOW_SWING * other and other <= SLOW_SWING * swing
