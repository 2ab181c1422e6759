"""Online detectors, one sample at a time: slope change L(a,b,c,d) and oscillation P(a,b,c)."""

from dlod.detect.events import OscillationEvent, SlopeChangeEvent, TransitionEvent
from dlod.detect.filters import MovingAverage
from dlod.detect.oscillation import OscillationDetector, OscillationInternals
from dlod.detect.params import OscillationParams, SlopeChangeParams
from dlod.detect.slope import SlopeChangeDetector, SlopeInternals

__all__ = [
    "MovingAverage",
    "OscillationDetector",
    "OscillationEvent",
    "OscillationInternals",
    "OscillationParams",
    "SlopeChangeDetector",
    "SlopeChangeEvent",
    "SlopeChangeParams",
    "SlopeInternals",
    "TransitionEvent",
]
