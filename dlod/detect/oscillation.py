"""Online detection of damped oscillations, P(a, b, c) (paper section 4.4, Figure 10).

An online extremum search with hysteresis A_min: a running maximum becomes an extremum once
the signal has fallen A_min below it (a minimum likewise), so consecutive extrema alternate and
are at least A_min apart by construction.

The paper detects an oscillation "when there are n_min consecutive extrema, each having a
temporal distance of at least T_min and an elongational distance of at least A_min to the
preceding one". The extremum preceding the first of them is the *pivot*, where the oscillation
began; after a release from a steady or sloped level it is the old level. A swing (the move to
the next extremum) shorter than T_min, or longer than T_max if given, starts a new chain with its
extremum as the pivot. So does a swing that took more than twice as long as the one after it:
it belongs to the slow motion before the oscillation (the ramp of a pressing contact that then
slips off), and the extremum between them becomes the pivot. One event per chain.

Estimates, from the pivot and the last three extrema e1, e2, e3 (all after the pivot):

- change_index: the pivot's departure, the last sample at which the signal was still within
  A_min / 2 of the pivot's value; level_before (a): the mean of the T_min samples ending there.
- level_after: the centre of the oscillation. With the decay ratio q = -(v3 - v2) / (v2 - v1)
  of successive swings it is v2 + (v3 - v2) / (1 + q), exact for a geometrically decaying
  alternation (Aitken's Δ² extrapolation).
- damping (c), per sample: -ln(q) / (t3 - t2); period: twice the mean duration of the swings
  after the first (the first may start from rest and take a quarter period only).
- amplitude (b): e1's distance from the centre, signed like the first swing.

Limits: an oscillation that starts from rest in the direction the signal was already moving
(a step up, a pause, then ringing that starts upwards) has no extremum at its start; its pivot is
its first extremum and change_index comes a quarter period late. With n_min = 3 and a release
that also jumps, the centre and damping come from the first three extrema after the jump.

Cost: O(1) per sample; a chain keeps only its pivot and its last three extrema.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from dlod.detect.events import OscillationEvent
from dlod.detect.filters import MovingAverage
from dlod.detect.params import OscillationParams
from dlod.errors import NonFiniteSampleError

SUSTAINED_RATIO = 0.05
"""|ln q| below this means sustained (damping sign 0): amplitude within ~5 % per half period."""


@dataclass(frozen=True, slots=True)
class _Extremum:
    index: int
    value: float
    is_max: bool
    departure: int  # last sample still within a_min / 2 of the value, before the next swing
    level: float  # mean of the t_min samples ending at departure


class _Candidate:
    """The running maximum (or minimum) that may become the next extremum."""

    __slots__ = ("departure", "index", "is_max", "level", "value")

    def __init__(self, is_max: bool, value: float, index: int, level: float) -> None:
        self.is_max = is_max
        self.value = value
        self.index = index
        self.departure = index
        self.level = level

    def track(self, x: float, i: int, level: float, band: float) -> None:
        beyond = x >= self.value if self.is_max else x <= self.value
        if beyond:
            self.value, self.index = x, i
        if beyond or abs(x - self.value) <= band:
            self.departure, self.level = i, level

    def left_by(self, x: float, a_min: float) -> bool:
        return x <= self.value - a_min if self.is_max else x >= self.value + a_min

    def freeze(self) -> _Extremum:
        return _Extremum(self.index, self.value, self.is_max, self.departure, self.level)


class OscillationDetector:
    """Online P(a, b, c) detector; feed one sample at a time with :meth:`update`."""

    def __init__(self, params: OscillationParams) -> None:
        self.params = params
        self._mean = MovingAverage(params.t_min)
        self.reset()

    def reset(self) -> None:
        """Forget every sample, as if newly built."""
        self._count = 0
        self._mean.reset()
        self._high: _Candidate | None = None
        self._low: _Candidate | None = None
        self._pivot: _Extremum | None = None  # where the current chain of swings began
        self._recent: deque[_Extremum] = deque(maxlen=3)  # the last extrema after the pivot
        self._swings = 0  # qualifying swings since the pivot
        self._last_swing = 0  # samples the latest swing took
        self._later_spacing = 0  # samples taken by the swings after the first
        self._reported = False

    def update(self, x: float) -> OscillationEvent | None:
        """Add sample ``x``; return the event it completes, if any.

        :raises NonFiniteSampleError: for NaN or inf; the detector is unchanged.
        """
        i = self._count
        NonFiniteSampleError.check(x, i)
        self._count = i + 1
        level = self._mean.update(x)
        a_min = self.params.a_min
        band = a_min / 2
        if self._high is None and self._low is None:
            self._high = _Candidate(True, x, i, level)
            self._low = _Candidate(False, x, i, level)
            return None
        for candidate in (self._high, self._low):
            if candidate is not None:
                candidate.track(x, i, level, band)
        for candidate in (self._high, self._low):
            if candidate is not None and candidate.left_by(x, a_min):
                extremum = candidate.freeze()
                # the swing away from it is the hunt for the opposite extremum
                opposite = _Candidate(not extremum.is_max, x, i, level)
                self._high, self._low = (None, opposite) if extremum.is_max else (opposite, None)
                return self._add(extremum, i)
        return None

    def _add(self, extremum: _Extremum, i: int) -> OscillationEvent | None:
        previous = self._recent[-1] if self._recent else self._pivot
        p = self.params
        spacing = extremum.index - previous.index if previous is not None else 0
        if previous is None or spacing < p.t_min or (p.t_max is not None and spacing > p.t_max):
            self._restart(extremum)
            return None
        if self._swings and self._last_swing > 2 * spacing:
            self._restart(previous)  # that swing was too slow to belong to this oscillation
        pivot = self._pivot
        if pivot is None:
            return None
        self._recent.append(extremum)
        self._swings += 1
        if self._swings == 1:
            self._last_swing = extremum.index - pivot.departure
        else:
            self._last_swing = spacing
            self._later_spacing += spacing
        if self._swings < p.n_min or self._reported:
            return None
        self._reported = True
        return self._event(i, pivot)

    def _restart(self, pivot: _Extremum) -> None:
        self._pivot = pivot
        self._recent.clear()
        self._swings = 0
        self._last_swing = 0
        self._later_spacing = 0
        self._reported = False

    def _event(self, i: int, pivot: _Extremum) -> OscillationEvent:
        e1, e2, e3 = self._recent
        ratio = -(e3.value - e2.value) / (e2.value - e1.value)
        centre = e2.value + (e3.value - e2.value) / (1 + ratio)
        damping = -math.log(ratio) / (e3.index - e2.index)
        swing = -1 if pivot.is_max else 1
        shift = centre - pivot.level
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
            amplitude=swing * abs(e1.value - centre),
            damping=damping,
            period=2 * self._later_spacing / (self._swings - 1),
            extrema=self._swings,
        )
