"""The sensori-motor primitives (paper Figure 6): from an initial state A to a final state E.

Each is a :class:`~dlod.control.loop.Skill` the control loop runs one tick at a time:

- :class:`GuardedMove` (``establish_contact``, ``move_until``, ``retreat``, ``move_keeping``): a
  linear move, or a tilt about a pivot, whose detectors run only while it cruises and after
  ``start_after_mm`` (``_deg``) (paper 5.2); each tick's events go to state recognition, and
  the move stops with a ramp at the recognised transition to E. A transition to anything else,
  or evidence that fits nothing, stops it too (failed); so does reaching its end without E. A
  retreat always moves its whole distance; a move_keeping moves its whole distance unless any
  transition is seen.
- :class:`Turn` (``rotate``): a turn about the base Z axis, no detection.
- :class:`WaitStable` (``wait_stable``): no motion; done when every listed feature stayed within
  its band for ``settle_s``.

Every primitive returns an :class:`~dlod.control.loop.Outcome` whose ``details`` hold the
evidence: the events, the recognition, the features at the transition, the travel after the
transition until standstill (the overshoot) and the time.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from dlod.contact import ContactState
from dlod.control.loop import Outcome, TickContext
from dlod.control.safety import SafetyMonitor
from dlod.control.trajectory import ZERO, LinearMove, Offset, Phase, Profile, TiltMove, YawMove
from dlod.features.stream import FeatureEvent
from dlod.skills.recognition import Recognition, RecognitionStatus, Recognizer

RAMP_BLANK_MARGIN_S = 0.25
"""Changes this close to the gripper's acceleration or braking are not transitions (the blanking
the F/T table was derived with, ``bench/derive_ft_table.py``)."""


class MoveEnd(enum.Enum):
    """What ends a guarded move."""

    TRANSITION = "transition"  # the transition to a target; failed if the travel runs out
    DISTANCE = "distance"  # its whole distance; what it sees is reported (a retreat)
    KEEP = "keep"  # its whole distance; any transition stops it, failed (move_keeping)


@dataclass(frozen=True)
class Transition:
    """What a step is about: one contact going from ``source`` to one of ``targets``."""

    source: ContactState
    targets: frozenset[ContactState]

    def __str__(self) -> str:
        if not self.targets:
            return f"{self.source} kept"  # a move_keeping: no transition is wanted
        return f"{self.source} -> {' | '.join(sorted(str(t) for t in self.targets))}"


@dataclass
class Evidence:
    """What a guarded move saw (plain values, for the report and the recording)."""

    events: list[FeatureEvent] = field(default_factory=list)
    recognition: Recognition | None = None
    detected_s: float | None = None  # when the transition was recognised
    change_s: float | None = None  # when it happened, by the detectors
    travel_at_change: float | None = None  # in the move's unit
    features: dict[str, float] = field(default_factory=dict)  # at the recognition


class GuardedMove:
    """A linear move or a tilt that ends at its transition (see the module docstring); its
    travel, overshoot and ``start_after`` are in the move's ``unit`` (mm, or deg for a tilt).

    :param ends: what ends the move (:class:`MoveEnd`): its transition (the default), its
        distance (a retreat, reporting what it sees), or its distance unless the state changes
        (a move_keeping, whose transition has no targets).
    """

    def __init__(
        self,
        name: str,
        move: LinearMove | TiltMove,
        transition: Transition,
        recognizer: Recognizer | None,
        safety: SafetyMonitor,
        *,
        features: Sequence[str] = (),
        start_after: float = 0.0,
        timeout_s: float | None = None,
        ends: MoveEnd = MoveEnd.TRANSITION,
        start_offset: Offset = ZERO,
    ) -> None:
        self.name = name
        self.move = move
        self.transition = transition
        self.recognizer = recognizer
        self.safety = safety
        self.features = tuple(features)
        self.start_after = start_after
        self.timeout_s = timeout_s
        self.ends = ends
        self.start_offset = start_offset
        self.evidence = Evidence()
        self._armed = False
        self._stopping: Outcome | None = None
        self._started_s = 0.0
        self._travel: list[tuple[float, float]] = []  # (t_s, travel_mm) per tick

    def begin(self, context: TickContext) -> None:
        self.safety.check_move(self.move, self.start_offset)
        self._started_s = context.now_s
        profile = context.sampler.start(self.move)
        if self.recognizer is not None:
            self.recognizer.reset()
            self._blank_ramps(self.recognizer, profile, context)

    def step(self, context: TickContext) -> Outcome | None:
        sampler = context.sampler
        self._travel.append((context.now_s, sampler.travel))
        if self._stopping is not None:
            if sampler.phase is not Phase.DONE:
                return None
            return self._done(self._stopping.ok, self._stopping.reason, context)
        events = self._gated(context)
        if self.recognizer is not None:
            found = self.recognizer.on_events(
                self.transition.source, events, context.now_s, self.transition.targets
            )
            outcome = self._judge(found, context)
            if outcome is not None:
                return self._stop(outcome, context)
        if sampler.phase is Phase.DONE:
            unit = self.move.unit
            if self.ends is MoveEnd.TRANSITION:
                return self._done(
                    False, f"no transition within {self.move.length:g} {unit}", context
                )
            kept = f" keeping {self.transition.source}" if self.ends is MoveEnd.KEEP else ""
            went = "tilted" if isinstance(self.move, TiltMove) else "moved"
            return self._done(True, f"{went} {sampler.travel:.2f} {unit}{kept}", context)
        if self.timeout_s is not None and context.now_s - self._started_s > self.timeout_s:
            return self._stop(Outcome(False, f"timeout after {self.timeout_s:g} s"), context)
        return None

    def _gated(self, context: TickContext) -> list[FeatureEvent]:
        """This tick's events while detection is on; detectors restart when it comes on."""
        sampler = context.sampler
        on = sampler.phase is Phase.CRUISING and sampler.travel >= self.start_after
        if on and not self._armed:
            self._armed = True
            for feature in self.features:
                context.stream.reset_detectors(feature)
            return []
        if not self._armed:
            return []
        self.evidence.events.extend(context.events)
        return context.events

    def _judge(self, found: Recognition, context: TickContext) -> Outcome | None:
        if found.status in (RecognitionStatus.IDLE, RecognitionStatus.PENDING):
            return None
        if found.status is RecognitionStatus.UNCONFIRMED:
            return None  # one sensor only, with "both": not a transition
        self.evidence.recognition = found
        self.evidence.detected_s = context.now_s
        self.evidence.change_s = found.change_t_s
        self.evidence.travel_at_change = self._travel_at(found.change_t_s)
        self.evidence.features = self._features(context)
        if self.ends is MoveEnd.DISTANCE:
            return None  # a retreat reports what it sees and goes its whole way
        if found.state is not None and found.state in self.transition.targets:
            return Outcome(True, f"recognised {self.transition.source} -> {found.state}")
        lost = f"{self.transition.source} not kept: " if self.ends is MoveEnd.KEEP else ""
        return Outcome(False, f"{lost}{found.status.value}: {found}")

    def _stop(self, outcome: Outcome, context: TickContext) -> Outcome | None:
        """Ramp down; the outcome is returned at standstill (with the overshoot)."""
        self._stopping = outcome
        config = self.safety.config
        tilts = isinstance(self.move, TiltMove)
        decel = config.stop_decel_deg_s2 if tilts else config.stop_decel_mm_s2
        context.sampler.stop(decel)
        if self.recognizer is not None:
            ramp_s = context.sampler.speed / decel
            self.recognizer.blank(context.now_s, context.now_s + ramp_s + RAMP_BLANK_MARGIN_S)
        if context.sampler.phase is not Phase.DONE:
            return None
        return self._done(outcome.ok, outcome.reason, context)

    def _done(self, ok: bool, reason: str, context: TickContext) -> Outcome:
        travel = context.sampler.travel
        at_change = self.evidence.travel_at_change
        details: dict[str, object] = {
            "travel": travel,
            "unit": self.move.unit,
            "duration_s": context.now_s - self._started_s,
            "evidence": self.evidence,
            "overshoot": None if at_change is None else travel - at_change,
        }
        return Outcome(ok, reason, details=details)

    def _travel_at(self, t_s: float | None) -> float | None:
        if t_s is None or not self._travel:
            return None
        before = [travel for time, travel in self._travel if time <= t_s]
        return before[-1] if before else self._travel[0][1]

    def _features(self, context: TickContext) -> dict[str, float]:
        values = {}
        for feature in self.features:
            sample = context.stream.latest(feature)
            if sample is not None and math.isfinite(sample.value):
                values[feature] = sample.value
        return values

    @staticmethod
    def _blank_ramps(recognizer: Recognizer, profile: Profile, context: TickContext) -> None:
        """Tell recognition when the gripper accelerates and brakes (on the loop's clock)."""
        offset = context.now_s - context.sampler.now_s
        for segment in profile.segments:
            if segment.phase is not Phase.CRUISING:
                start = segment.t0_s + offset - RAMP_BLANK_MARGIN_S
                recognizer.blank(start, segment.t1_s + offset + RAMP_BLANK_MARGIN_S)


class Turn:
    """A turn about the base Z axis; no detection."""

    def __init__(
        self, name: str, move: YawMove, safety: SafetyMonitor, timeout_s: float | None = None
    ) -> None:
        self.name = name
        self.move = move
        self.safety = safety
        self.timeout_s = timeout_s
        self._started_s = 0.0
        self._timed_out = False

    def begin(self, context: TickContext) -> None:
        self.safety.check_move(self.move)
        self._started_s = context.now_s
        context.sampler.start(self.move)

    def step(self, context: TickContext) -> Outcome | None:
        elapsed = context.now_s - self._started_s
        if context.sampler.phase is Phase.DONE:
            details = {"turned_deg": context.sampler.offset[3], "duration_s": elapsed}
            if self._timed_out:
                return Outcome(False, f"timeout after {self.timeout_s:g} s", details=details)
            return Outcome(True, f"turned {self.move.angle_deg:g} deg", details=details)
        if self.timeout_s is not None and elapsed > self.timeout_s and not self._timed_out:
            self._timed_out = True
            context.sampler.stop(self.safety.config.stop_decel_deg_s2)
        return None


class WaitStable:
    """No motion: done when each feature's peak-to-peak over ``settle_s`` is within its band."""

    def __init__(
        self, name: str, bands: dict[str, float], settle_s: float, timeout_s: float
    ) -> None:
        self.name = name
        self.bands = bands
        self.settle_s = settle_s
        self.timeout_s = timeout_s
        self._started_s = 0.0

    def begin(self, context: TickContext) -> None:
        self._started_s = context.now_s

    def step(self, context: TickContext) -> Outcome | None:
        elapsed = context.now_s - self._started_s
        if elapsed >= self.settle_s and all(
            self._settled(context, feature, band) for feature, band in self.bands.items()
        ):
            return Outcome(True, f"stable after {elapsed:.2f} s", details={"duration_s": elapsed})
        if elapsed > self.timeout_s:
            return Outcome(False, f"not stable within {self.timeout_s:g} s")
        return None

    def _settled(self, context: TickContext, feature: str, band: float) -> bool:
        series = context.stream.series(feature, since_s=context.now_s - self.settle_s)
        values = series.value[series.valid]
        return len(values) > 0 and bool(values.max() - values.min() <= band)
