"""State recognition: which contact state follows, from detected feature changes (paper 4.1).

The paper derives the current state from "changes of the measured features of the workpiece and
knowledge about the initial workpiece state" (Figure 5). Here that is:

1. **Candidates.** From the current state the graph gives the states that can follow: one
   transition to a stable state, or one into an unstable state and its spontaneous way out
   (``V/F→V/E→N``). :meth:`Recognizer.paths` lists them; the tables' rows are such paths.
2. **Signatures.** Each sensor (``ft``, ``vision``) has a signature table over its features and
   says which feature streams feed each column (:class:`Sensor`). A detector event on a stream
   gives its column a signature: an L event an L column's, a P event a P column's.
3. **Grouping.** One transition bends several features at once, and their detectors report it
   at slightly different times. Events of one sensor whose changes (``change_t_s``) lie within
   ``group_window_s`` of each other (the group's earliest and latest change at most that far
   apart) are one group, one transition. A group is closed, and judged, at its earliest change
   plus ``group_window_s`` plus the sensor's ``latency_s`` (the longest its detectors take from a
   change to its event): by then every event of a change inside the window has arrived.
4. **Consistent rows.** A row fits a group when every observed signature fits its column; a
   column without events is unconstrained; an event in a column whose cell is ``—`` contradicts
   the row (``absent_cells="contradict"``) or not (``"ignore"``). A column fed by several streams
   (Table 2's p, the free end's position, from ``vision.p_u`` and ``vision.p_v``) is a vector: its
   signature is, element by element, 1 if any component's event has a non-zero sign there, else
   0 (the point jumps if either coordinate jumps, moves if either moves). Such a column's patterns
   may hold only 0, ±1 and letters, as Table 2's p does; a component without an event adds
   nothing.
5. **Combining sensors.** ``combine="either"``: the first group to close decides, from its own
   sensor's table. Groups of another sensor whose changes lie within ``pair_window_s`` of that
   decision are the same transition seen later: they do not start a new one, and are reported as
   :attr:`Recognition.late` (with the rows they fit from the state before). ``combine="both"``:
   a transition needs a group of every sensor, their changes within ``pair_window_s`` of the
   first; the consistent paths are those every sensor's evidence fits. While the others have
   not closed the result is ``PENDING``. If one sensor's evidence alone fits no path, it is
   ``UNEXPECTED`` at once (the others cannot make it fit). If the window passes without the other
   sensors, it is **UNCONFIRMED**: undecided, the evidence is dropped and the state stays (a
   single sensor's change is what "both" is configured to distrust); a skill that wants to stop
   on it can.
6. **Decision.** The consistent paths' end states are the successors. One successor: it is the
   recognised state. Several: the step's ``expected`` states decide if exactly one of them is
   among the successors, else the result is ``AMBIGUOUS``. None: ``UNEXPECTED``, the motion must
   stop.

Spontaneous rows (``V/F→V/E→N``) are paths like any other: the recognised state is the stable
state at their end; the unstable state between is in :attr:`Recognition.consistent`. If the
current state is unstable (a skill that knows it is in ``V/E``), the rows through it are used
from it on.

**Motion.** The gripper's own starts and stops bend the force curves as a contact does (inertia,
the end of a push). The paper switches detection off "when starting and stopping gripper
motions" (5.2); the control loop calls :meth:`Recognizer.blank` with every acceleration and
braking interval of its profile, and events whose changes fall there are dropped.

Per tick the control loop calls::

    events = stream.tick(now_s)
    found = recognizer.on_events(state, events, now_s, expected=step.targets)
    if found.unexpected or found.status is RecognitionStatus.AMBIGUOUS:
        ...  # stop the move
    elif found.state is not None:
        state = found.state  # the transition happened; the skill decides what follows
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from dlod.contact import (
    FT_TABLE,
    PAPER_GRAPH,
    TABLE_2,
    ContactState,
    SignatureTable,
    TransitionGraph,
)
from dlod.contact.graph import format_path
from dlod.contact.signatures import Signature, SignatureRow
from dlod.detect import (
    OscillationDetector,
    OscillationParams,
    SlopeChangeDetector,
    SlopeChangeParams,
)
from dlod.detect.events import TransitionEvent
from dlod.detect.filters import MovingAverage
from dlod.features import TABLE_2_FEATURES, Detector, FeatureEvent, FeatureStream
from dlod.skills.task import Detect

Path = tuple[ContactState, ...]
Combine = Literal["either", "both"]
TICK_S = 0.01
"""The control loop's period (the paper's Δt): the F/T detectors step once per tick."""

BLANK_HORIZON_S = 60.0
"""Blanked intervals that ended longer ago than this are forgotten."""


class RecognitionStatus(enum.Enum):
    """What :meth:`Recognizer.on_events` found at a tick."""

    IDLE = "idle"  # no evidence waiting
    PENDING = "pending"  # a group is still open, or ("both") waits for another sensor
    RECOGNISED = "recognised"  # one successor: Recognition.state
    AMBIGUOUS = "ambiguous"  # several successors fit and expected did not single one out
    UNEXPECTED = "unexpected"  # the evidence fits no successor: stop the motion
    UNCONFIRMED = "unconfirmed"  # "both": one sensor only, the pair window passed; dropped


@dataclass(frozen=True)
class Sensor:
    """One sensor's signature table and the feature streams that feed its columns.

    :param name: ``ft`` or ``vision`` (any name; the evidence carries it).
    :param table: rows of patterns over the table's features.
    :param streams: each table feature's stream names (``{"p": ("vision.p_u", "vision.p_v")}``).
    :param latency_s: the longest time from a change to its event, over this sensor's detectors.
    :raises ValueError: streams do not name exactly the table's features, or a column of several
        streams has a pattern with an exact sign.
    """

    name: str
    table: SignatureTable
    streams: Mapping[str, tuple[str, ...]]
    latency_s: float

    def __post_init__(self) -> None:
        if set(self.streams) != set(self.table.features):
            raise ValueError(
                f"{self.name}: streams for {sorted(self.streams)}, table has "
                f"{sorted(self.table.features)}"
            )
        if not (self.latency_s >= 0 and math.isfinite(self.latency_s)):
            raise ValueError(f"{self.name}: latency_s is {self.latency_s}")
        for feature, names in self.streams.items():
            if not names:
                raise ValueError(f"{self.name}: no stream for {feature}")
            if len(names) > 1:
                for row in self.table.rows:
                    exact = {"1", "-1"} & set(row.patterns[feature].elements)
                    if exact:
                        raise ValueError(
                            f"{self.name}: {feature} of {len(names)} streams is a vector, but "
                            f"row {row} asks for an exact sign: {row.patterns[feature]}"
                        )

    def columns(self, event: FeatureEvent) -> tuple[str, ...]:
        """The table features an event feeds (by its stream and kind)."""
        return tuple(
            feature
            for feature, names in self.streams.items()
            if event.feature in names and self.table.kinds[feature] == event.event.kind
        )


class RecognitionConfig(BaseModel):
    """How evidence is grouped and combined (see the module docstring)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    combine: Combine = "either"
    group_window_s: float = Field(0.15, gt=0.0, le=10.0)
    """Changes of one sensor at most this far apart are one transition."""
    pair_window_s: float = Field(1.0, gt=0.0, le=60.0)
    """Groups of two sensors whose changes are at most this far apart are one transition."""
    absent_cells: Literal["contradict", "ignore"] = "contradict"
    """Whether an event in a ``—`` cell (no event seen there) rules the row out."""


@dataclass(frozen=True)
class Evidence:
    """One sensor's group of events, its signatures and the table rows they fit."""

    sensor: str
    change_t_s: float  # earliest change of the group
    events: tuple[FeatureEvent, ...]
    signatures: Mapping[str, tuple[Signature, ...]]  # per table feature, as matched
    consistent: tuple[SignatureRow, ...]  # rows from the state then current that fit

    def __str__(self) -> str:
        cells = " ".join(
            f"{f}={'/'.join(_sig(s) for s in sigs)}" for f, sigs in self.signatures.items()
        )
        rows = ", ".join(str(r) for r in self.consistent) or "none"
        return f"{self.sensor}@{self.change_t_s:.3f}s {cells} fits {rows}"


@dataclass(frozen=True)
class Recognition:
    """The result of one :meth:`Recognizer.on_events` call."""

    status: RecognitionStatus
    current: ContactState
    consistent: tuple[Path, ...] = ()  # paths every sensor's evidence fits
    state: ContactState | None = None  # the recognised successor
    evidence: tuple[Evidence, ...] = ()  # the groups this result is about
    late: tuple[Evidence, ...] = ()  # groups taken as the previous decision, seen later
    blanked: tuple[FeatureEvent, ...] = ()  # events dropped this call: changes while blanked

    @property
    def unexpected(self) -> bool:
        """The evidence fits no successor: the motion must stop."""
        return self.status is RecognitionStatus.UNEXPECTED

    @property
    def pending(self) -> bool:
        """Evidence is being collected: a group is open or waits for another sensor."""
        return self.status is RecognitionStatus.PENDING

    @property
    def successors(self) -> frozenset[ContactState]:
        """The end states of the consistent paths."""
        return frozenset(p[-1] for p in self.consistent)

    @property
    def change_t_s(self) -> float | None:
        """The earliest change of the evidence, None without."""
        return min((e.change_t_s for e in self.evidence), default=None)

    def __str__(self) -> str:
        text = f"{self.status.value} from {self.current}"
        if self.state is not None:
            text += f" to {self.state}"
        if self.consistent:
            text += " (" + ", ".join(format_path(p) for p in self.consistent) + ")"
        return text + "".join(f"; {e}" for e in self.evidence)


@dataclass
class _Group:
    sensor: Sensor
    first_s: float
    last_s: float
    events: list[FeatureEvent] = field(default_factory=list)

    def close_s(self, window_s: float) -> float:
        return self.first_s + window_s + self.sensor.latency_s

    def admits(self, t_s: float, window_s: float) -> bool:
        return max(self.last_s, t_s) - min(self.first_s, t_s) <= window_s

    def add(self, event: FeatureEvent, t_s: float) -> None:
        self.events.append(event)
        self.first_s, self.last_s = min(self.first_s, t_s), max(self.last_s, t_s)


@dataclass(frozen=True)
class _Decision:
    change_t_s: float
    sensors: frozenset[str]
    source: ContactState


class Recognizer:
    """Recognises the successor state from feature events, per control tick.

    :param sensors: one :class:`Sensor` per sensor (``ft_sensor(...)``, ``vision_sensor(...)``).
    :param graph: the transition graph the tables' rows must be paths of.
    :param config: grouping and combination.
    :raises ValueError: no sensor, two sensors of one name, a row that is not a path of the
        graph, or a stream and kind that feeds two sensors.
    """

    def __init__(
        self,
        sensors: Sequence[Sensor],
        graph: TransitionGraph = PAPER_GRAPH,
        config: RecognitionConfig | None = None,
    ) -> None:
        if not sensors:
            raise ValueError("a recognizer needs at least one sensor")
        names = [s.name for s in sensors]
        if len(set(names)) != len(names):
            raise ValueError(f"sensor names repeat: {names}")
        self.sensors = tuple(sensors)
        self.graph = graph
        self.config = config or RecognitionConfig()
        for sensor in self.sensors:
            sensor.table.check_paths(graph)
        fed: dict[tuple[str, str], str] = {}
        for sensor in self.sensors:
            for feature, streams in sensor.streams.items():
                for stream in streams:
                    key = (stream, sensor.table.kinds[feature])
                    if fed.setdefault(key, sensor.name) != sensor.name:
                        raise ValueError(f"{stream} ({key[1]}) feeds {fed[key]} and {sensor.name}")
        self._open: list[_Group] = []
        self._closed: list[_Group] = []
        self._blanks: list[tuple[float, float]] = []
        self._last: _Decision | None = None
        self.ignored = 0  # events of streams no sensor reads

    # The graph

    def paths(self, current: ContactState) -> tuple[Path, ...]:
        """Every way out of ``current``: one transition to another stable state, or into an
        unstable state and out of it to a stable one (the self loop of a still gripper is no
        transition). From an unstable state: its spontaneous transitions."""
        found: list[Path] = []
        for first in sorted(self.graph.successors(current), key=_order):
            if first is current:
                continue
            if first.is_stable:
                found.append((current, first))
                continue
            head = (current, first) if current.is_stable else (first,)
            found += [
                (*head, second)
                for second in sorted(self.graph.successors(first), key=_order)
                if second.is_stable
            ]
        return tuple(found)

    def candidates(self, current: ContactState) -> frozenset[ContactState]:
        """The stable states that can follow ``current`` (the end states of :meth:`paths`)."""
        return frozenset(p[-1] for p in self.paths(current))

    # Per tick

    def blank(self, start_s: float, end_s: float) -> None:
        """Drop events whose changes fall in ``[start_s, end_s]``: the gripper accelerates or
        brakes there (the control loop calls this with its profile's ramps and stop ramp)."""
        if not end_s >= start_s:
            raise ValueError(f"blank interval ends before it starts: {start_s}..{end_s}")
        self._blanks.append((start_s, end_s))

    def reset(self) -> None:
        """Forget every group, blanked interval and the last decision (a new move, a tare)."""
        self._open.clear()
        self._closed.clear()
        self._blanks.clear()
        self._last = None

    def on_events(
        self,
        current: ContactState,
        events: Sequence[FeatureEvent],
        now_s: float,
        expected: Collection[ContactState] | None = None,
    ) -> Recognition:
        """Take this tick's events and judge what has closed; at most one decision per call.

        ``current`` is the state the skill believes in; ``expected`` the states its step aims at
        (they disambiguate, see the module docstring).

        :raises TypeError: ``current`` is not a :class:`ContactState`.
        """
        if not isinstance(current, ContactState):
            raise TypeError(f"current must be a ContactState, not {current!r}")
        blanked = self._take(events)
        self._blanks = [(a, b) for a, b in self._blanks if b >= now_s - BLANK_HORIZON_S]
        window = self.config.group_window_s
        for group in [g for g in self._open if g.close_s(window) <= now_s]:
            self._open.remove(group)
            self._closed.append(group)
        self._closed.sort(key=lambda g: g.first_s)
        late = self._absorb()
        if self.config.combine == "either":
            found = self._either(current, expected)
        else:
            found = self._both(current, expected, now_s)
        if found is None:
            waiting = self._open or self._closed
            status = RecognitionStatus.PENDING if waiting else RecognitionStatus.IDLE
            found = Recognition(status, current)
        if late or blanked:
            found = _with(found, late=late, blanked=blanked)
        return found

    # Inside

    def _take(self, events: Sequence[FeatureEvent]) -> tuple[FeatureEvent, ...]:
        blanked = []
        window = self.config.group_window_s
        for event in events:
            t = event.change_t_s if math.isfinite(event.change_t_s) else event.t_s
            if any(a <= t <= b for a, b in self._blanks):
                blanked.append(event)
                continue
            sensor = next((s for s in self.sensors if s.columns(event)), None)
            if sensor is None:
                self.ignored += 1
                continue
            group = next(
                (g for g in self._open if g.sensor is sensor and g.admits(t, window)), None
            )
            if group is None:
                group = _Group(sensor, t, t)
                self._open.append(group)
            group.add(event, t)
        return tuple(blanked)

    def _absorb(self) -> tuple[Evidence, ...]:
        """Groups of other sensors near the last decision: that transition, seen later."""
        last = self._last
        if last is None:
            return ()
        taken = [
            g
            for g in self._closed
            if g.sensor.name not in last.sensors
            and abs(g.first_s - last.change_t_s) <= self.config.pair_window_s
        ]
        for group in taken:
            self._closed.remove(group)
        return tuple(self._evidence(g, last.source) for g in taken)

    def _either(
        self, current: ContactState, expected: Collection[ContactState] | None
    ) -> Recognition | None:
        if not self._closed:
            return None
        group = self._closed.pop(0)
        evidence = self._evidence(group, current)
        paths = self._paths_of(evidence, current)
        return self._decide(current, paths, (evidence,), expected)

    def _both(
        self, current: ContactState, expected: Collection[ContactState] | None, now_s: float
    ) -> Recognition | None:
        if not self._closed:
            return None
        first = self._closed[0]
        pair = self.config.pair_window_s
        chosen = {first.sensor.name: first}
        for group in self._closed[1:]:
            if group.sensor.name not in chosen and group.first_s - first.first_s <= pair:
                chosen[group.sensor.name] = group
        evidence = tuple(self._evidence(g, current) for g in chosen.values())
        if any(not self._paths_of(e, current) for e in evidence):
            self._drop(chosen.values())
            return self._decide(current, (), evidence, expected)
        if len(chosen) == len(self.sensors):
            self._drop(chosen.values())
            paths = set.intersection(*(set(self._paths_of(e, current)) for e in evidence))
            ordered = tuple(p for p in self._paths_of(evidence[0], current) if p in paths)
            return self._decide(current, ordered, evidence, expected)
        missing = [s for s in self.sensors if s.name not in chosen]
        deadline = first.first_s + pair + self.config.group_window_s
        deadline += max(s.latency_s for s in missing)
        if now_s < deadline:
            return Recognition(RecognitionStatus.PENDING, current, evidence=evidence)
        self._drop(chosen.values())
        return Recognition(RecognitionStatus.UNCONFIRMED, current, evidence=evidence)

    def _drop(self, groups: Collection[_Group]) -> None:
        for group in groups:
            self._closed.remove(group)

    def _decide(
        self,
        current: ContactState,
        paths: Sequence[Path],
        evidence: tuple[Evidence, ...],
        expected: Collection[ContactState] | None,
    ) -> Recognition:
        change = min(e.change_t_s for e in evidence)
        self._last = _Decision(change, frozenset(e.sensor for e in evidence), current)
        targets = {p[-1] for p in paths}
        status, state = RecognitionStatus.AMBIGUOUS, None
        if not paths:
            status = RecognitionStatus.UNEXPECTED
        elif len(targets) == 1:
            status, state = RecognitionStatus.RECOGNISED, next(iter(targets))
        elif expected is not None:
            wanted = targets & set(expected)
            if len(wanted) == 1:
                status, state = RecognitionStatus.RECOGNISED, next(iter(wanted))
        return Recognition(status, current, tuple(paths), state, evidence)

    def _evidence(self, group: _Group, current: ContactState) -> Evidence:
        sensor = group.sensor
        observed: dict[str, list[Signature]] = {}
        for event in sorted(group.events, key=lambda e: e.change_t_s):
            for feature in sensor.columns(event):
                observed.setdefault(feature, []).append(tuple(event.event.signature))
        signatures: dict[str, tuple[Signature, ...]] = {}
        for feature in sensor.table.features:
            if feature not in observed:
                continue
            found = observed[feature]
            if len(sensor.streams[feature]) > 1:  # a vector: non-zero if any component is
                found = [tuple(int(any(s[j] for s in found)) for j in range(len(found[0])))]
            for signature in found:
                sensor.table.check_observed({feature: signature})
            signatures[feature] = tuple(found)
        rows = tuple(
            row
            for row in self._rows_from(sensor.table, current)
            if all(
                self._fits(row, feature, signature)
                for feature, found in signatures.items()
                for signature in found
            )
        )
        return Evidence(
            sensor.name, group.first_s, tuple(group.events), MappingProxyType(signatures), rows
        )

    def _fits(self, row: SignatureRow, feature: str, signature: Signature) -> bool:
        pattern = row.patterns[feature]
        if pattern.absent:
            return self.config.absent_cells == "ignore"
        return pattern.matches(signature)

    def _rows_from(self, table: SignatureTable, current: ContactState) -> list[SignatureRow]:
        if current.is_stable:
            return [r for r in table.rows if r.source is current]
        return [r for r in table.rows if len(r.path) > 2 and r.path[1] is current]

    def _paths_of(self, evidence: Evidence, current: ContactState) -> tuple[Path, ...]:
        paths: list[Path] = []
        for row in evidence.consistent:
            path = row.path if current.is_stable else row.path[1:]
            if path not in paths:
                paths.append(path)
        return tuple(paths)


def _with(
    found: Recognition, late: tuple[Evidence, ...], blanked: tuple[FeatureEvent, ...]
) -> Recognition:
    return Recognition(
        found.status,
        found.current,
        found.consistent,
        found.state,
        found.evidence,
        late,
        blanked,
    )


def _order(state: ContactState) -> int:
    return list(ContactState).index(state)


def _sig(signature: Signature) -> str:
    return "(" + ",".join(str(x) for x in signature) + ")"


# Sensors


@dataclass(frozen=True)
class FtDetection:
    """The F/T detectors :data:`~dlod.contact.ft_table.FT_TABLE` was derived with, for one DLO.

    Slope changes on |M| and |F|, oscillations on |M|, one step per control tick. The table holds
    for these settings only: other windows or thresholds see other changes.
    """

    m_abs: SlopeChangeParams
    f_abs: SlopeChangeParams
    ringing: OscillationParams  # on |M|

    def detectors(self) -> dict[str, list[Detector]]:
        """Fresh detectors by stream name."""
        return {
            "ft.M_abs": [SlopeChangeDetector(self.m_abs), OscillationDetector(self.ringing)],
            "ft.F_abs": [SlopeChangeDetector(self.f_abs)],
        }

    def attach(self, stream: FeatureStream) -> None:
        """Attach fresh detectors to the stream's F/T features."""
        for name, detectors in self.detectors().items():
            for detector in detectors:
                stream.attach(name, detector)

    @property
    def latency_s(self) -> float:
        """The longest time from a change to its event: the slope detectors' k + ε ticks (an
        oscillation is reported after its third extremum, at most 2 t_max ticks), plus one."""
        slope = max(p.k + p.eps_search for p in (self.m_abs, self.f_abs))
        ringing = 2 * (self.ringing.t_max or self.ringing.t_min)
        return (max(slope, ringing) + 1) * TICK_S


def _ft_detection(dm_min_nm: float) -> FtDetection:
    """k = 30 and ε = 10 (not the paper's 80 and 15): the scenarios' presses last about a second
    after contact, and the window after a change must fit before the gripper brakes. |F| gets
    four times |M|'s thresholds (the lever arm to a contact is about 0.25 m)."""
    moment = SlopeChangeParams.ruler(k=30, eps_search=10, dm_min=dm_min_nm)
    force = SlopeChangeParams.ruler(
        k=30, eps_search=10, dm_min=4 * dm_min_nm, sigma_max=4 * moment.sigma_max
    )
    return FtDetection(moment, force, OscillationParams(t_min=2, a_min=1e-4, n_min=3, t_max=20))


FT_DETECTION: Mapping[str, FtDetection] = MappingProxyType(
    {"wire": _ft_detection(5e-6), "hose": _ft_detection(1e-6)}
)
"""Per DLO (the plant's names), as Figure 12 adapts only Δm_min: the 1 mm spring-steel wire's
contact moments rise about 1.5e-5 N·m per tick under a 4 mm/s press, the hose's arch about 8e-6
at 1 mm/s. a_min = 1e-4 N·m is some 15 times the |M| noise of the cell's board after the
moving average. The ruler has no scenario and no setting yet."""

FT_STREAMS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {"M_abs": ("ft.M_abs",), "F_abs": ("ft.F_abs",), "M_abs:P": ("ft.M_abs",)}
)
"""The stream of each F/T table column (``M_abs:P`` takes the P events of ``ft.M_abs``)."""


def ft_sensor(detection: FtDetection, table: SignatureTable = FT_TABLE) -> Sensor:
    """The F/T sensor: the derived table, read from |M| and |F| with these detectors."""
    return Sensor("ft", table, FT_STREAMS, detection.latency_s)


def vision_sensor(latency_s: float, table: SignatureTable = TABLE_2) -> Sensor:
    """The stationary camera: Table 2 over ``vision.u``, ``vision.p_u``/``vision.p_v``,
    ``vision.g``, ``vision.n``; ``latency_s`` is its detectors' (frames, not ticks)."""
    return Sensor("vision", table, TABLE_2_FEATURES, latency_s)


def step_detectors(detect: Detect, material: str) -> dict[str, list[Detector]]:
    """Fresh detectors for each feature a step watches, by stream name.

    The ``derived`` preset gives the F/T features the detectors of :data:`FT_DETECTION` for the
    material (the settings :data:`~dlod.contact.ft_table.FT_TABLE` holds for); every other
    feature gets a slope-change and/or oscillation detector of the step's parameters.

    :raises ValueError: ``derived`` for a material without derived settings, or on a feature
        the derived detection does not watch.
    """
    if detect.preset == "derived":
        if material not in FT_DETECTION:
            known = ", ".join(FT_DETECTION)
            raise ValueError(f"no derived F/T detection for a {material} (only {known})")
        derived = FT_DETECTION[material].detectors()
        others = [f for f in detect.features if f not in derived]
        if others and detect.slope is None and detect.oscillation is None:
            raise ValueError(
                f"the derived detection watches {sorted(derived)}, not {others}: give slope or "
                "oscillation parameters for them"
            )
        found = {f: derived[f] for f in detect.features if f in derived}
        return found | _parameterised(detect, others)
    return _parameterised(detect, detect.features)


def _parameterised(detect: Detect, features: Sequence[str]) -> dict[str, list[Detector]]:
    """A slope-change and/or oscillation detector of the step's parameters per feature."""
    config = detect.detector_config()
    found: dict[str, list[Detector]] = {}
    for feature in features:
        detectors: list[Detector] = []
        if config.slope is not None:
            detectors.append(SlopeChangeDetector(config.slope))
        if config.oscillation is not None:
            detectors.append(OscillationDetector(config.oscillation))
        found[feature] = [_smoothed(d, config.smoothing) for d in detectors]
    return found


def _smoothed(detector: Detector, length: int) -> Detector:
    return detector if length <= 1 else _Smoothed(detector, length)


class _Smoothed:
    """A detector behind a moving average of ``length`` samples; its changes are moved back by
    the average's delay, (length - 1) // 2 samples."""

    def __init__(self, detector: Detector, length: int) -> None:
        self._detector = detector
        self._average = MovingAverage(length)
        self._delay = (length - 1) // 2

    def update(self, x: float) -> TransitionEvent | None:
        event = self._detector.update(self._average.update(x))
        if event is None:
            return None
        return dataclasses.replace(event, change_index=max(0, event.change_index - self._delay))

    def reset(self) -> None:
        self._detector.reset()
        self._average.reset()
