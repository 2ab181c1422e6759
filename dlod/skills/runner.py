"""Running a task file: its steps as primitives on the control loop, one after the other.

::

    runner = TaskRunner(loop, material="hose", truth=cell.truth_state)
    report = await runner.run(task)  # stops at the first failed step (the robot at rest)
    print(report.table())

For each step the runner works out the transition it is about (:func:`step_transition`: which
contact goes from which state to which, reasoned per contact as ``dlod check`` does), attaches
the step's detectors to its features, builds the recogniser from the sensors those features
come from, and runs the primitive. The task starts in ``initial_state``; when that is N the
F/T features are tared first (the paper's "zero in state N": gravity is then out of |F| and
|M|, and stays out, since the gripper only translates and turns about the vertical).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from dlod.contact import (
    ContactExpression,
    ContactPattern,
    ContactState,
    parse_contact_expression,
)
from dlod.contact.contacts import NoContact
from dlod.contact.ft_table import FT_TABLE, SECOND_CONTACT_TABLE
from dlod.control.loop import ControlLoop, Outcome
from dlod.control.trajectory import Offset, YawMove
from dlod.errors import ContactExpressionError, SafetyLimitError
from dlod.features.stream import FeatureStream
from dlod.skills.check import alternatives, covers, one_transition
from dlod.skills.primitives import Evidence, GuardedMove, MoveEnd, Transition, Turn, WaitStable
from dlod.skills.recognition import (
    FT_DETECTION,
    RecognitionConfig,
    Recognizer,
    Sensor,
    ft_sensor,
    step_detectors,
    vision_sensor,
)
from dlod.skills.task import (
    AnyStep,
    Detect,
    MoveKeeping,
    MoveUntil,
    Retreat,
    Rotate,
    TaskFile,
    step_label,
)
from dlod.skills.task import WaitStable as WaitStableStep

TARE_TICKS = 120
"""Ticks the runner waits for the stream's tare (its 100 samples) before the first move."""
FRAME_PERIOD_S = 0.04
"""The camera's frame period (25 Hz): vision detectors step once a frame."""
VISION_LATENCY_S = 1.5
"""The vision detectors' longest change-to-event time when the step gives no slope parameters
(an oscillation detector's, at most): the recogniser waits this long for a vision group."""

TruthLookup = Callable[[float], str]
"""``truth(t_s)``: the ground-truth contacts at a time, when simulated."""
ProgressListener = Callable[["StepResult"], None]
StepStarted = Callable[[int, AnyStep, FeatureStream], None]
"""``started(index, step, stream)``: a step begins, its detectors attached (for the recording)."""


@dataclass
class StepResult:
    """One step's report: expected against recognised (and, simulated, the truth)."""

    index: int
    label: str
    skill: str
    transition: str  # "N -> E/E", "V/F kept" (move_keeping), "" for a turn or a wait
    expected: str  # E as written
    ok: bool
    reason: str
    recognised: str | None = None  # the recognised state after the step
    truth: str | None = None  # the simulation's contacts at the end
    truth_at_change: str | None = None  # and where the detectors put the change
    overshoot: float | None = None  # travel after the transition until standstill (unit)
    travel: float | None = None
    unit: str = "mm"  # of travel and overshoot: deg for a tilt
    stops_at_transition: bool = True  # False for a retreat, which goes its whole way
    duration_s: float = 0.0
    events: list[str] = field(default_factory=list)

    @property
    def wrong(self) -> bool:
        """Simulated: the recognised state is not the truth's (``E/block.F5`` is E/F)."""
        if self.recognised is None or self.truth is None:
            return False
        truth = truth_state(self.truth)
        return truth is not None and truth != self.recognised

    def line(self) -> str:
        """One line for a terminal or a log."""
        mark = "ok  " if self.ok else "FAIL"
        parts = [f"{mark} {self.index + 1} {self.skill:17s} {self.label}"]
        if self.transition:
            parts.append(f"{self.transition}: {self.recognised or '-'}")
        if self.truth is not None:
            parts.append(
                f"truth {self.truth}" + (f" (not {self.recognised})" if self.wrong else "")
            )
        if self.overshoot is not None:
            what = "overshoot" if self.stops_at_transition else "went on after it"
            parts.append(f"{what} {self.overshoot:.2f} {self.unit}")
        parts.append(f"{self.duration_s:.1f} s")
        if not self.ok:
            parts.append(self.reason)
        return " | ".join(parts)


@dataclass
class TaskReport:
    """All steps run (the task stops at the first that fails)."""

    steps: list[StepResult]
    total_steps: int

    @property
    def ok(self) -> bool:
        """Every step ran and succeeded."""
        return len(self.steps) == self.total_steps and all(s.ok for s in self.steps)

    def table(self) -> str:
        """The final report, a line per step."""
        lines = ["report:", *(s.line() for s in self.steps)]
        if len(self.steps) < self.total_steps:
            lines.append(f"not run: steps {len(self.steps) + 1}..{self.total_steps}")
        lines.append("task " + ("succeeded" if self.ok else "FAILED"))
        return "\n".join(lines)


def step_transition(start: ContactExpression, end: ContactExpression) -> Transition | None:
    """The one contact a step changes, from A to E; None when none changes (a turn, a wait).

    A new contact in E comes from N, or from a contact of A that E no longer names when one
    transition takes it there (E/E1 -> E/F1 is E/E -> E/F); a step to N takes A's contact to N.
    With several alternatives (``E/E2 | E/E3``) the targets are all their new contacts' states.
    """
    a = alternatives(start)[0]
    sources: set[ContactState] = set()
    targets: set[ContactState] = set()
    for e in alternatives(end):
        new = [q for q in e if not any(covers(q, p) for p in a)]
        gone = [p for p in a if not any(covers(q, p) for q in e)]
        if not e and a:
            sources.update(_state(p) for p in a)
            targets.add(ContactState.N)
        for q in new:
            target = _state(q)
            moved = [_state(p) for p in gone if one_transition(_state(p), target)]
            sources.add(moved[0] if moved else ContactState.N)
            targets.add(target)
    if not targets:
        return None
    return Transition(min(sources, key=str), frozenset(targets))


def truth_state(contacts: str) -> str | None:
    """The state of a single contact or N (``E/block.F5``: ``E/F``); None for several."""
    try:
        expression = parse_contact_expression(contacts)
    except ContactExpressionError:
        return None
    if isinstance(expression, NoContact):
        return str(ContactState.N)
    return str(_state(expression)) if isinstance(expression, ContactPattern) else None


def kept_transition(start: ContactExpression) -> Transition:
    """A move_keeping's transition: from A's contact (N if none; the first by name if several)
    to nothing, so that any recognised transition ends the move."""
    contacts = alternatives(start)[0]
    source = min((_state(p) for p in contacts), key=str, default=ContactState.N)
    return Transition(source, frozenset())


def _ends(step: AnyStep) -> MoveEnd:
    if isinstance(step, Retreat):
        return MoveEnd.DISTANCE
    return MoveEnd.KEEP if isinstance(step, MoveKeeping) else MoveEnd.TRANSITION


def _state(pattern: ContactPattern) -> ContactState:
    return ContactState.of(pattern.dlo, pattern.obstacle)


class TaskRunner:
    """Runs a task's steps on a control loop (see the module docstring).

    :param material: the workpiece's (``hose``, ``wire``, ...), for the derived F/T detection.
    :param truth: ground truth by time, when the cell is simulated (for the report).
    :param on_step: called with each step's result as it ends (live progress).
    """

    def __init__(
        self,
        loop: ControlLoop,
        *,
        material: str,
        truth: TruthLookup | None = None,
        on_step: ProgressListener | None = None,
        on_start: StepStarted | None = None,
    ) -> None:
        self.loop = loop
        self.on_start = on_start
        self.material = material
        self.truth = truth
        self.on_step = on_step
        self._start = loop.cell.sampler.offset

    @property
    def stream(self) -> FeatureStream:
        """The loop's feature stream."""
        return self.loop.stream

    async def run(self, task: TaskFile) -> TaskReport:
        """Every step in order, until one fails; the robot is at rest at the end."""
        results: list[StepResult] = []
        self._start = self.loop.cell.sampler.offset  # the workspace box is about this pose
        state: ContactExpression = task.initial_state
        if isinstance(state, NoContact):
            await self._tare()
        for index, step in enumerate(task.steps):
            result = await self._run_step(index, step, state)
            results.append(result)
            if self.on_step is not None:
                self.on_step(result)
            if not result.ok:
                break
            expect = step.expect
            state = expect if expect is not None else state
        return TaskReport(results, len(task.steps))

    async def _run_step(self, index: int, step: AnyStep, state: ContactExpression) -> StepResult:
        label = step_label(index, step)
        end = step.expect if step.expect is not None else state
        keeps = isinstance(step, MoveKeeping)
        transition = kept_transition(state) if keeps else step_transition(state, end)
        skill = self._skill(label, step, transition)
        if self.on_start is not None:
            self.on_start(index, step, self.stream)
        try:
            outcome = await self.loop.run(skill)
        except SafetyLimitError as refused:  # the move would break a limit: it never started
            outcome = Outcome(False, f"refused: {refused}")
        return self._result(index, label, step, transition, outcome)

    def _skill(
        self, label: str, step: AnyStep, transition: Transition | None
    ) -> GuardedMove | Turn | WaitStable:
        safety = self.loop.safety
        if isinstance(step, Rotate):
            turn = YawMove(
                angle_deg=step.angle_deg,
                speed_deg_s=step.speed_deg_s,
                accel_deg_s2=step.accel_deg_s2,
            )
            return Turn(label, turn, safety, step.timeout_s)
        if isinstance(step, WaitStableStep):
            return WaitStable(label, dict(step.max_peak_to_peak), step.settle_s, step.timeout_s)
        detect = step.detect
        recognizer = None
        features: Sequence[str] = ()
        for stream_name in self.stream.names:
            for detector in self.stream.detectors(stream_name):
                self.stream.detach(detector)
        if detect is not None and transition is not None:
            features = tuple(detect.features)
            for feature, detectors in step_detectors(detect, self.material).items():
                for detector in detectors:
                    self.stream.attach(feature, detector)
            config = RecognitionConfig(combine=detect.combine, pair_window_s=detect.window_s)
            second = isinstance(step, MoveUntil) and transition.source is ContactState.N
            sensors = self._sensors(features, second_contact=second, detect=detect)
            recognizer = Recognizer(sensors, config=config)
        return GuardedMove(
            label,
            step.motion(),
            transition or Transition(ContactState.N, frozenset()),
            recognizer,
            safety,
            features=features,
            start_after=_start_after(detect, step.unit),
            timeout_s=step.timeout_s,
            ends=_ends(step),
            start_offset=self._offset(),
        )

    def _offset(self) -> Offset:
        """Where the TCP is from the task's start (mm, deg)."""
        now, start = self.loop.cell.sampler.offset, self._start
        x, y, z, a, b, c = (n - s for n, s in zip(now, start, strict=True))
        return (x, y, z, a, b, c)

    def _sensors(
        self, features: Sequence[str], *, second_contact: bool = False, detect: Detect | None = None
    ) -> list[Sensor]:
        """The sensors the features come from; with ``second_contact`` (a new contact while
        one is kept) the F/T sensor reads the second-contact table. The vision sensor's latency
        is its slope detectors' k + eps_search + 1 frames (see FRAME_PERIOD_S)."""
        sensors = []
        if any(f.startswith("ft.") for f in features):
            detection = FT_DETECTION.get(self.material, FT_DETECTION["hose"])
            table = SECOND_CONTACT_TABLE if second_contact else FT_TABLE
            sensors.append(ft_sensor(detection, table))
        if any(f.startswith("vision.") for f in features):
            slope = detect.slope if detect is not None else None
            latency = VISION_LATENCY_S
            if slope is not None and detect is not None and detect.oscillation is None:
                latency = (slope.k + slope.eps_search + 1) * FRAME_PERIOD_S
            sensors.append(vision_sensor(latency))
        return sensors

    def _result(
        self,
        index: int,
        label: str,
        step: AnyStep,
        transition: Transition | None,
        outcome: Outcome,
    ) -> StepResult:
        details = outcome.details
        evidence = details.get("evidence")
        result = StepResult(
            index=index,
            label=label,
            skill=step.skill,
            transition=str(transition) if transition is not None else "",
            expected=str(step.expect) if step.expect is not None else "",
            ok=outcome.ok,
            reason=outcome.reason,
            duration_s=_float(details.get("duration_s")) or 0.0,
            travel=_float(details.get("travel")),
            overshoot=_float(details.get("overshoot")),
            unit=str(details.get("unit", "mm")),
            stops_at_transition=not isinstance(step, Retreat),
        )
        if isinstance(evidence, Evidence):
            found = evidence.recognition
            if found is not None and found.state is not None:
                result.recognised = str(found.state)
            result.events = [
                f"{e.feature} {e.event.kind}{e.event.signature} at {e.change_t_s:.2f} s"
                for e in evidence.events
            ]
            if self.truth is not None and evidence.change_s is not None:
                result.truth_at_change = self.truth(evidence.change_s)
        if self.truth is not None:
            result.truth = self.truth(self.loop.clock.now_s())
        return result

    async def _tare(self) -> None:
        """Tare the F/T features in N and wait for it (a few ticks of 100 samples)."""
        self.stream.tare()
        for _ in range(TARE_TICKS):
            if not self.stream.taring:
                return
            await self.loop.idle_tick()


def _start_after(detect: Detect | None, unit: str) -> float:
    """Where detection starts along the move, in its unit."""
    if detect is None:
        return 0.0
    return detect.start_after_deg if unit == "deg" else detect.start_after_mm


def _float(value: object) -> float | None:
    if isinstance(value, int | float) and math.isfinite(value):
        return float(value)
    return None
