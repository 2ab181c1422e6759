"""The static check of a task: its sequence against the transition graph, its names against
its obstacles, its motions against the task's and the cell's limits. Nothing moves.

A is the state a step starts in (the previous step's final state, or ``initial_state``), E its
``expect``. A contact-set expression is read as alternatives (disjunctive normal form): ``E/E1 &
(E/E2 | E/E3)`` is {E/E1, E/E2} or {E/E1, E/E3}. An alternative is a lower bound on the contacts
(``E/F1`` holds whatever else touches), except N, which is "no contact at all".

**One transition per step, reasoned per contact** (paper 2.2 and footnote 2). The graph
describes one contact between the DLO and a convex obstacle; a double contact is outside it,
and the second contact serves only as the trigger for the next motion, its further behaviour
not being relevant. So for each alternative a of A, some alternative e of E must be reachable:

- a contact in both a and e is kept: a self loop, which only a stable state has;
- a contact of a that e does not name is left to itself (a trigger that has served), unless e
  is N: then every contact of a must reach N in one transition;
- a contact new in e must be one transition from N, or from a contact of a that e no longer
  names (the same DLO contact moving on: E/E1 -> E/F1 is E/E -> E/F);
- one transition is a direct edge of the graph into a stable state, or a path through one
  unstable state into a stable state (the paths of Table 2, V/F -> V/E -> N);
- a step establishes at most one new contact: a guarded move ends at its first detected
  transition. Every state a step ends in, ``keep`` and ``initial_state`` are stable ones (V/E
  and E/V leave by themselves; V/V is outside the graph).

Per skill: ``establish_contact`` adds exactly one contact (usually from N; the paper's groove
task also establishes E/F1 from E/E1); ``move_until`` ends in something A does not already
imply, and its ``keep`` holds in A and in E; ``rotate`` may change one contact or none (no
``expect``: E = A); ``retreat`` establishes none; ``move_keeping`` has no ``expect`` (E = A, a
self loop, so every contact of A must be stable); ``wait_stable`` moves nothing, so A implies E.

**Names.** A named primitive (``E/E1``, ``E/groove.E1``) must be declared by an obstacle, with
its kind; a name declared by several obstacles is ambiguous unless the body is given.

**Limits.** Speeds and travels at most the task's ``limits``, which are at most the cell's.
The cell's come from its ``[robot]`` section (:class:`CellLimits`): the RSI endpoint clamps
each of X, Y, Z per cycle (``max_step_mm`` per ``cycle_ms``, a speed per axis) and in total from
the start pose (``max_total_mm``), and A, B, C likewise in degrees; a move's component along
each axis is checked. The sum of the worst-case travels over the task (every guarded move to
its ``max_travel_mm``) beyond ``max_total_mm`` is a warning. Features need their device's
section in the cell file. Detection that can never start or never report is a warning.
"""

from __future__ import annotations

import enum
import os
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

from dlod.config import SECTIONS, read_toml, validate
from dlod.contact import (
    PAPER_GRAPH,
    AllOf,
    AnyOf,
    ContactExpression,
    ContactPattern,
    ContactState,
    NoContact,
    TransitionGraph,
)
from dlod.control.safety import ControlConfig
from dlod.errors import TaskFileError
from dlod.features.names import FEATURES
from dlod.skills.recognition import FT_DETECTION, step_detectors
from dlod.skills.task import (
    AnyStep,
    Detect,
    EstablishContact,
    MoveKeeping,
    MoveUntil,
    Retreat,
    Rotate,
    TaskFile,
    Tilt,
    WaitStable,
    step_label,
)
from dlod.skills.task_file import LoadedTask, Pointer, load_task

CONTROL_PERIOD_S = 0.01
"""The control loop's tick, at which detectors take samples (design.md: 100 Hz, the paper's
Δt = 10 ms)."""
PRESET_UNIT = "N·m"
"""The unit of the Figure 12 presets (|M|, ``ft.M_abs``)."""
MAX_ALTERNATIVES = 64
"""An expression with more alternatives than this is not a contact state a task waits for."""
_AXES = "xyz"

Alternative = frozenset[ContactPattern]
"""The contacts one alternative of an expression requires; empty: N, no contact at all."""


class Severity(enum.Enum):
    """How bad a finding is."""

    ERROR = "error"  # the task must not run
    WARNING = "warning"  # it may run, but probably not as meant


@dataclass(frozen=True)
class Finding:
    """One problem, at the value (or key) it is about."""

    severity: Severity
    pointer: Pointer
    message: str

    def __str__(self) -> str:
        return f"{self.severity.value}: {self.message}"


@dataclass(frozen=True)
class CellLimits:
    """What the cell file allows: from its ``[robot]`` section, and which devices it has.

    Per-axis values, None where unknown (axis-specific corrections have no Cartesian limits).
    """

    source: str
    """Where they come from: ``examples/cell.toml [robot]``."""
    max_speed_mm_s: float | None = None
    """mm/s per axis X, Y, Z: ``max_step_mm`` per ``cycle_ms``."""
    max_total_mm: float | None = None
    """mm per axis from the start pose: ``max_total_mm``."""
    max_speed_deg_s: float | None = None
    """deg/s per axis A, B, C: ``max_step_deg`` per ``cycle_ms``."""
    max_total_deg: float | None = None
    """deg per axis from the start pose: ``max_total_deg``."""
    devices: frozenset[str] = frozenset(SECTIONS)
    """The sections of the cell file: ``robot``, ``ft``, ``camera``, ``control``."""
    control: ControlConfig | None = None
    """The ``[control]`` section's safety limits: speed, travel per move, force, moment."""


def load_cell(path: Path | str) -> CellLimits:
    """The limits of the cell file at ``path`` (its ``[robot]`` section must be there).

    :raises ~dlod.errors.ConfigError: for an unreadable file or an invalid section.
    """
    from dlod.drivers.kuka_rsi.config import RsiConfig  # pydantic only, no device library

    document = read_toml(path)
    source = f"{os.path.normpath(path)} [robot]"
    devices = frozenset(document) & frozenset(SECTIONS)
    control = (
        validate(path, "control", document["control"], ControlConfig)
        if "control" in document
        else None
    )
    if "robot" not in document:
        where = f"{os.path.normpath(path)} (no [robot] section)"
        return CellLimits(source=where, devices=devices, control=control)
    robot = validate(path, "robot", document["robot"], RsiConfig)
    cycle_s = robot.cycle_ms / 1000
    if robot.correction == "axes":
        return CellLimits(source=source, devices=devices, control=control)
    return CellLimits(
        source=source,
        max_speed_mm_s=robot.max_step_mm / cycle_s,
        max_total_mm=robot.max_total_mm,
        max_speed_deg_s=robot.max_step_deg / cycle_s,
        max_total_deg=robot.max_total_deg,
        devices=devices,
        control=control,
    )


@dataclass
class CheckReport:
    """A task file that validates, the findings of its check and the cell it was checked for."""

    task: LoadedTask
    cell: CellLimits | None
    findings: list[Finding] = field(default_factory=list)

    @property
    def errors(self) -> list[Finding]:
        """The findings that stop the task from running."""
        return [f for f in self.findings if f.severity is Severity.ERROR]

    @property
    def warnings(self) -> list[Finding]:
        """The findings that do not."""
        return [f for f in self.findings if f.severity is Severity.WARNING]

    def located(self, findings: Iterable[Finding] | None = None) -> list[tuple[int, int, Finding]]:
        """``(line, column, finding)`` of each finding (all by default), in file order."""
        chosen = self.findings if findings is None else findings
        rows = []
        for finding in chosen:
            at = self.task.position(finding.pointer)
            rows.append((at.line, at.column, finding))
        return sorted(rows, key=lambda row: (row[0], row[1]))

    def raise_for_errors(self) -> None:
        """Raise unless the task may run (warnings do not stop it).

        :raises TaskFileError: with every error, located.
        """
        if self.errors:
            located = self.located(self.errors)
            raise TaskFileError(self.task.path, [(ln, col, f.message) for ln, col, f in located])


def check_file(path: Path | str, config: Path | str | None = None) -> CheckReport:
    """Load, validate and check a task file, against ``config`` or the cell file it names.

    :raises TaskFileError: if the file does not validate, or the cell file it names is missing.
    :raises ~dlod.errors.ConfigError: if the cell file is invalid.
    """
    loaded = load_task(path)
    cell = _cell_for(loaded, Path(config) if config is not None else None)
    return CheckReport(loaded, cell, check_task(loaded.model, cell))


def _cell_for(loaded: LoadedTask, override: Path | None) -> CellLimits | None:
    if override is not None:
        return load_cell(override)
    named = loaded.model.cell.config
    if named is None:
        return None
    path = loaded.path.parent / named
    if not path.is_file():
        at = loaded.position(("cell", "config"))
        raise TaskFileError(loaded.path, [(at.line, at.column, f"cell/config: no file {path}")])
    return load_cell(path)


def check_task(
    task: TaskFile, cell: CellLimits | None = None, graph: TransitionGraph = PAPER_GRAPH
) -> list[Finding]:
    """Every problem of a validated task: errors (it must not run) and warnings."""
    return _Checker(task, cell, graph).run()


def alternatives(expression: ContactExpression) -> list[Alternative]:
    """The expression in disjunctive normal form; an empty list if it can never hold.

    :raises ValueError: for more than MAX_ALTERNATIVES alternatives.
    """
    if isinstance(expression, NoContact):
        return [frozenset()]
    if isinstance(expression, ContactPattern):
        return [frozenset({expression})]
    if isinstance(expression, AnyOf):
        found = [a for term in expression.terms for a in alternatives(term)]
        return _bounded(list(dict.fromkeys(found)))
    if isinstance(expression, AllOf):
        combined: list[Alternative] = [frozenset()]
        nothing: list[bool] = [False]  # whether the alternative so far requires N
        for term in expression.terms:
            pairs = [
                (a | b, none or not b)
                for a, none in zip(combined, nothing, strict=True)
                for b in alternatives(term)
            ]
            pairs = [(a, none) for a, none in pairs if not (none and a)]  # N & a contact
            combined = _bounded([a for a, _ in pairs])
            nothing = [none for _, none in pairs]
        return list(dict.fromkeys(combined))
    raise TypeError(f"not a contact expression: {expression!r}")


def one_transition(
    source: ContactState, target: ContactState, graph: TransitionGraph = PAPER_GRAPH
) -> bool:
    """Whether one primitive can take a contact from ``source`` to the stable ``target``: a
    direct edge (a self loop if equal), or a path through one unstable state."""
    if not target.is_stable:
        return False
    if graph.transition(source, target) is not None:
        return True
    return any(
        not middle.is_stable and graph.transition(middle, target) is not None
        for middle in graph.successors(source)
    )


def implies(present: Alternative, required: Alternative) -> bool:
    """Whether every contact set that satisfies ``present`` satisfies ``required``."""
    if not required:
        return not present
    return all(any(covers(q, p) for p in present) for q in required)


def format_alternative(alternative: Alternative) -> str:
    """``E/E1 & E/E3``, or ``N``."""
    return " & ".join(sorted(str(p) for p in alternative)) or "N"


def _bounded(found: list[Alternative]) -> list[Alternative]:
    if len(found) > MAX_ALTERNATIVES:
        raise ValueError(f"more than {MAX_ALTERNATIVES} alternatives")
    return found


def covers(general: ContactPattern, specific: ContactPattern) -> bool:
    """Whether every contact matching ``specific`` matches ``general``."""
    return (
        general.dlo is specific.dlo
        and general.obstacle is specific.obstacle
        and (not general.label or general.label == specific.label)
        and (not general.body or general.body == specific.body)
    )


def _state(pattern: ContactPattern) -> ContactState:
    return ContactState.of(pattern.dlo, pattern.obstacle)


def _patterns(expression: ContactExpression) -> Iterator[ContactPattern]:
    if isinstance(expression, ContactPattern):
        yield expression
    elif isinstance(expression, AllOf | AnyOf):
        for term in expression.terms:
            yield from _patterns(term)


class _Limit(NamedTuple):
    """A speed or travel to check: its value, unit and the name of its limits."""

    amount: float
    unit: str
    key: str  # max_speed_mm_s, max_travel_mm: in the task's limits and in [control]


@dataclass(frozen=True)
class _Change:
    """What happens to the contacts from an alternative a to an alternative e."""

    new: tuple[ContactPattern, ...]
    problems: tuple[str, ...]
    implied: bool  # e holds in a already


class _Checker:
    """One pass over a task, collecting findings."""

    def __init__(self, task: TaskFile, cell: CellLimits | None, graph: TransitionGraph) -> None:
        self.task = task
        self.cell = cell
        self.graph = graph
        self.findings: list[Finding] = []
        self._bodies: dict[str, set[str]] = {}  # primitive name -> bodies that declare it
        self._declared: dict[str, set[str]] = {}  # body -> its primitive names

    def run(self) -> list[Finding]:
        self._obstacles()
        self._limits()
        state = self._expression(self.task.initial_state, ("initial_state",), "initial_state")
        names: dict[str, int] = {}
        motion = _Motion()
        for index, step in enumerate(self.task.steps):
            at: Pointer = ("steps", index)
            if step.name is not None:
                if step.name in names:
                    self._error(
                        (*at, "name"),
                        f"{step_label(index, step)}: step {names[step.name]} has the same name",
                    )
                names.setdefault(step.name, index + 1)
            state = self._step(index, step, state)
            self._motion(index, step, motion)
        return self.findings

    # -- declarations --------------------------------------------------------------------------

    def _obstacles(self) -> None:
        for i, obstacle in enumerate(self.task.obstacles):
            if obstacle.name in self._declared:
                self._error(("obstacles", i, "name"), f"duplicate obstacle {obstacle.name!r}")
                continue
            own = self._declared.setdefault(obstacle.name, set())
            for j, primitive in enumerate(obstacle.primitives):
                if primitive.name in own:
                    self._error(
                        ("obstacles", i, "primitives", j, "name"),
                        f"duplicate primitive {primitive.name!r} of {obstacle.name!r}",
                    )
                own.add(primitive.name)
                self._bodies.setdefault(primitive.name, set()).add(obstacle.name)

    def _limits(self) -> None:
        limits, cell = self.task.limits, self.cell
        if limits is None or cell is None:
            return
        pairs = (
            ("max_speed_mm_s", limits.max_speed_mm_s, cell.max_speed_mm_s, "mm/s"),
            ("max_travel_mm", limits.max_travel_mm, cell.max_total_mm, "mm"),
        )
        for key, own, cells, unit in pairs:
            if own is not None and cells is not None and own > cells:
                self._error(
                    ("limits", key),
                    f"limits/{key}: {own:g} {unit} is above the cell's {cells:.4g} {unit} "
                    f"({cell.source})",
                )
        control = cell.control
        if control is None:
            return
        safety = (
            ("max_speed_mm_s", limits.max_speed_mm_s, control.max_speed_mm_s, "mm/s"),
            ("max_travel_mm", limits.max_travel_mm, control.max_travel_mm, "mm"),
            ("max_force_n", limits.max_force_n, control.max_force_n, "N"),
            ("max_moment_nm", limits.max_moment_nm, control.max_moment_nm, "N·m"),
        )
        for key, own, cells, unit in safety:
            if own is not None and own > cells:
                self._error(
                    ("limits", key),
                    f"limits/{key}: {own:g} {unit} is above the cell's [control] {key} "
                    f"{cells:g} {unit}",
                )

    # -- states and transitions ------------------------------------------------------------

    def _expression(
        self, expression: ContactExpression | None, at: Pointer, what: str
    ) -> list[Alternative] | None:
        """The expression's alternatives with its names resolved; None if it is unusable."""
        if expression is None:
            return None
        usable = True
        resolved: dict[ContactPattern, ContactPattern] = {}
        for pattern in _patterns(expression):
            target = self._resolve(pattern, at, what)
            usable &= target is not None
            resolved[pattern] = target or pattern
        try:
            found = alternatives(expression)
        except ValueError as error:
            self._error(at, f"{what}: {expression} has {error}")
            return None
        if not found:
            self._error(at, f"{what}: {expression} can never hold (N and a contact at once)")
            return None
        result = [frozenset(resolved[p] for p in a) for a in found]
        for pattern in sorted({p for a in result for p in a}, key=str):
            state = _state(pattern)
            if not state.is_stable:
                self._error(at, f"{what}: {pattern} is {_why_not_stable(state, self.graph)}")
                usable = False
        return result if usable else None

    def _resolve(self, pattern: ContactPattern, at: Pointer, what: str) -> ContactPattern | None:
        """The pattern with the body of its primitive filled in, if only one declares it."""
        if pattern.body and pattern.body not in self._declared:
            known = ", ".join(sorted(self._declared))
            self._error(
                at, f"{what}: {pattern}: the task declares no obstacle {pattern.body!r} ({known})"
            )
            return None
        if not pattern.label:
            return pattern
        name = f"{pattern.obstacle.value}{pattern.label}"
        bodies = (
            {pattern.body} & self._bodies.get(name, set())
            if pattern.body
            else self._bodies.get(name, set())
        )
        if not bodies:
            declared = sorted(
                f"{body}.{p}"
                for body, names in self._declared.items()
                if not pattern.body or body == pattern.body
                for p in names
            )
            who = "no obstacle declares"
            if pattern.body:
                who = f"obstacle {pattern.body!r} does not declare"
            self._error(at, f"{what}: {pattern}: {who} {name} (declared: {', '.join(declared)})")
            return None
        if len(bodies) > 1:
            choices = " or ".join(f"{pattern.dlo.value}/{b}.{name}" for b in sorted(bodies))
            self._warning(at, f"{what}: {name} of several obstacles: {pattern} is any of {choices}")
            return pattern
        return ContactPattern(pattern.dlo, pattern.obstacle, pattern.label, next(iter(bodies)))

    def _step(
        self, index: int, step: AnyStep, before: list[Alternative] | None
    ) -> list[Alternative] | None:
        """Check one step's states; its final state's alternatives (None if unknown)."""
        label, at = step_label(index, step), ("steps", index)
        keep = None
        if isinstance(step, MoveUntil):
            keep = self._expression(step.keep, (*at, "keep"), f"{label}: keep")
        expect_at = (*at, "expect")
        after = self._expression(step.expect, expect_at, f"{label}: expect")
        if step.expect is None:
            after = before  # rotate and wait_stable without expect: unchanged
        if before is None or after is None:
            return after
        start = "the initial state" if index == 0 else f"the end of step {index}"
        if keep is not None:
            self._keep(label, (*at, "keep"), keep, before, after, start)
        for a in before:
            changes = [(e, self._change(a, e)) for e in after]
            problem = self._rule(step, a, changes)
            if problem is not None:
                origin = f"from {format_alternative(a)} ({start})"
                self._error(expect_at, f"{label}: {origin}: {problem}")
        return after

    def _keep(
        self,
        label: str,
        at: Pointer,
        keep: list[Alternative],
        before: list[Alternative],
        after: list[Alternative],
        start: str,
    ) -> None:
        for where, states in ((f"at its start ({start})", before), ("at its end", after)):
            for state in states:
                if not any(implies(state, k) for k in keep):
                    self._error(
                        at,
                        f"{label}: keep {format_alternatives(keep)} does not hold {where}, "
                        f"in {format_alternative(state)}",
                    )

    def _change(self, a: Alternative, e: Alternative) -> _Change:
        new = tuple(sorted((q for q in e if not any(covers(q, p) for p in a)), key=str))
        gone = [p for p in a if not any(covers(q, p) for q in e)]
        problems = [
            f"{p} cannot go to N in one transition"
            for p in sorted(a, key=str)
            if not e and not one_transition(_state(p), ContactState.N, self.graph)
        ]
        for q in new:
            target = _state(q)
            sources = [ContactState.N, *(_state(p) for p in gone)]
            if not any(one_transition(s, target, self.graph) for s in sources):
                origin = " or ".join(dict.fromkeys(str(s) for s in sources))
                problems.append(f"{q} is not one transition from {origin}")
        return _Change(new, tuple(problems), implies(a, e))

    def _rule(
        self, step: AnyStep, a: Alternative, changes: list[tuple[Alternative, _Change]]
    ) -> str | None:
        """None if some alternative of E fits the skill's rule from a; else why not."""
        reasons = []
        for e, change in changes:
            reason = _skill_rule(step, change) or (change.problems[0] if change.problems else None)
            if reason is None:
                return None
            reasons.append(f"{format_alternative(e)}: {reason}" if len(changes) > 1 else reason)
        return "; ".join(reasons)

    # -- motion and limits ---------------------------------------------------------------------

    def _motion(self, index: int, step: AnyStep, motion: _Motion) -> None:
        at: Pointer = ("steps", index)
        label = step_label(index, step)
        if isinstance(step, EstablishContact | MoveUntil | Retreat | MoveKeeping):
            fixed = isinstance(step, Retreat | MoveKeeping)
            travel = step.travel
            if step.tilt is not None:
                self._tilt(label, (*at, "tilt"), step.tilt, motion, exact=fixed)
            elif step.direction is not None and step.speed_mm_s is not None:
                travel_key = "distance_mm" if fixed else "max_travel_mm"
                self._speed(label, (*at, "speed_mm_s"), step.speed_mm_s, step.direction)
                self._travel(label, (*at, travel_key), travel, step.direction)
                exceeded = motion.move(step.direction, travel, exact=fixed)
                self._total(label, at, motion, exceeded)
            if step.detect is not None:
                self._detection(label, (*at, "detect"), step, travel)
            elif isinstance(step, MoveKeeping):
                self._warning(
                    at,
                    f"{label}: no detect: nothing watches the state during the move, it is "
                    "taken as kept",
                )
        elif isinstance(step, Rotate):
            self._rotation(label, at, step, motion)
        elif isinstance(step, WaitStable):
            if step.timeout_s <= step.settle_s:
                self._error(
                    (*at, "timeout_s"),
                    f"{label}: timeout_s {step.timeout_s:g} s is not longer than settle_s "
                    f"{step.settle_s:g} s: the features could never be stable in time",
                )
            for feature in step.max_peak_to_peak:
                self._device(label, (*at, "max_peak_to_peak", feature), feature)

    def _speed(
        self, label: str, at: Pointer, speed: float, direction: tuple[float, float, float]
    ) -> None:
        cell = self.cell
        self._within(
            label,
            at,
            _Limit(speed, "mm/s", "max_speed_mm_s"),
            cell.max_speed_mm_s if cell is not None else None,
            "max_step_mm per cycle_ms",
            direction,
        )

    def _travel(
        self, label: str, at: Pointer, travel: float, direction: tuple[float, float, float]
    ) -> None:
        cell = self.cell
        self._within(
            label,
            at,
            _Limit(travel, "mm", "max_travel_mm"),
            cell.max_total_mm if cell is not None else None,
            "max_total_mm",
            direction,
        )

    def _within(
        self,
        label: str,
        at: Pointer,
        value: _Limit,
        per_axis: float | None,
        per_axis_key: str,
        direction: tuple[float, float, float],
    ) -> None:
        """A speed or travel against the task's limit, the cell's [control] limit of the same
        name, and the cell's RSI limit per axis (its component along each axis)."""
        amount, unit, key = value
        own = getattr(self.task.limits, key) if self.task.limits else None
        if own is not None and amount > own:
            self._error(at, f"{label}: {amount:g} {unit} is above limits/{key} {own:g}")
        cell = self.cell
        control = cell.control if cell is not None else None
        if control is not None and amount > getattr(control, key):
            self._error(
                at,
                f"{label}: {amount:g} {unit} is above the cell's [control] {key} "
                f"{getattr(control, key):g}",
            )
        if cell is not None and per_axis is not None:
            axis, part = _largest(direction, amount)
            if part > per_axis:
                per = " per axis" if unit == "mm/s" else ""
                self._error(
                    at,
                    f"{label}: {amount:g} {unit} is {part:.4g} {unit} along {axis}, above the "
                    f"cell's {per_axis:.4g} {unit}{per} ({cell.source}: {per_axis_key})",
                )

    def _detection(
        self,
        label: str,
        at: Pointer,
        step: EstablishContact | MoveUntil | Retreat | MoveKeeping,
        travel: float,
    ) -> None:
        detect: Detect | None = step.detect
        if detect is None:
            return
        for j, feature in enumerate(detect.features):
            self._device(label, (*at, "features", j), feature)
        self._units(label, at, detect)
        material = self.task.workpiece.material
        if detect.preset == "derived":
            try:
                step_detectors(detect, material)
            except ValueError as error:
                self._error((*at, "preset"), f"{label}: {error}")
                return
        elif (
            detect.preset is not None
            and material in ("hose", "ruler")
            and detect.preset != material
        ):
            self._warning(
                (*at, "preset"), f"{label}: the {detect.preset} preset on a {material} workpiece"
            )
        fixed = isinstance(step, Retreat | MoveKeeping)
        if step.tilt is not None:
            key, unit, start_key = "tilt/angle_deg", "deg", "start_after_deg"
            speed, accel = step.tilt.speed_deg_s, step.tilt.accel_deg_s2
        else:
            key = "distance_mm" if fixed else "max_travel_mm"
            unit, start_key = "mm", "start_after_mm"
            speed, accel = step.speed_mm_s or 0.0, step.accel_mm_s2
        start_after = getattr(detect, start_key)
        if start_after >= travel:
            self._warning(
                (*at, start_key),
                f"{label}: {start_key} {start_after:g} {unit} is not less than {key} "
                f"{travel:g} {unit}: detection never starts",
            )
            return
        ramp = speed**2 / (2 * accel)
        if 2 * ramp >= travel:
            self._warning(
                at,
                f"{label}: the move never reaches its cruise speed ({key} {travel:g} {unit}, "
                f"{ramp:.3g} {unit} to accelerate and as much to brake): detection, which waits "
                "for it, never starts",
            )
            return
        if start_after >= travel - ramp:
            self._warning(
                (*at, start_key),
                f"{label}: {start_key} {start_after:g} {unit} is where the move brakes "
                f"already ({travel - ramp:.4g} {unit}): detection never starts",
            )
            return
        slope = (
            FT_DETECTION[material].m_abs
            if detect.preset == "derived"
            else detect.detector_config().slope
        )
        if slope is not None:
            moving_s = speed / accel + (travel - 2 * ramp) / speed
            if slope.warm_up * CONTROL_PERIOD_S > moving_s:
                self._warning(
                    at,
                    f"{label}: the slope-change detector reports nothing before "
                    f"{slope.warm_up} samples ({slope.warm_up * CONTROL_PERIOD_S:.3g} s: 2k + 2 "
                    f"eps_search + 1 ticks of {CONTROL_PERIOD_S * 1000:g} ms), longer than the "
                    f"move lasts until it brakes ({moving_s:.3g} s)",
                )

    def _units(self, label: str, at: Pointer, detect: Detect) -> None:
        """One parameter set serves every feature: their units should be the parameters'."""
        units = [FEATURES[f].unit for f in detect.features]
        if detect.preset == "derived":
            return  # each F/T feature has its own derived parameters
        if detect.preset is not None:
            for j, (feature, unit) in enumerate(zip(detect.features, units, strict=True)):
                if unit != PRESET_UNIT:
                    self._warning(
                        (*at, "features", j),
                        f"{label}: the {detect.preset} preset is the paper's for |M| in "
                        f"{PRESET_UNIT}, but {feature} is in {unit}",
                    )
        elif len(set(units)) > 1:
            listed = ", ".join(f"{f} ({u})" for f, u in zip(detect.features, units, strict=True))
            self._warning(
                (*at, "features"),
                f"{label}: one set of detector parameters for features in different units: "
                f"{listed}",
            )

    def _device(self, label: str, at: Pointer, feature: str) -> None:
        cell = self.cell
        device = "ft" if feature.startswith("ft.") else "camera"
        if cell is not None and device not in cell.devices:
            self._error(
                at,
                f"{label}: {feature} needs the cell's [{device}] section, which "
                f"{cell.source.split(' ')[0]} does not have",
            )

    def _rotation(self, label: str, at: Pointer, step: Rotate, motion: _Motion) -> None:
        motion.angles["A"] += step.angle_deg
        turn = _Turn("A", step.angle_deg, step.speed_deg_s, "max_yaw_speed_deg_s")
        self._turn(label, at, turn, motion)

    def _tilt(self, label: str, at: Pointer, tilt: Tilt, motion: _Motion, *, exact: bool) -> None:
        motion.angles["B"] += tilt.angle_deg if exact else 0.0
        motion.swing_deg["B"] += 0.0 if exact else abs(tilt.angle_deg)
        turn = _Turn("B", tilt.angle_deg, tilt.speed_deg_s, "max_tilt_speed_deg_s")
        self._turn(label, at, turn, motion)
        move = tilt.tilt_move()
        self._within(
            label,
            (*at, "speed_deg_s"),
            _Limit(move.tcp_speed_mm_s(), "mm/s", "max_speed_mm_s"),
            None,
            "",
            (0.0, 0.0, 1.0),
        )
        exceeded = motion.path(move.path_mm(), exact=exact)
        self._total(label, at, motion, exceeded)

    def _turn(self, label: str, at: Pointer, turn: _Turn, motion: _Motion) -> None:
        """A turn's speed against the cell's [control] and RSI limits, its angle against RSI's
        total correction (and, when it is within, all turns so far)."""
        cell = self.cell
        if cell is None:
            return
        control = cell.control
        allowed = getattr(control, turn.control_key) if control is not None else None
        if allowed is not None and turn.speed_deg_s > allowed:
            self._error(
                (*at, "speed_deg_s"),
                f"{label}: {turn.speed_deg_s:g} deg/s is above the cell's [control] "
                f"{turn.control_key} {allowed:g}",
            )
        if cell.max_speed_deg_s is not None and turn.speed_deg_s > cell.max_speed_deg_s:
            self._error(
                (*at, "speed_deg_s"),
                f"{label}: {turn.speed_deg_s:g} deg/s is above the cell's "
                f"{cell.max_speed_deg_s:.4g} deg/s ({cell.source}: max_step_deg per cycle_ms)",
            )
        if cell.max_total_deg is not None and abs(turn.angle_deg) > cell.max_total_deg:
            self._error(
                (*at, "angle_deg"),
                f"{label}: {turn.angle_deg:g} deg is more than the cell's {cell.max_total_deg:g} "
                f"deg of {turn.axis} ({cell.source}: max_total_deg)",
            )
        else:
            self._turns_total(label, (*at, "angle_deg"), motion, turn.axis)

    def _turns_total(self, label: str, at: Pointer, motion: _Motion, axis: str) -> None:
        """Warn once per axis when the turns add up to more than RSI's total correction."""
        cell = self.cell
        if cell is None or cell.max_total_deg is None or axis in motion.warned_angle:
            return
        reach = abs(motion.angles[axis]) + motion.swing_deg[axis]
        if reach > cell.max_total_deg:
            motion.warned_angle.add(axis)
            self._warning(
                at,
                f"{label}: the turns of {axis} may add up to {reach:g} deg from the start pose, "
                f"more than the cell's {cell.max_total_deg:g} deg ({cell.source}: "
                "max_total_deg), if the task runs as one RSI session",
            )

    def _total(self, label: str, at: Pointer, motion: _Motion, exceeded: list[int]) -> None:
        cell = self.cell
        if cell is None or cell.max_total_mm is None:
            return
        for axis in exceeded:
            reach = motion.reach_mm(axis)
            if reach > cell.max_total_mm and axis not in motion.warned:
                motion.warned.add(axis)
                self._warning(
                    at,
                    f"{label}: the TCP may be up to {reach:.4g} mm from the start pose along "
                    f"{_AXES[axis]} (every guarded move to its max_travel_mm), more than the "
                    f"cell's {cell.max_total_mm:g} mm ({cell.source}: max_total_mm), if the task "
                    "runs as one RSI session",
                )

    def _error(self, at: Pointer, message: str) -> None:
        self.findings.append(Finding(Severity.ERROR, at, message))

    def _warning(self, at: Pointer, message: str) -> None:
        self.findings.append(Finding(Severity.WARNING, at, message))


@dataclass(frozen=True)
class _Turn:
    """A turn of one of RSI's angles (A: about Z, B: about Y) and its [control] speed limit."""

    axis: str
    angle_deg: float
    speed_deg_s: float
    control_key: str


def _skill_rule(step: AnyStep, change: _Change) -> str | None:
    """Why a change does not fit the step's skill, or None."""
    added = len(change.new)
    listed = ", ".join(str(q) for q in change.new)
    if added > 1:
        return (
            f"it establishes {added} contacts at once ({listed}), but a step ends at its first "
            "detected transition: give each its own step"
        )
    if isinstance(step, EstablishContact) and added == 0:
        return "nothing to establish: expect holds already where the step starts"
    if isinstance(step, MoveUntil) and change.implied:
        return "expect holds already where the step starts: the move would end at once"
    if isinstance(step, Retreat) and added:
        return f"a retreat establishes no contact, but expect adds {listed}"
    if isinstance(step, WaitStable) and not change.implied:
        return "nothing moves while waiting, but expect does not hold where the step starts"
    return None


def _why_not_stable(state: ContactState, graph: TransitionGraph) -> str:
    if state is ContactState.V_V:
        return "V/V, outside the transition graph (a degenerate contact): no step can end in it"
    successors = sorted(str(s) for s in graph.successors(state))
    return (
        f"unstable ({state}): it leaves by itself to {', '.join(successors)}, so no step can "
        "end in it; expect one of those"
    )


def format_alternatives(found: Sequence[Alternative]) -> str:
    """``E/E1 & E/E2 | E/E1 & E/E3``."""
    return " | ".join(format_alternative(a) for a in found)


def _largest(direction: tuple[float, float, float], amount: float) -> tuple[str, float]:
    axis = max(range(3), key=lambda i: abs(direction[i]))
    return _AXES[axis], abs(direction[axis]) * amount


@dataclass
class _Motion:
    """The TCP's possible offsets from the start pose so far, per axis (mm), and the turn."""

    low: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    high: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    angles: dict[str, float] = field(default_factory=lambda: {"A": 0.0, "B": 0.0})
    swing_deg: dict[str, float] = field(default_factory=lambda: {"A": 0.0, "B": 0.0})
    """How much more a guarded tilt may have turned (it stops anywhere up to its angle)."""
    warned: set[int] = field(default_factory=set)
    warned_angle: set[str] = field(default_factory=set)

    def move(
        self, direction: tuple[float, float, float], travel: float, *, exact: bool
    ) -> list[int]:
        """Add a move (anywhere from 0 to ``travel`` unless ``exact``); the axes it moved on."""
        return self.path([(0.0, 0.0, 0.0), tuple(c * travel for c in direction)], exact=exact)

    def path(self, points_mm: Sequence[Sequence[float]], *, exact: bool) -> list[int]:
        """Add a move along ``points_mm`` (from where it starts; it may stop anywhere along it
        unless ``exact``, which ends at its last point); the axes it moved on."""
        moved = [axis for axis in range(3) if any(p[axis] != 0 for p in points_mm)]
        for axis in moved:
            values = [p[axis] for p in points_mm]
            if exact:
                self.low[axis] += values[-1]
                self.high[axis] += values[-1]
            else:
                self.low[axis] += min(0.0, *values)
                self.high[axis] += max(0.0, *values)
        return moved

    def reach_mm(self, axis: int) -> float:
        """The farthest the TCP may be from the start pose along ``axis``."""
        return max(abs(self.low[axis]), abs(self.high[axis]))


def describe(task: TaskFile) -> Iterator[str]:
    """One line per step: its number, skill, name and states, for ``dlod check``'s summary."""
    state = str(task.initial_state)
    width = max(len(s.skill) for s in task.steps)
    for index, step in enumerate(task.steps):
        end = state if step.expect is None else str(step.expect)
        keep = f" keeping {step.keep}" if isinstance(step, MoveUntil) else ""
        name = f" {step.name!r}" if step.name else ""
        yield f"{index + 1:>3}  {step.skill:<{width}}  {state} -> {end}{keep}{name}"
        state = end
