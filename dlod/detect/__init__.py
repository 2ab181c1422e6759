"""Online detectors, one sample at a time: slope change L(a,b,c,d) and oscillation P(a,b,c)."""

from dlod.detect.events import OscillationEvent, SlopeChangeEvent, TransitionEvent
from dlod.detect.filters import MovingAverage
from dlod.detect.oscillation import OscillationDetector
from dlod.detect.params import OscillationParams, SlopeChangeParams
from dlod.detect.slope import SlopeChangeDetector

__all__ = [
    "MovingAverage",
    "OscillationDetector",
    "OscillationEvent",
    "OscillationParams",
    "SlopeChangeDetector",
    "SlopeChangeEvent",
    "SlopeChangeParams",
    "TransitionEvent",
]
