"""Online detection of slope changes and jumps, L(a, b, c, d) (paper section 4.4).

The paper's algorithm, for step i and k + 1 samples per mean straight line (MSL):

- ``m_i``, ``b_i``: least-squares slope and intercept of samples i-k..i (x = 0..k);
- ``Δm_i = m_i - m_{i-k}``: slope change between the two MSLs that touch at sample i-k;
- ``Δm_ratio_i = Δm_i / m_{i-k}``: the relative slope change (Figure 8);
- ``IsValid_j``: the RMS deviation σ of samples j-k..j from their MSL is at most σ_max, and
  the largest deviation is at most ``maxdev_max`` times σ;
- at step i the sample ii = i - ε is a change of slope at i0 = ii - k when IsValid_ii and
  IsValid_{ii-k} hold, Δm_ratio has an extremum at ii within ±ε, |Δm_ratio_ii| >= Δm_ratio_min
  and Δm_ii >= Δm_min. A change at i0 is reported at i0 + k + ε.

The paper states this for rising slopes (m > 0, Δm > 0) and leaves the other sign cases to
"the signs of Δm_ratio and Δm". This module extends it as follows:

1. **Thresholds on magnitudes.** |Δm_ii| >= Δm_min replaces Δm_ii >= Δm_min, so falling
   slopes, slope decreases and roofs/valleys are found like the paper's case; the signs go
   into the signature instead.
2. **The ratio near a zero slope.** ``Δm_ratio_i = Δm_i / max(|m_{i-k}|, Δm_min)``. For the
   paper's case (m_{i-k} >= Δm_min > 0) this is its formula exactly. A slope before smaller
   than Δm_min counts as zero, and the relative change from a zero slope is unbounded, so the
   ratio is taken against Δm_min instead: then any change that passes |Δm| >= Δm_min also
   passes the ratio test (for Δm_ratio_min <= 1), and the ratio stays finite. Its sign is the
   sign of Δm whatever the sign of the slope before, so it is the same for f and -f.
3. **The extremum is searched on |Δm|, not on Δm_ratio.** Up to i0 + k the denominator
   m_{i-k} is the constant slope before, so both have their extremum at the same sample
   i0 + k. After i0 + k the ratio's denominator moves: for a roof or valley it passes through
   zero (the paper's ratio goes to ±∞ there, k/2 after the change), and when the slope after is
   zero the ratio stays at -1 for k samples, so its extremum no longer marks the change.
   |Δm| rises and falls as a tent with its peak at i0 + k in every sign case. Ties go to the
   earliest sample.
4. **The junction is not tested.** A change rarely falls exactly on a sample: between two
   samples, or rounded by a low-pass filter, it bends the signal at the junction of the two
   MSLs. That bend is the change, not a disturbance, so IsValid leaves out the
   ``junction_margin`` samples of each window next to the junction (default 1, the shared
   sample; 0 is the paper's test on all k + 1 samples) and fits its own line to the rest. The
   samples left out must still lie between the two lines (give or take the noise and the
   rounding of the corner), so a spike at the junction is no change. Every candidate, of the
   paper's test or of point 5, is reported only if these two lines show a slope change that
   passes the thresholds, or a jump; the slopes and the jump reported come from them.
5. **Jumps.** Two MSLs that share sample i0 cannot both be straight across a jump, so jumps
   use the window just before (i-2k-1..i-k-1, not sharing a sample). Where the jump lies, both
   windows are straight: their summed squared residuals ``fit_i = SSR_i + SSR_{i-k-1}`` have
   their minimum there (the least-squares change point), whatever the slopes do around the
   jump, while the extremum of |Δm| does not mark a jump. The step between the two MSLs,
   ``step_i = b_i - (b_{i-k-1} + (k+1) m_{i-k-1})``, says whether it is a jump: a kink between
   the two windows' end samples would give a step between 0 and their slope difference, so only
   the part outside that interval, ``unexplained_i``, counts. A candidate is ii where fit has its
   minimum within ±ε and either |unexplained_ii| >= jump_min or the MSLs' slope change passes
   the paper's thresholds. It is reported at i0 + k + ε if both windows are valid and the lines
   of point 4 show a jump (a step at i0 larger than jump_min plus what a kink inside the
   untested samples could explain: |Δm| (junction_margin + 1)) or a slope change passing the
   thresholds. A smaller step is reported as a slope change with a = 0.
6. **One change per k samples.** A candidate whose change lies less than k samples after the
   last reported one is dropped: its window before would contain that change and cannot be a
   straight line.
7. **Noise-free signals.** A perfect line has σ = 0, so the MaxDev test allows a rounding
   margin of 1e-9 times the magnitude of the samples.

Signature: a = sign(unexplained jump) (0 below jump_min), b = sign(slope before),
c = sign(slope after) (0 below Δm_min), d = sign(Δm) (0 below Δm_min; never 0 for a slope
change).

Cost: O(1) per sample from three running sums (Σy, Σjy and Σy² over the window, of samples
relative to a recent one; recomputed exactly once per buffer length), rings for the history and
monotonic deques for the ±ε extremum searches. IsValid, which needs every sample of a window, is
evaluated only for a candidate that has already passed the cheap thresholds; that is O(k) with
numpy, a few times per change. The first candidate can be checked after 2k + 2ε + 1 samples
(the warm-up).
"""

from __future__ import annotations

import math
import sys
from collections import deque
from dataclasses import dataclass

import numpy as np

from dlod.detect.events import SlopeChangeEvent
from dlod.detect.params import SlopeChangeParams
from dlod.errors import InvalidSampleError

ROUNDING_MARGIN = 1e-9
"""Deviations below this fraction of the samples' magnitude count as rounding, not noise."""


@dataclass(frozen=True, slots=True)
class _Line:
    """A least-squares line through some samples, by its slope and its value at their centre."""

    slope: float  # per sample
    centre: float  # sample index of the centre
    level: float  # value at the centre
    sigma: float  # RMS deviation of the samples from the line

    def at(self, index: float) -> float:
        return self.level + self.slope * (index - self.centre)


@dataclass(frozen=True, slots=True)
class SlopeInternals:
    """The detector's per-sample quantities after the newest sample (None until known).

    Slopes in the feature's unit per sample; ``sigma`` in the feature's unit.
    """

    samples: int  # fed since the last reset
    slope: float | None  # m_i: MSL slope of the newest k + 1 samples
    slope_before: float | None  # m_{i-k}: MSL slope of the window that ends where it starts
    dm: float | None  # Δm_i = m_i - m_{i-k}
    dm_ratio: float | None  # Δm_i / max(|m_{i-k}|, Δm_min)
    sigma: float | None  # RMS deviation of the newest k + 1 samples from their MSL
    unexplained_step: float | None  # |step| between the newest MSL and the one before it that
    # no kink between them explains (the jump test of point 5)
    last_change: int | None  # change_index of the last event since the reset

    def to_dict(self) -> dict[str, float | int | None]:
        """The fields by name, for JSON."""
        return {name: getattr(self, name) for name in self.__slots__}


class SlopeChangeDetector:
    """Online L(a, b, c, d) detector; feed one sample at a time with :meth:`update`.

    After each update, :attr:`slope` is the MSL slope of the newest window and
    :attr:`dm_ratio` its relative slope change (None until enough samples have arrived);
    :meth:`internals` has the rest of what the detector computed for that sample.
    """

    def __init__(self, params: SlopeChangeParams) -> None:
        self.params = params
        k, eps = params.k, params.eps_search
        self._k = k
        self._eps = eps
        self._x_mean = k / 2
        self._sxx = (k + 1) * ((k + 1) ** 2 - 1) / 12  # Σ (j - x_mean)² for j = 0..k
        self._samples_len = 2 * k + eps + 2  # oldest sample a candidate needs: i - 2k - ε - 1
        self._lines_len = k + eps + 2  # oldest MSL a candidate needs: i - ε - k - 1
        self._stats_len = 2 * eps + 1  # the extremum search window
        self._first_candidate = 2 * k + 1 + eps
        self.reset()

    def reset(self) -> None:
        """Forget every sample, as if newly built."""
        self._count = 0
        self._offset = 0.0  # stored samples are relative to it: the first, then a recent one
        self._samples = [0.0] * self._samples_len
        self._sum_y = 0.0
        self._sum_jy = 0.0
        self._sum_yy = 0.0
        self._slopes = [0.0] * self._lines_len
        self._intercepts = [0.0] * self._lines_len
        self._residuals = [0.0] * self._lines_len  # SSR of each MSL
        self._abs_dm = [0.0] * self._stats_len
        self._abs_unexplained = [0.0] * self._stats_len
        self._fit = [0.0] * self._stats_len
        self._dm_peaks: deque[int] = deque()
        self._fit_troughs: deque[int] = deque()
        self._last_change = -self._k
        self.slope: float | None = None
        self.dm_ratio: float | None = None

    def update(self, x: float) -> SlopeChangeEvent | None:
        """Add sample ``x``; return the event it completes, if any.

        :raises InvalidSampleError: for NaN, inf or |x| > 1e15; the detector is unchanged.
        """
        i = self._count
        InvalidSampleError.check(x, i)
        if i == 0:
            self._offset = x
        self._add_sample(i, x - self._offset)
        self._count = i + 1
        k = self._k
        if i < k:
            return None
        m, b = self._store_msl(i)
        self.slope = m
        if i < 2 * k:
            return None
        m_before = self._slopes[(i - k) % self._lines_len]
        dm = m - m_before
        self.dm_ratio = dm / max(abs(m_before), self.params.dm_min)
        unexplained, fit = 0.0, 0.0
        if i > 2 * k:
            g = (i - k - 1) % self._lines_len
            m_left = self._slopes[g]
            unexplained = _unexplained(b - (self._intercepts[g] + (k + 1) * m_left), m - m_left)
            fit = self._residuals[i % self._lines_len] + self._residuals[g]
        s = i % self._stats_len
        self._abs_dm[s] = abs(dm)
        self._abs_unexplained[s] = abs(unexplained)
        self._fit[s] = fit
        self._push(self._dm_peaks, self._abs_dm, i, larger=True)
        self._push(self._fit_troughs, self._fit, i, larger=False)
        ii = i - self._eps
        if ii < self._first_candidate:
            return None
        is_kink = self._dm_peaks[0] == ii
        is_jump = self._fit_troughs[0] == ii
        if not (is_kink or is_jump):
            return None
        return self._evaluate(i, ii, is_kink, is_jump)

    def internals(self) -> SlopeInternals:
        """What the detector computed for the newest sample (for recordings and plots)."""
        i, k = self._count - 1, self._k
        sigma = dm = step = slope_before = None
        if i >= k:
            sigma = math.sqrt(self._residuals[i % self._lines_len] / (k + 1))
        if i >= 2 * k and self.slope is not None:
            slope_before = self._slopes[(i - k) % self._lines_len]
            dm = self.slope - slope_before
            step = self._abs_unexplained[i % self._stats_len]
        return SlopeInternals(
            samples=self._count,
            slope=self.slope,
            slope_before=slope_before,
            dm=dm,
            dm_ratio=self.dm_ratio,
            sigma=sigma,
            unexplained_step=step,
            last_change=self._last_change if self._last_change >= 0 else None,
        )

    def _add_sample(self, i: int, y: float) -> None:
        samples = self._samples
        n = self._k + 1
        if i >= n:  # slide: x of every kept sample drops by one, the new one enters at x = k
            old = samples[(i - n) % self._samples_len]
            self._sum_jy += old - self._sum_y + self._k * y
            self._sum_y += y - old
            self._sum_yy += y * y - old * old
        else:
            self._sum_jy += i * y
            self._sum_y += y
            self._sum_yy += y * y
        samples[i % self._samples_len] = y
        if i % self._samples_len == self._samples_len - 1 and i >= n:
            self._resync(i, y)

    def _resync(self, i: int, y: float) -> None:
        """Move the offset to the newest sample and recompute the sums exactly.

        Once per buffer length: the sums then never drift, and samples stay small relative to
        the offset, however far the signal wanders from where it started.
        """
        self._offset += y
        for ring in (self._samples, self._intercepts):
            for j, value in enumerate(ring):
                ring[j] = value - y
        window = self._between(i - self._k, i)
        self._sum_y = float(window.sum())
        self._sum_jy = float(np.arange(self._k + 1) @ window)
        self._sum_yy = float(window @ window)

    def _store_msl(self, i: int) -> tuple[float, float]:
        """Slope and intercept (at x = 0) of the MSL ending at i, kept with its SSR."""
        n = self._k + 1
        sxy = self._sum_jy - self._x_mean * self._sum_y
        m = sxy / self._sxx
        b = self._sum_y / n - m * self._x_mean
        h = i % self._lines_len
        self._slopes[h] = m
        self._intercepts[h] = b
        self._residuals[h] = max(0.0, self._sum_yy - self._sum_y**2 / n - sxy * m)
        return m, b

    def _push(self, queue: deque[int], ring: list[float], i: int, larger: bool) -> None:
        """Keep ``queue`` the indices of the running extremum over the last 2ε+1 samples."""
        value = ring[i % self._stats_len]
        while queue and (
            ring[queue[-1] % self._stats_len] < value
            if larger
            else ring[queue[-1] % self._stats_len] > value
        ):
            queue.pop()
        queue.append(i)
        if queue[0] <= i - self._stats_len:
            queue.popleft()

    def _evaluate(self, i: int, ii: int, is_kink: bool, is_jump: bool) -> SlopeChangeEvent | None:
        """Check a candidate at ii: thresholds, then the two windows (points 4 and 5)."""
        change = ii - self._k
        if change - self._last_change < self._k:
            return None
        after = self._slopes[ii % self._lines_len]
        if is_kink and self._is_slope_change(self._slopes[change % self._lines_len], after):
            event = self._confirm(i, change, before_end=change)
            if event is not None:
                return event
        if is_jump and (
            self._abs_unexplained[ii % self._stats_len] >= self.params.jump_threshold
            or self._is_slope_change(self._slopes[(change - 1) % self._lines_len], after)
        ):
            return self._confirm(i, change, before_end=change - 1)
        return None

    def _is_slope_change(self, before: float, after: float) -> bool:
        """The paper's thresholds, |Δm| >= Δm_min and |Δm_ratio| >= Δm_ratio_min."""
        p = self.params
        dm = after - before
        return abs(dm) >= p.dm_min and abs(dm) / max(abs(before), p.dm_min) >= p.dm_ratio_min

    def _confirm(self, i: int, change: int, before_end: int) -> SlopeChangeEvent | None:
        """The event, if both windows (less the junction margin) are straight lines, the
        untested samples lie between them, and the lines show a jump or a slope change."""
        k, p = self._k, self.params
        margin = p.junction_margin
        before = self._valid_line(before_end - k, before_end - margin)
        after = self._valid_line(change + margin, change + k)
        if before is None or after is None:
            return None
        if not self._between_lines(before_end - margin + 1, change + margin - 1, before, after):
            return None
        step = after.at(change) - before.at(change)  # the jump at the change sample
        dm = after.slope - before.slope
        untested = change - (before_end - margin)  # to the farthest untested sample's neighbour
        unexplained = math.copysign(max(0.0, abs(step) - abs(dm) * untested), step)
        a = _sign(unexplained, p.jump_threshold)
        if a == 0 and not self._is_slope_change(before.slope, after.slope):
            return None
        self._last_change = change
        return SlopeChangeEvent(
            index=i,
            change_index=change,
            signature=(
                a,
                _sign(before.slope, p.dm_min),
                _sign(after.slope, p.dm_min),
                _sign(dm, p.dm_min),
            ),
            slope_before=before.slope,
            slope_after=after.slope,
            dm_ratio=dm / max(abs(before.slope), p.dm_min),
            jump=step,
        )

    def _between_lines(self, start: int, stop: int, before: _Line, after: _Line) -> bool:
        """Whether the untested samples start..stop lie between the two lines (a spike does not).

        Beyond them by the noise a valid window may have, or by what rounding the corner over
        the untested samples can take off (the slope change times the junction margin).
        """
        if start > stop:
            return True
        y = self._between(start, stop) + self._offset
        tolerance = (
            self.params.maxdev_max * max(before.sigma, after.sigma)
            + abs(after.slope - before.slope) * self.params.junction_margin
            + _rounding_margin(float(np.max(np.abs(y))))
        )
        for j, value in enumerate(y.tolist(), start=start):
            low, high = sorted((before.at(j), after.at(j)))
            if not low - tolerance <= value <= high + tolerance:
                return False
        return True

    def _between(self, start: int, stop: int) -> np.ndarray:
        """Samples start..stop (relative to the offset) from the ring."""
        length = stop - start + 1
        first = start % self._samples_len
        if first + length <= self._samples_len:
            return np.array(self._samples[first : first + length])
        return np.array(self._samples[first:] + self._samples[: first + length - self._samples_len])

    def _valid_line(self, start: int, stop: int) -> _Line | None:
        """IsValid for samples start..stop: their line, or None if they do not lie on one."""
        y = self._between(start, stop)
        x = np.arange(len(y)) - (len(y) - 1) / 2
        slope = float(x @ y) / float(x @ x)
        level = float(y.mean())
        deviation = np.abs(y - (level + slope * x))
        sigma = math.sqrt(float(np.mean(deviation * deviation)))
        margin = _rounding_margin(abs(self._offset) + float(np.max(np.abs(y))))
        p = self.params
        if sigma > p.sigma_max or float(deviation.max()) > p.maxdev_max * sigma + margin:
            return None
        return _Line(slope, (start + stop) / 2, level + self._offset, sigma)


def _rounding_margin(magnitude: float) -> float:
    """Deviations that are rounding at this magnitude (any, for subnormal samples)."""
    return max(ROUNDING_MARGIN * magnitude, sys.float_info.min)


def _unexplained(step: float, slope_change: float) -> float:
    """The part of a step between two samples that no kink between them explains."""
    low, high = (slope_change, 0.0) if slope_change < 0 else (0.0, slope_change)
    if step < low:
        return step - low
    return step - high if step > high else 0.0


def _sign(value: float, zero_below: float) -> int:
    """-1, 0 or 1; 0 when |value| < zero_below."""
    if abs(value) < zero_below:
        return 0
    return 1 if value > 0 else -1
