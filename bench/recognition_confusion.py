"""Confusion table of state recognition on the scenarios (not a test).

    python bench/recognition_confusion.py              # the tables (about a minute)
    python bench/recognition_confusion.py --markdown   # as Markdown, for docs/recognition.md

Every scenario's recorded run (``$DLOD_CACHE/runs``; run once if missing) is fed through the F/T
feature path and the detectors of ``FT_DETECTION`` for its DLO (see ``bench/derive_ft_table.py``),
and a :class:`~dlod.skills.recognition.Recognizer` with the F/T sensor (``FT_TABLE``) is called
every 10 ms tick, blanked over the gripper's accelerations and brakings, as the control loop
will. Three data sets:

- **derivation**: the runs the table was derived from (each scenario at its own speed,
  noise-free and 4 seeds of the cell's F/T noise): how well the table describes its own data;
- **noisy**: the same runs with other noise seeds (101-103): new noise, same motions;
- **slower**: every move at 0.75 of its speed and acceleration, noise seeds 101-103: other
  times, other force rates, other ringing; no row of the table was derived from these runs.

The current state given to the recognizer is the ground truth's (the stable state before the
change being judged), so that each transition is judged on its own, not after an earlier error.
With ``expected``, the step's target is given too: the next state of the scenario's ground-truth
sequence (what a skill programmed for that experiment aims at).

Rows: ground-truth transitions (``truth_transitions``; ``(none)`` for decisions at no transition,
``(again)`` for a second decision on one transition). Columns: the recognised state; ``ambig.``
(several fit, ``expected`` did not decide), ``unexp.`` (nothing fits: the motion stops);
``missed`` (no decision on the transition; ``blanked`` of them had their changes only while the
gripper accelerated or braked).

Vision: the vision features (``dlod.features.vision``) are not in this tree; :func:`vision_events`
is the hook that would feed the camera's events (frames rendered by ``fakes.scenarios.frames``,
features per frame into ``FeatureStream.push_vision_features``, detectors on ``vision.u``,
``vision.p_u``, ``vision.p_v``, ``vision.g``, ``vision.n``) so that ``combine="both"`` and
``"either"`` over two sensors can be measured.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.util
import math
from collections import Counter, defaultdict
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from dlod.contact import ContactState
from dlod.features import FeatureEvent
from dlod.skills.recognition import (
    FT_DETECTION,
    TICK_S,
    Recognition,
    RecognitionConfig,
    RecognitionStatus,
    Recognizer,
    ft_sensor,
)
from fakes.scenarios.catalog import scenarios
from fakes.scenarios.ft_replay import (
    PREROLL_S,
    TruthTransition,
    blanked,
    cell_ft_noise,
    ft_events,
    motion_ramps,
    truth_transitions,
)
from fakes.scenarios.recorded import recorded, slower, source_revision
from fakes.scenarios.scenario import Scenario, ScenarioRun

ROOT = Path(__file__).resolve().parents[1]
TOLERANCE_S = 0.15  # as in bench/derive_ft_table.py
STATES = ("N", "V/F", "E/E", "E/F")
COLUMNS = (*STATES, "ambig.", "unexp.", "unconf.", "missed")
SETS = {
    "derivation": (1.0, (0, 1, 2, 3, 4)),  # seed 0: noise-free
    "noisy": (1.0, (101, 102, 103)),
    "slower": (0.75, (101, 102, 103)),
}


@dataclass
class Tally:
    """Counts of one data set."""

    cells: dict[str, Counter[str]]
    blanked: Counter[str]
    false: Counter[str]  # decisions at no transition: "stop", "kept", "changed"
    runs: int = 0

    @classmethod
    def empty(cls) -> Tally:
        return cls(defaultdict(Counter), Counter(), Counter())


def vision_events(scenario: Scenario, run: ScenarioRun) -> list[FeatureEvent] | None:
    """The camera's events over a run, or None while the vision features are not available."""
    if importlib.util.find_spec("dlod.features.vision") is None:
        return None
    return None  # the vision pipeline exists but its replay is not wired here yet


def state_before(transitions: Sequence[TruthTransition], t_s: float) -> str:
    """The stable ground-truth state before a change at ``t_s``."""
    state = transitions[0].path[0] if transitions else "N"
    for transition in transitions:
        if transition.end_s + TOLERANCE_S < t_s:
            state = transition.path[-1]
        else:
            break
    return state


def next_after(transitions: Sequence[TruthTransition], t_s: float) -> str | None:
    """The state the next transition after the one in force at ``t_s`` leads to."""
    for transition in transitions:
        if transition.end_s + TOLERANCE_S >= t_s:
            return transition.path[-1]
    return None


def as_state(name: str) -> ContactState:
    """A graph state for the recognizer: a double contact counts as the single one before."""
    return ContactState(name) if name != "double" else ContactState.E_E


@dataclass(frozen=True)
class Replay:
    """One run's F/T events and ground truth."""

    scenario: Scenario
    run: ScenarioRun
    events: list[FeatureEvent]
    truth: list[TruthTransition]
    ramps: list[tuple[float, float]]

    @classmethod
    def of(cls, scenario: Scenario, run: ScenarioRun, seed: int) -> Replay:
        detection = FT_DETECTION[scenario.material.name]
        noise = cell_ft_noise() if seed else None
        events, _ = ft_events(run, detection.detectors(), noise, seed)
        return cls(scenario, run, events, truth_transitions(run), motion_ramps(scenario))

    def recognizer(self, config: RecognitionConfig) -> Recognizer:
        recognizer = Recognizer(
            [ft_sensor(FT_DETECTION[self.scenario.material.name])], config=config
        )
        for start, end in self.ramps:
            recognizer.blank(start, end)
        return recognizer

    def ticks(self, delay_s: float) -> Iterator[tuple[float, list[FeatureEvent]]]:
        """Every control tick from the pre-roll to past the end, with the events it reports."""
        by_tick: dict[int, list[FeatureEvent]] = defaultdict(list)
        for event in self.events:
            by_tick[round(event.t_s / TICK_S)].append(event)
        last = round(float(self.run.wrench[-1, 0]) / TICK_S) + round(delay_s / TICK_S) + 2
        for tick in range(round(-PREROLL_S / TICK_S), last + 1):
            yield tick * TICK_S, by_tick.get(tick, [])


def judge(replay: Replay, config: RecognitionConfig, use_expected: bool, tally: Tally) -> None:
    """Each decision against the ground truth, from the true state before it."""
    recognizer = replay.recognizer(config)
    truth = replay.truth
    delay = config.group_window_s + recognizer.sensors[0].latency_s
    decisions: list[Recognition] = []
    for now, events in replay.ticks(delay):
        judged_at = now - delay
        current = as_state(state_before(truth, judged_at))
        target = next_after(truth, judged_at)
        expected = {as_state(target)} if use_expected and target else None
        found = recognizer.on_events(current, events, now, expected)
        if found.status not in (RecognitionStatus.IDLE, RecognitionStatus.PENDING):
            decisions.append(found)
    tally.runs += 1
    decided: set[int] = set()
    for found in decisions:
        change = found.change_t_s if found.change_t_s is not None else math.nan
        match = next(
            (
                j
                for j, t in enumerate(truth)
                if t.start_s - TOLERANCE_S <= change <= t.end_s + TOLERANCE_S
            ),
            None,
        )
        if match is None:
            row = "(none)"
        elif match in decided:
            row = "(again)"
        else:
            row = truth[match].label
            decided.add(match)
        tally.cells[row][_column(found)] += 1
        if row == "(none)":
            if found.state is None:
                tally.false["stop"] += 1
            else:
                tally.false["kept" if found.state is found.current else "changed"] += 1
    for j, transition in enumerate(truth):
        if j in decided:
            continue
        tally.cells[transition.label]["missed"] += 1
        near = [
            e
            for e in replay.events
            if transition.start_s - TOLERANCE_S <= e.change_t_s <= transition.end_s + TOLERANCE_S
        ]
        if near and all(blanked(e, replay.ramps) for e in near):
            tally.blanked[transition.label] += 1


def follow(replay: Replay, config: RecognitionConfig) -> str:
    """A skill's view: from N, the recognizer's own state, the next state of the scenario's
    sequence as ``expected``, until the last one. The first unexpected or ambiguous result stops
    it; a step is right only at a ground-truth transition into that state."""
    steps = [as_state(s) for s in replay.scenario.expected if as_state(s).is_stable]
    recognizer = replay.recognizer(config)
    delay = config.group_window_s + recognizer.sensors[0].latency_s
    done = 0
    for now, events in replay.ticks(delay):
        expected = {steps[done + 1]}
        found = recognizer.on_events(steps[done], events, now, expected)
        if found.status in (RecognitionStatus.IDLE, RecognitionStatus.PENDING):
            continue
        step = f"step {done + 1} of {len(steps) - 1}"
        if found.state is None:
            return f"stopped ({found.status.value}) at {step}"
        change = found.change_t_s if found.change_t_s is not None else math.nan
        real = any(
            t.start_s - TOLERANCE_S <= change <= t.end_s + TOLERANCE_S
            and t.path[-1] == found.state.value
            for t in replay.truth
        )
        if found.state not in expected:
            return f"wrong state {found.state} at {step}"
        if not real:
            return f"{found.state} too early at {step}"
        done += 1
        if done == len(steps) - 1:
            return "followed"
    return f"missed {step_name(done, steps)}"


def step_name(done: int, steps: Sequence[ContactState]) -> str:
    """``step 2 of 3 (V/F→E/F)``."""
    return f"step {done + 1} of {len(steps) - 1} ({steps[done]}→{steps[done + 1]})"


def _column(found: Recognition) -> str:
    if found.state is not None:
        return found.state.value
    return {
        RecognitionStatus.AMBIGUOUS: "ambig.",
        RecognitionStatus.UNEXPECTED: "unexp.",
        RecognitionStatus.UNCONFIRMED: "unconf.",
    }[found.status]


def measure(
    config: RecognitionConfig,
) -> tuple[dict[str, dict[bool, Tally]], dict[str, Counter[str]]]:
    """Confusion tallies per data set (without and with expected); the skill's outcomes per
    scenario on the slower runs."""
    tallies = {name: {False: Tally.empty(), True: Tally.empty()} for name in SETS}
    outcomes: dict[str, Counter[str]] = defaultdict(Counter)
    for scenario in scenarios().values():
        if scenario.material.name not in FT_DETECTION:
            continue
        for name, (factor, seeds) in SETS.items():
            variant = scenario if factor == 1.0 else slower(scenario, factor)
            run = recorded(variant)
            for seed in seeds:
                replay = Replay.of(variant, run, seed)
                for use_expected in (False, True):
                    judge(replay, config, use_expected, tallies[name][use_expected])
                if name == "slower" and scenario.row != "task":
                    outcomes[scenario.name][follow(replay, config)] += 1
    return tallies, outcomes


def _row_order(labels: set[str]) -> list[str]:
    from dlod.contact import TABLE_2

    order = [str(r) for r in TABLE_2.rows]
    known = [x for x in order if x in labels]
    others = sorted(x for x in labels if x not in order and not x.startswith("("))
    return known + others + [x for x in ("(none)", "(again)") if x in labels]


def render(tally: Tally, markdown: bool) -> str:
    labels = _row_order(set(tally.cells))
    header = ["truth \\ recognised", *COLUMNS, "blanked", "correct"]
    rows = []
    total = correct = 0
    shares = []
    for label in labels:
        cells = tally.cells[label]
        target = label.split("→")[-1]
        right = cells.get(target, 0) if not label.startswith("(") else None
        if target == "double":
            right = cells.get("unexp.", 0)  # the trigger: stopping is what a task wants
        count = sum(cells.values())
        if right is not None:
            total += count
            correct += right
            shares.append(right / count)
        share = f"{right}/{count}" if right is not None else ""
        rows.append(
            [
                label,
                *(str(cells.get(c, "")) for c in COLUMNS),
                str(tally.blanked.get(label, "")),
                share,
            ]
        )
    summary = f"{correct}/{total} transitions right ({100 * correct / max(total, 1):.0f} %)"
    summary += f", {100 * sum(shares) / max(len(shares), 1):.0f} % per row on average"
    false = tally.false
    summary += (
        f"; {sum(false.values())} decisions at no transition in {tally.runs} runs "
        f"({false['stop']} would stop the move, {false['changed']} change the state, "
        f"{false['kept']} keep it)"
    )
    if markdown:
        lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines) + f"\n\n{summary}."
    widths = [max(len(r[j]) for r in [header, *rows]) for j in range(len(header))]
    lines = [
        "  ".join(
            c.rjust(w) if j else c.ljust(w) for j, (c, w) in enumerate(zip(r, widths, strict=True))
        )
        for r in [header, *rows]
    ]
    return "\n".join(lines) + f"\n{summary}"


def describe_run() -> str:
    when = datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    return f"{when}, commit {source_revision(ROOT)}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--markdown", action="store_true", help="Markdown tables")
    parser.add_argument("--absent", choices=("contradict", "ignore"), default="contradict")
    parser.add_argument("--group-window", type=float, default=0.15, help="s")
    args = parser.parse_args()
    config = RecognitionConfig(group_window_s=args.group_window, absent_cells=args.absent)
    print(f"{describe_run()}; {config!r}")
    if vision_events(next(iter(scenarios().values())), None) is None:  # type: ignore[arg-type]
        print("vision: not available in this tree, F/T only")
    tallies, outcomes = measure(config)
    for use_expected in (False, True):
        for name, by_expected in tallies.items():
            title = f"{name}, {'with' if use_expected else 'without'} expected"
            print(f"\n{'### ' if args.markdown else ''}{title}\n")
            print(render(by_expected[use_expected], args.markdown))
    print(f"\n{'### ' if args.markdown else ''}a skill through each scenario, slower runs\n")
    for name, counts in outcomes.items():
        text = "; ".join(f"{n}x {outcome}" for outcome, n in counts.most_common())
        print(f"{'- ' if args.markdown else ''}{name}: {text}")


if __name__ == "__main__":
    main()
