"""Synthetic feature signals of the paper's curve classes (Figure 4), for tests and benchmarks.

All signals are sampled once per index; levels in the feature's unit, slopes per sample.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

Signal = NDArray[np.float64]


def piecewise_linear(
    n: int,
    change: int,
    slope_before: float,
    slope_after: float,
    jump: float = 0.0,
    level: float = 0.0,
) -> Signal:
    """Two straight segments meeting at sample ``change`` (value ``level``).

    With a ``jump`` the second segment starts at ``level + jump``: the right limit at ``change``
    minus the left limit (Table 1's a).
    """
    t = np.arange(n, dtype=np.float64) - change
    before = level + slope_before * t
    after = level + jump + slope_after * t
    return np.where(t < 0, before, after)


def kinks(n: int, changes: Sequence[float], slopes: Sequence[float], level: float = 0.0) -> Signal:
    """A continuous polyline through (0, level) with slope ``slopes[j]`` after ``changes[j - 1]``.

    Changes may lie between samples (``300.4``), as real ones do.
    """
    if len(slopes) != len(changes) + 1:
        raise ValueError("one slope more than changes")
    t = np.arange(n, dtype=np.float64)
    signal = level + slopes[0] * t
    for change, before, after in zip(changes, slopes, slopes[1:], strict=False):
        signal += (after - before) * np.maximum(t - change, 0.0)
    return signal


def damped_release(
    n: int,
    change: int,
    level_before: float,
    level_after: float,
    damping: float,
    period: float,
    slope_before: float = 0.0,
) -> Signal:
    """A level (or ramp) that is released at ``change`` and rings down to ``level_after``.

    After the release f = level_after + (f(change) - level_after) cos(2π t / T) exp(-damping t)
    with T = period: continuous, from the old level, as when a pressed DLO slips off (Figure 10).
    """
    t = np.arange(n, dtype=np.float64) - change
    before = level_before + slope_before * t
    ringing = (level_before - level_after) * np.cos(2 * np.pi * t / period) * np.exp(-damping * t)
    return np.where(t < 0, before, level_after + ringing)


def damped_sine(
    n: int, change: int, level: float, amplitude: float, damping: float, period: float
) -> Signal:
    """Table 1's P model: f = a for t <= t0, then a + b sin(ω t) exp(-c t)."""
    t = np.arange(n, dtype=np.float64) - change
    ringing = amplitude * np.sin(2 * np.pi * t / period) * np.exp(-damping * t)
    return np.where(t < 0, level, level + ringing)


def with_noise(signal: Signal, sigma: float, seed: int) -> Signal:
    """The signal plus white Gaussian noise of standard deviation sigma."""
    return signal + np.random.default_rng(seed).normal(0.0, sigma, signal.shape)
