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
4. **Jumps.** Two MSLs that share sample i0 cannot both be straight across a jump. For the
   jump at the start of window i the MSL of samples i-2k-1..i-k-1 (the window just before,
   not sharing a sample) is extrapolated one sample to i-k and compared with the MSL of i-k..i:
   ``jump_i = b_i - (b_{i-k-1} + (k+1) m_{i-k-1})``. Between two samples a step and a kink
   cannot be told apart: a kink at i-k-1 gives jump_i = Δm'_i (= m_i - m_{i-k-1}), one at i-k
   gives 0, one in between a value between the two. Only the part of the step outside the
   interval [0, Δm'_i] is a jump: ``unexplained_i``. A jump at i0 is reported at i0 + k + ε when
   |unexplained| has its extremum at ii within ±ε, |unexplained_ii| >= jump_min and both of
   these windows are valid.
5. **One change per k samples.** A candidate whose change lies less than k samples after the
   last reported one is dropped: its window before would contain that change and cannot be a
   straight line.
6. **Noise-free signals.** A perfect line has σ = 0, so the MaxDev test allows a rounding
   margin of 1e-9 times the magnitude of the samples.

Signature: a = sign(unexplained jump) (0 below jump_min), b = sign(slope before),
c = sign(slope after) (0 below Δm_min), d = sign(Δm) (0 below Δm_min).

Cost: O(1) per sample from two running sums (Σy and Σjy over the window; recomputed exactly
once per buffer length), rings for the history and monotonic deques for the ±ε extremum
search. IsValid, which needs every sample of a window, is evaluated only for a candidate that
has already passed the cheap thresholds; that is O(k) with numpy, a few times per change.
The first candidate can be checked after 2k + 2ε + 1 samples (the warm-up).
"""

from __future__ import annotations

import math
import sys
from collections import deque

import numpy as np

from dlod.detect.events import SlopeChangeEvent
from dlod.detect.params import SlopeChangeParams
from dlod.errors import InvalidSampleError

ROUNDING_MARGIN = 1e-9
"""Deviations below this fraction of the samples' magnitude count as rounding, not noise."""


class SlopeChangeDetector:
    """Online L(a, b, c, d) detector; feed one sample at a time with :meth:`update`.

    After each update, :attr:`slope` is the MSL slope of the newest window and
    :attr:`dm_ratio` its relative slope change (None until enough samples have arrived).
    """

    def __init__(self, params: SlopeChangeParams) -> None:
        self.params = params
        k, eps = params.k, params.eps_search
        self._k = k
        self._eps = eps
        self._x_mean = k / 2
        self._sxx = (k + 1) * ((k + 1) ** 2 - 1) / 12  # Σ (j - x_mean)² for j = 0..k
        self._x_centered = np.arange(k + 1) - self._x_mean
        self._samples_len = 2 * k + eps + 2  # oldest sample a candidate needs: i - 2k - ε - 1
        self._lines_len = k + eps + 2  # oldest MSL a candidate needs: i - ε - k - 1
        self._stats_len = 2 * eps + 1  # the extremum search window
        self._first_candidate = 2 * k + 1 + eps
        self.reset()

    def reset(self) -> None:
        """Forget every sample, as if newly built."""
        self._count = 0
        self._offset = 0.0  # the first sample; stored samples are relative to it
        self._samples = [0.0] * self._samples_len
        self._sum_y = 0.0
        self._sum_jy = 0.0
        self._slopes = [0.0] * self._lines_len
        self._intercepts = [0.0] * self._lines_len
        self._abs_dm = [0.0] * self._stats_len
        self._abs_jump = [0.0] * self._stats_len
        self._dm_peaks: deque[int] = deque()
        self._jump_peaks: deque[int] = deque()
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
        m = (self._sum_jy - self._x_mean * self._sum_y) / self._sxx
        b = self._sum_y / (k + 1) - m * self._x_mean
        h = i % self._lines_len
        self._slopes[h] = m
        self._intercepts[h] = b
        self.slope = m
        if i < 2 * k:
            return None
        m_before = self._slopes[(i - k) % self._lines_len]
        dm = m - m_before
        self.dm_ratio = dm / max(abs(m_before), self.params.dm_min)
        jump = 0.0
        if i > 2 * k:
            g = (i - k - 1) % self._lines_len
            m_left = self._slopes[g]
            jump = _unexplained(b - (self._intercepts[g] + (k + 1) * m_left), m - m_left)
        self._push_peak(self._dm_peaks, self._abs_dm, i, abs(dm))
        self._push_peak(self._jump_peaks, self._abs_jump, i, abs(jump))
        ii = i - self._eps
        if ii < self._first_candidate:
            return None
        is_kink = self._dm_peaks[0] == ii
        is_jump = self._jump_peaks[0] == ii
        if not (is_kink or is_jump):
            return None
        return self._evaluate(i, ii, is_kink, is_jump)

    def _add_sample(self, i: int, y: float) -> None:
        samples = self._samples
        n = self._k + 1
        if i >= n:  # slide: x of every kept sample drops by one, the new one enters at x = k
            old = samples[(i - n) % self._samples_len]
            self._sum_jy += old - self._sum_y + self._k * y
            self._sum_y += y - old
        else:
            self._sum_jy += i * y
            self._sum_y += y
        samples[i % self._samples_len] = y
        if i % self._samples_len == self._samples_len - 1 and i >= n:
            window = self._window(i)
            self._sum_y = float(window.sum())
            self._sum_jy = float(np.arange(n) @ window)

    def _push_peak(self, peaks: deque[int], ring: list[float], i: int, value: float) -> None:
        """Keep ``peaks`` the indices of decreasing |values| in the last 2ε+1 samples."""
        ring[i % self._stats_len] = value
        while peaks and ring[peaks[-1] % self._stats_len] < value:
            peaks.pop()
        peaks.append(i)
        if peaks[0] <= i - self._stats_len:
            peaks.popleft()

    def _evaluate(self, i: int, ii: int, is_kink: bool, is_jump: bool) -> SlopeChangeEvent | None:
        """Check a candidate at ii; the MSL before is the one ending at (or just before) i0."""
        change = ii - self._k
        if change - self._last_change < self._k:
            return None
        if is_kink and self._is_slope_change(ii, change):
            before = self._slopes[change % self._lines_len]
        elif is_jump and self._is_jump(ii, change):
            before = self._slopes[(change - 1) % self._lines_len]
        else:
            return None
        return self._event(i, change, before, self._slopes[ii % self._lines_len])

    def _is_slope_change(self, ii: int, change: int) -> bool:
        p = self.params
        if self._abs_dm[ii % self._stats_len] < p.dm_min:
            return False
        before = self._slopes[change % self._lines_len]
        ratio = (self._slopes[ii % self._lines_len] - before) / max(abs(before), p.dm_min)
        return abs(ratio) >= p.dm_ratio_min and self._valid(ii) and self._valid(change)

    def _is_jump(self, ii: int, change: int) -> bool:
        if self._abs_jump[ii % self._stats_len] < self.params.jump_threshold:
            return False
        return self._valid(ii) and self._valid(change - 1)

    def _event(self, i: int, change: int, before: float, after: float) -> SlopeChangeEvent:
        k, p = self._k, self.params
        g = (change - 1) % self._lines_len
        m_left = self._slopes[g]
        jump = self._intercepts[(change + k) % self._lines_len] - (
            self._intercepts[g] + (k + 1) * m_left
        )
        dm = after - before
        self._last_change = change
        return SlopeChangeEvent(
            index=i,
            change_index=change,
            signature=(
                _sign(_unexplained(jump, after - m_left), p.jump_threshold),
                _sign(before, p.dm_min),
                _sign(after, p.dm_min),
                _sign(dm, p.dm_min),
            ),
            slope_before=before,
            slope_after=after,
            dm_ratio=dm / max(abs(before), p.dm_min),
            jump=jump,
        )

    def _window(self, j: int) -> np.ndarray:
        """Samples j-k..j (relative to the offset) from the ring."""
        n = self._k + 1
        start = (j - self._k) % self._samples_len
        if start + n <= self._samples_len:
            return np.array(self._samples[start : start + n])
        return np.array(self._samples[start:] + self._samples[: start + n - self._samples_len])

    def _valid(self, j: int) -> bool:
        """IsValid_j: the window j-k..j lies close enough to its MSL."""
        y = self._window(j)
        slope = float(self._x_centered @ y) / self._sxx
        deviation = np.abs(y - (y.mean() + slope * self._x_centered))
        sigma = math.sqrt(float(np.mean(deviation * deviation)))
        magnitude = abs(self._offset) + float(np.max(np.abs(y)))
        margin = max(ROUNDING_MARGIN * magnitude, sys.float_info.min)  # subnormals: all rounding
        p = self.params
        return sigma <= p.sigma_max and float(deviation.max()) <= p.maxdev_max * sigma + margin


def _unexplained(jump: float, slope_change: float) -> float:
    """The part of a step between two samples that no kink between them explains."""
    low, high = (slope_change, 0.0) if slope_change < 0 else (0.0, slope_change)
    if jump < low:
        return jump - low
    return jump - high if jump > high else 0.0


def _sign(value: float, zero_below: float) -> int:
    """-1, 0 or 1; 0 when |value| < zero_below."""
    if abs(value) < zero_below:
        return 0
    return 1 if value > 0 else -1
