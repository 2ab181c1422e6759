"""One feature stream: the newest sample and the recent series of every named feature, and the
detectors attached to features by name.

::

    stream = FeatureStream()
    ft.add_callback(stream.push_ft)  # every F/T sample, on the driver's event loop
    stream.attach("ft.M_abs", SlopeChangeDetector(SlopeChangeParams.hose()))
    stream.tare()  # in state N, gripper at rest
    # every control tick (10 ms):
    for found in stream.tick(clock.now()):  # F/T features taken, detectors stepped
        ...  # found.feature, found.change_t_s, found.event
    stream.latest("ft.M_abs")  # FeatureSample(t_s, value, valid, reason)
    stream.series("ft.M_abs", since_s=move_start_s)  # numpy arrays t_s, value, valid
    # every camera frame, from the vision process:
    stream.push_vision_features(capture_time_s, features)

Names, units and meanings are in :mod:`dlod.features.names`; an unknown name raises
:class:`~dlod.errors.UnknownFeatureError`. Time stamps are monotonic seconds, the clock of the
drivers' stamps (``time.monotonic()``), so ``tick(now_s)`` takes that clock too.

**Rates.** F/T samples only update the filters (:mod:`dlod.features.ft`); each :meth:`tick`
appends one sample per F/T feature, the newest filtered value, stamped with the newest F/T
sample's receipt time. A vision sample appends one sample per vision feature when it is pushed,
stamped with its capture time. Attached detectors are stepped in :meth:`tick`, once for every
sample of their feature since the previous tick: at the control rate for F/T features (the
paper's Δt = 10 ms, so detector parameters are per tick), at the camera's rate for vision.

**History.** Each feature keeps its last ``history_s * control_rate_hz`` samples (at least
``history_s`` of a feature sampled at up to the control rate) in a preallocated ring.
:meth:`series` since a time older than that returns every sample still kept, with
``complete=False``.

**Validity.** Every sample carries a flag (see :mod:`dlod.features.ft` for F/T; a vision
sample is invalid when the features object says so, no workpiece for instance, or when a value
is missing or not finite). An invalid sample resets the detectors of its feature: they start
again, warm-up included, with the next valid sample, and never fit a line across bad data.

**Threads.** One lock guards the stream: F/T samples may come from the driver's event loop
while the control loop ticks in another thread. Detectors run under it, in :meth:`tick`.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Protocol

from pydantic import BaseModel, ConfigDict, Field

from dlod.detect.events import TransitionEvent
from dlod.errors import MAX_SAMPLE_MAGNITUDE, UnknownFeatureError
from dlod.features.ft import FtFeatureConfig, FtFeatures, FtSampleLike
from dlod.features.names import FEATURES, FT_FEATURES, VISION_NAMES, FeatureSpec, feature_spec
from dlod.features.series import FeatureRing, FeatureSample, FeatureSeries

NO_VALUE = "no value"


class Detector(Protocol):
    """An online detector: one sample at a time (``SlopeChangeDetector``,
    ``OscillationDetector``)."""

    def update(self, x: float) -> TransitionEvent | None: ...

    def reset(self) -> None: ...


class VisionFeaturesLike(Protocol):
    """A vision features object: a validity flag and attributes named by VISION_FIELDS."""

    @property
    def valid(self) -> bool: ...


VISION_FIELDS: Mapping[str, tuple[str, int | None]] = MappingProxyType(
    {
        "vision.l": ("l", None),
        "vision.a": ("a", None),
        "vision.p_u": ("p", 0),
        "vision.p_v": ("p", 1),
        "vision.g": ("g", None),
        "vision.kappa_max": ("curvature_max", None),
        "vision.kappa_sum": ("curvature_sum", None),
        "vision.u": ("u", None),
        "vision.n": ("n", None),
    }
)
"""Where :func:`vision_values` finds each vision feature: (attribute, index or None)."""


def vision_values(
    features: object, fields: Mapping[str, tuple[str, int | None]] = VISION_FIELDS
) -> dict[str, float]:
    """The named scalars of a vision features object; None becomes NaN (no value).

    :raises TypeError: the object lacks an attribute ``fields`` names.
    """
    values = {}
    for name, (attribute, index) in fields.items():
        try:
            value = getattr(features, attribute)
        except AttributeError:
            kind = type(features).__name__
            raise TypeError(f"{kind} has no {attribute!r} for {name}: pass fields=") from None
        if value is not None and index is not None:
            value = value[index]
        values[name] = math.nan if value is None else float(value)
    return values


@dataclass(frozen=True, slots=True)
class FeatureEvent:
    """A detector's event on a named feature.

    ``t_s`` is the stamp of the sample whose update reported it, ``change_t_s`` the stamp of
    the sample at ``event.change_index`` (the change itself; NaN if no longer in the history).
    """

    feature: str
    t_s: float
    change_t_s: float
    event: TransitionEvent


class FeatureStreamConfig(BaseModel):
    """History length and control rate of a :class:`FeatureStream`; its F/T feature path."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    history_s: float = Field(10.0, gt=0.0, le=600.0)
    control_rate_hz: float = Field(100.0, gt=0.0, le=10_000.0)
    ft: FtFeatureConfig = Field(default_factory=FtFeatureConfig)

    @property
    def capacity(self) -> int:
        """Samples kept per feature."""
        return math.ceil(self.history_s * self.control_rate_hz)


class _Attachment:
    """A detector on a feature: it has been fed the samples start_seq..next_seq - 1."""

    __slots__ = ("detector", "next_seq", "ring", "start_seq")

    def __init__(self, detector: Detector, ring: FeatureRing) -> None:
        self.detector = detector
        self.ring = ring
        self.start_seq = self.next_seq = ring.count


class FeatureStream:
    """Every named feature: the newest sample, a bounded series, attached detectors."""

    def __init__(self, config: FeatureStreamConfig | None = None) -> None:
        self.config = config or FeatureStreamConfig()
        capacity = self.config.capacity
        self._rings = {name: FeatureRing(name, capacity) for name in FEATURES}
        self._ft_rings = tuple(self._rings[name] for name in FT_FEATURES)
        self._vision_rings = tuple(self._rings[name] for name in VISION_NAMES)
        self._ft = FtFeatures(self.config.ft)
        self._attachments: list[_Attachment] = []
        self._lock = threading.Lock()
        self.vision_out_of_order = 0  # vision samples refused: captured before the newest

    @property
    def names(self) -> tuple[str, ...]:
        """Every feature name, in the registry's order."""
        return tuple(self._rings)

    @staticmethod
    def spec(name: str) -> FeatureSpec:
        """Unit and meaning of ``name``.

        :raises ~dlod.errors.UnknownFeatureError: no feature has that name.
        """
        return feature_spec(name)

    # F/T in (hot path)

    def push_ft(self, sample: FtSampleLike) -> None:
        """Take one F/T driver sample (its tared wrench); a callback for ``FtDriver``."""
        with self._lock:
            self._ft.push_sample(sample)

    def push_wrench(self, stamp_s: float, wrench: Sequence[float], usable: bool = True) -> None:
        """Take one F/T sample as Fx, Fy, Fz (N), Mx, My, Mz (N·m), frame S."""
        with self._lock:
            self._ft.push(stamp_s, wrench, usable)

    def tare(self, samples: int | None = None) -> None:
        """Zero the F/T features on the mean of the next ``samples`` usable samples."""
        with self._lock:
            self._ft.tare(samples)

    @property
    def taring(self) -> bool:
        """An F/T tare is collecting samples."""
        with self._lock:
            return self._ft.taring

    def set_offset(self, offset: Sequence[float]) -> None:
        """Subtract this F/T offset (Fx..Mz) from now on, e.g. a tare taken earlier."""
        with self._lock:
            self._ft.set_offset(offset)

    @property
    def ft(self) -> FtFeatures:
        """The F/T feature path (offset, counters); change it through the stream's methods."""
        return self._ft

    # Vision in

    def push_vision(
        self,
        capture_time_s: float,
        values: Mapping[str, float],
        valid: bool = True,
        reason: str = "",
    ) -> None:
        """Append one sample to every vision feature: its value in ``values`` (missing or
        NaN: an invalid sample), valid if ``valid``. A sample captured before the newest is
        refused and counted (``vision_out_of_order``).

        :raises ~dlod.errors.UnknownFeatureError: a key is not a vision feature's name.
        """
        for name in values:
            if name not in VISION_NAMES:
                raise UnknownFeatureError(name, VISION_NAMES)
        with self._lock:
            for ring in self._vision_rings:
                value = float(values.get(ring.name, math.nan))
                why = ""
                if not valid:
                    why = reason or "invalid"
                elif not abs(value) <= MAX_SAMPLE_MAGNITUDE:  # also for NaN
                    why = NO_VALUE
                if not ring.append(capture_time_s, value, not why, why):
                    self.vision_out_of_order += 1
                    return

    def push_vision_features(
        self,
        capture_time_s: float,
        features: VisionFeaturesLike,
        fields: Mapping[str, tuple[str, int | None]] = VISION_FIELDS,
    ) -> None:
        """Append a vision features object (:func:`vision_values`); its ``reason``, if it has
        one, says why an invalid one is invalid."""
        reason = str(getattr(features, "reason", None) or "invalid vision features")
        values = vision_values(features, fields)
        self.push_vision(capture_time_s, values, bool(features.valid), reason)

    # The control tick

    def tick(self, now_s: float) -> list[FeatureEvent]:
        """Take the F/T features at ``now_s`` and step every detector over its feature's new
        samples; the events they report, in order."""
        with self._lock:
            taken = self._ft.take(now_s)
            if taken is not None:
                for ring, value in zip(self._ft_rings, taken.values, strict=True):
                    ring.append(taken.t_s, value, taken.valid, taken.reason)
            events: list[FeatureEvent] = []
            for attachment in self._attachments:
                self._step(attachment, events)
            return events

    # Reading

    def latest(self, name: str) -> FeatureSample | None:
        """The newest sample of ``name`` (None before the first); F/T features are as of the
        last :meth:`tick`.

        :raises ~dlod.errors.UnknownFeatureError: no feature has that name.
        """
        ring = self._ring(name)
        with self._lock:
            return ring.latest()

    def series(self, name: str, since_s: float = -math.inf) -> FeatureSeries:
        """The samples of ``name`` stamped at or after ``since_s`` that are still kept.

        :raises ~dlod.errors.UnknownFeatureError: no feature has that name.
        """
        ring = self._ring(name)
        with self._lock:
            return ring.since(since_s)

    # Detectors

    def attach(self, name: str, detector: Detector) -> None:
        """Step ``detector`` (reset here) with every sample of ``name`` from the next one on.

        :raises ~dlod.errors.UnknownFeatureError: no feature has that name.
        :raises ValueError: the detector is attached already.
        """
        ring = self._ring(name)
        with self._lock:
            if any(a.detector is detector for a in self._attachments):
                raise ValueError(f"{detector!r} is attached already")
            detector.reset()
            self._attachments.append(_Attachment(detector, ring))

    def detach(self, detector: Detector) -> None:
        """Stop stepping ``detector`` (nothing if it is not attached)."""
        with self._lock:
            self._attachments = [a for a in self._attachments if a.detector is not detector]

    def detectors(self, name: str) -> tuple[Detector, ...]:
        """The detectors attached to ``name``, in the order they were attached."""
        ring = self._ring(name)
        with self._lock:
            return tuple(a.detector for a in self._attachments if a.ring is ring)

    def reset_detectors(self, name: str | None = None) -> None:
        """Reset the detectors of ``name`` (all if None): they see samples from the next on,
        e.g. once a guarded move is under way (the paper: not while the gripper starts)."""
        ring = self._ring(name) if name is not None else None
        with self._lock:
            for attachment in self._attachments:
                if ring is None or attachment.ring is ring:
                    attachment.detector.reset()
                    attachment.start_seq = attachment.next_seq = attachment.ring.count

    def _ring(self, name: str) -> FeatureRing:
        try:
            return self._rings[name]
        except KeyError:
            raise UnknownFeatureError(name, self._rings) from None

    def _step(self, attachment: _Attachment, events: list[FeatureEvent]) -> None:
        """Feed the detector its feature's samples since the last tick; invalid ones reset it."""
        ring, detector = attachment.ring, attachment.detector
        if attachment.next_seq < ring.oldest_seq:  # more new samples than the history holds
            detector.reset()
            attachment.start_seq = ring.oldest_seq
        for seq, sample in ring.from_seq(attachment.next_seq):
            if not sample.valid:
                if attachment.start_seq != seq:  # it has seen samples: start again
                    detector.reset()
                attachment.start_seq = seq + 1
            elif (event := detector.update(sample.value)) is not None:
                change = ring.at(attachment.start_seq + event.change_index)
                change_t_s = change.t_s if change is not None else math.nan
                events.append(FeatureEvent(ring.name, sample.t_s, change_t_s, event))
        attachment.next_seq = ring.count
