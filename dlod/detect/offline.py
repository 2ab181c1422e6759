"""Running the online detectors over a recorded signal, keeping the traces for plots."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from dlod.detect.events import TransitionEvent
from dlod.detect.filters import MovingAverage
from dlod.detect.oscillation import OscillationDetector
from dlod.detect.params import OscillationParams, SlopeChangeParams
from dlod.detect.slope import SlopeChangeDetector


@dataclass(frozen=True)
class DetectionRun:
    """Events in sample order, and per-sample traces (NaN before the detector is warm)."""

    signal: NDArray[np.float64]  # what the detectors saw: the samples after smoothing
    events: tuple[TransitionEvent, ...]
    slope: NDArray[np.float64]  # MSL slope of the window ending at each sample
    dm_ratio: NDArray[np.float64]
    slope_params: SlopeChangeParams | None
    oscillation_params: OscillationParams | None


def run_detectors(
    samples: Sequence[float] | NDArray[np.float64],
    slope: SlopeChangeParams | None,
    oscillation: OscillationParams | None,
    smoothing: int = 1,
) -> DetectionRun:
    """Feed every sample, in order, through the smoothing filter and both detectors.

    :raises InvalidSampleError: at the first NaN, inf or absurdly large sample.
    """
    average = MovingAverage(smoothing)
    slope_detector = SlopeChangeDetector(slope) if slope else None
    oscillation_detector = OscillationDetector(oscillation) if oscillation else None
    values = np.asarray(samples, dtype=np.float64).tolist()
    signal = np.empty(len(values))
    slopes = np.full(len(values), np.nan)
    ratios = np.full(len(values), np.nan)
    events: list[TransitionEvent] = []
    for j, x in enumerate(values):
        y = average.update(x)
        signal[j] = y
        if slope_detector is not None:
            if (change := slope_detector.update(y)) is not None:
                events.append(change)
            slopes[j] = np.nan if slope_detector.slope is None else slope_detector.slope
            ratios[j] = np.nan if slope_detector.dm_ratio is None else slope_detector.dm_ratio
        if oscillation_detector is not None and (ringing := oscillation_detector.update(y)):
            events.append(ringing)
    return DetectionRun(signal, tuple(events), slopes, ratios, slope, oscillation)
