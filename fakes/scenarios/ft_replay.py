"""A scenario's wrench through the F/T feature path, and the transitions its ground truth shows.

The benchmarks of state recognition (``bench/derive_ft_table.py``,
``bench/recognition_confusion.py``) and its end-to-end test feed a recorded scenario
(:mod:`fakes.scenarios.recorded`) through what the control loop runs: the wrench, sample by
sample at the plant's 1 kHz, into :meth:`FeatureStream.push_wrench`, a :meth:`FeatureStream.tick`
every 10 ms with detectors attached by feature name. Before the first move the DLO rests for
``preroll_s`` (its first sample held): the stream tares there and the detectors are warm when the
gripper starts, as on a cell where the skill tares in N before it moves.

:func:`truth_transitions` cuts the ground truth into the transitions of the graph: between two
settled states (``MIN_DWELL_S``, as the scenarios' expected sequences), through the unstable
states between them, from the instant the first state was left (its last bounce included) to the
instant the last was reached.

:func:`motion_ramps` gives the scenario's accelerations and decelerations: the gripper's own
inertia and the start and end of its push bend every force curve there, so recognition ignores
changes at those times (paper section 5.2: "when starting and stopping gripper motions, the
detection of state transitions should not be active").
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np

from dlod.contact import ContactState
from dlod.features import Detector, FeatureEvent, FeatureStream
from fakes.scenarios.scenario import MIN_DWELL_S, Scenario, ScenarioRun

PREROLL_S = 2.5
"""Rest before the first move: 0.1 s of tare, then the detectors' warm-up (2k + 2ε + 1 ticks,
0.81 s for k = 30, ε = 10; 1.91 s for the paper's k = 80, ε = 15)."""

TICK_S = 0.01  # the control loop's period, the paper's Δt
RAMP_MARGIN_S = 0.25
"""Changes this close to an acceleration or deceleration count as the motion's own: a line fit
places the bend of a smooth start up to about 0.1 s early."""

StateName = str  # "N", "V/E", "double"


@dataclass(frozen=True)
class TruthTransition:
    """One transition of the ground truth, possibly through unstable states."""

    path: tuple[StateName, ...]  # ("V/F", "V/E", "N"); "double" for a double contact
    start_s: float  # the state before was left (first touch, first slip)
    end_s: float  # the state after was reached for good

    @property
    def label(self) -> str:
        """``V/F→V/E→N``."""
        return "→".join(self.path)

    @property
    def in_graph(self) -> bool:
        """Whether every state is a single contact (no double contact)."""
        return "double" not in self.path

    @property
    def states(self) -> tuple[ContactState, ...]:
        """The path as contact states.

        :raises ValueError: for a path through a double contact.
        """
        if not self.in_graph:
            raise ValueError(f"{self.label} passes a double contact")
        return tuple(ContactState(s) for s in self.path)


def truth_transitions(run: ScenarioRun, min_dwell_s: float = MIN_DWELL_S) -> list[TruthTransition]:
    """The run's settled states cut into transitions between stable states (or doubles)."""
    names = [_name(truth.state) for _, truth in run.changes]
    times = [t for t, _ in run.changes]
    end = float(run.wrench[-1, 0]) if len(run.wrench) else 0.0
    bounds = [*times[1:], end]
    settled: list[tuple[StateName, float, int]] = []  # name, entered, index of its last change
    for j, name in enumerate(names):
        if bounds[j] - times[j] < min_dwell_s:
            continue
        if settled and settled[-1][0] == name:
            settled[-1] = (name, settled[-1][1], j)
        else:
            settled.append((name, times[j], j))
    found: list[TruthTransition] = []
    path: list[StateName] = []
    start = 0.0
    for k, (name, entered, _) in enumerate(settled):
        if k == 0:
            path = [name]
            continue
        if len(path) == 1:
            start = times[settled[k - 1][2] + 1]  # the first change after the state before
        path.append(name)
        if _is_resting(name):
            found.append(TruthTransition(tuple(path), start, entered))
            path = [name]
    return found


def _is_resting(name: StateName) -> bool:
    return name == "double" or ContactState(name).is_stable


def _name(state: ContactState | None) -> StateName:
    return state.value if state is not None else "double"


def motion_ramps(scenario: Scenario, margin_s: float = RAMP_MARGIN_S) -> list[tuple[float, float]]:
    """Time intervals (s from the first move) of every acceleration and deceleration, widened
    by ``margin_s``."""
    ramps = []
    t0 = 0.0
    for move in scenario.moves:
        distance = math.hypot(*move.offset_m)
        a, v = move.acceleration_m_s2, move.speed_m_s
        ramp = min(v / a, math.sqrt(distance / a))
        moving = move.duration_s() - move.pause_s
        ramps.append((t0 - margin_s, t0 + ramp + margin_s))
        ramps.append((t0 + moving - ramp - margin_s, t0 + moving + margin_s))
        t0 += move.duration_s()
    return ramps


@cache
def cell_ft_noise() -> tuple[float, ...]:
    """Standard deviation of white noise per wrench component (N, N·m) of the cell's F/T board
    (``fakes.cell.PAPER_RESOLUTION``): its gauge noise through its calibration matrix. Its slow
    drifts (random walk, temperature) are left out: over a detector's window they are far below
    the slopes it looks for."""
    from fakes.cell import PAPER_RESOLUTION
    from fakes.ft_sensor.calibration import make_calibration

    board = PAPER_RESOLUTION
    calibration = make_calibration(
        board.seed,
        board.counts_per_force,
        board.counts_per_torque,
        board.force_scale,
        board.torque_scale,
    )
    per_gauge = board.noise_counts * np.sqrt((calibration.matrix**2).sum(axis=1))
    return tuple(float(x) for x in per_gauge / calibration.counts_per_unit)


def ft_events(
    run: ScenarioRun,
    detectors: Mapping[str, Sequence[Detector]],
    noise: Sequence[float] | None = None,
    seed: int = 0,
    preroll_s: float = PREROLL_S,
) -> tuple[list[FeatureEvent], FeatureStream]:
    """Every detector event over the run (times in s from the first move), and the stream.

    ``detectors`` maps a feature name (``ft.M_abs``) to fresh detectors; ``noise`` adds white
    noise of these standard deviations (Fx..Mz) to every sample, seeded by ``seed``.
    """
    wrench = np.asarray(run.wrench, dtype=np.float64)
    period = float(wrench[1, 0] - wrench[0, 0]) if len(wrench) > 1 else 0.001
    held = np.repeat(wrench[:1], round(preroll_s / period), axis=0)
    held[:, 0] = wrench[0, 0] - period * np.arange(len(held), 0, -1)
    samples = np.concatenate([held, wrench])
    if noise is not None:
        rng = np.random.default_rng(seed)
        samples[:, 1:] += rng.normal(0.0, 1.0, (len(samples), 6)) * np.asarray(noise)
    stream = FeatureStream()
    for name, attached in detectors.items():
        for detector in attached:
            stream.attach(name, detector)
    stream.tare()
    events: list[FeatureEvent] = []
    next_tick = float(samples[0, 0]) + TICK_S
    for row in samples.tolist():
        stream.push_wrench(row[0], row[1:])
        if row[0] >= next_tick - 1e-9:
            events += stream.tick(row[0])
            next_tick += TICK_S
    return events, stream


def blanked(event: FeatureEvent, ramps: Sequence[tuple[float, float]]) -> bool:
    """Whether the event's change falls in one of the intervals."""
    return any(t0 <= event.change_t_s <= t1 for t0, t1 in ramps)


def describe(transition: TruthTransition) -> str:
    """``V/F→V/E→N 4.50-4.57 s``."""
    return f"{transition.label} {transition.start_s:.2f}-{transition.end_s:.2f} s"
