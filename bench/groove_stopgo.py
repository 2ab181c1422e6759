"""The groove task (``groove-insertion-tilt``) driven the way the controller drives it: guarded
moves that stop some delay after a transition, not the scenario's scripted moves.

At the plant level, 1 ms steps, the flange target and the tilt commanded every step:

* a linear step: a trapezoidal profile (speed, 20 mm/s^2) along a straight line;
* a tilt step: a trapezoidal profile of the angle (speed, 20 deg/s^2), nose down positive (the
  plant's tilt, about world y), about a pivot P given relative to the flange target at the
  step's start; the flange follows the exact arc ``P + Ry(theta) (flange0 - P)``, plus, if
  asked, a straight shift in proportion to theta;
* a guarded step stops when its transition is detected: ``delay`` after the ground truth first
  satisfies its condition, the move ramps down (500 mm/s^2, 100 deg/s^2); a guarded step that
  reaches its limit without a transition fails the run;
* a fixed step runs its whole profile;
* after every step the flange stands still for ``gap`` before the next one starts; after the
  last one it holds for ``hold`` so that the final set settles.

The run passes when the settled contact sets (those lasting 50 ms, repeats merged) are exactly
N, {E/E1}, {E/E1, E/E3}, then {E/F1} or {E/F1, V/F2} (one or both), then {E/F1, E/F2}, and
every guarded step stopped on its own transition.

    python bench/groove_stopgo.py                 # the plan below, all 6 (delay, gap), 2 procs
    python bench/groove_stopgo.py --only 0.3,0.02 # one combination

Each run is 110-120 s of plant time, 50-100 s of wall time (two at once on a 2-core VM).

**The plan (``plan()``'s defaults)**, pivots relative to the flange target at the step's start
(world frame, mm; the flange starts at (0, 0, 300)):

1. guarded linear, down (0, 0, -1) at 1 mm/s, until E/E1 (at 2.05 mm);
2. fixed linear, down 4.0 mm at 1 mm/s;
3. guarded tilt about (114.6, -0.6, -39.8) (the E1 contact) at 0.25 deg/s until E/E1 & E/E3
   (E3 at 6.78-6.86 deg, stopped at 6.79-7.12 deg);
4. fixed tilt 12 deg about (52.8, -0.1, -53.6) (60 mm behind E1) at 0.25 deg/s;
5. guarded linear, down at 1 mm/s, until E/F1 (at 3.3-4.1 mm, stopped at 4.2-4.5 mm);
6. guarded tilt about the flange (0, 0, 0) with a shift of -0.1333 mm/deg in y (towards the
   near wall) at 0.5 deg/s, until E/F1 & E/F2 (at 10.0-10.3 deg, stopped at 10.3-10.4 deg);
7. fixed linear, down 1 mm at 0.5 mm/s.

**Results (commit of this file, 2-core VM).** All six of delay 0.3/0.45/0.6 s x gap 0.02/0.3 s
pass, and so do delay 0.05 s with a gap of 1 s and delay 1.2 s with a gap of 0.02 s (the trigger
tilt stopping from 0.01 to 0.3 deg past E3), press-ons of 3 and 5 mm, a fixed tilt of 13 deg.
The scripted plan (press-on 3.5 mm, step 5 at 0.5 mm/s) passes the six too, and delays
0.05-1.2 s, gaps to 1 s, trigger speeds 0.1-0.5 deg/s. What does not: a fixed tilt of 10 or 11
deg (14 with the scripted plan: E1 lost during it), the trigger pivot 10 mm nearer to or further
from the gripper, a press-on of 2.5 mm (scripted plan), step 5 at 0.25 mm/s or pulling back
(-0.3, 0, -1), a wall 2 mm thick, a floor 4 mm higher. The margin that is thin is not the
stop: it is the slide off E1 at the end of step 5, which passes through {E/E1} (E3 gone first)
and N (the hose in the air) for 20-49 ms each, against the 50 ms a set must last to count
(``MIN_DWELL_S``): every passing run still passes with a 40-50 ms dwell, none with 35 ms.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field

import numpy as np

from fakes.plant.plant import Plant
from fakes.scenarios.groove import groove_task
from fakes.scenarios.scenario import MIN_DWELL_S, Scenario, start

DT = 0.001
LINEAR_ACC = 0.020  # m/s^2
TILT_ACC = 20.0  # deg/s^2
LINEAR_STOP = 0.500  # m/s^2
TILT_STOP = 100.0  # deg/s^2

E1, E3 = "E/groove.E1", "E/groove.E3"
F1, F2, VF2 = "E/groove.F1", "E/groove.F2", "V/groove.F2"

GUARDS: dict[str, Callable[[frozenset[str]], bool]] = {
    "E1": lambda s: E1 in s,
    "E1&E3": lambda s: E1 in s and E3 in s,
    "F1": lambda s: F1 in s,
    "F1&F2": lambda s: F1 in s and F2 in s,
}


@dataclass(frozen=True)
class Step:
    """One controller step. ``kind``: "linear" or "tilt"; ``amount``: mm or deg (the limit of a
    guarded step); ``guard``: a key of GUARDS, or None for a fixed step."""

    kind: str
    amount: float
    speed: float  # mm/s or deg/s
    guard: str | None = None
    direction: tuple[float, float, float] = (0.0, 0.0, -1.0)  # linear: world, normalised here
    pivot_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)  # tilt: P - flange at the start
    shift_mm_per_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  # tilt: straight part
    label: str = ""


@dataclass
class StepRecord:
    label: str
    start_s: float
    end_s: float
    travel: float  # mm or deg, as commanded
    guard: str | None
    truth_s: float | None = None  # when the guard's condition first held
    detect_s: float | None = None
    held_at_detect: bool | None = None
    stopped: bool = False  # a guarded step stopped by its transition (not its limit)
    flange_start_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tilt_start_deg: float = 0.0


@dataclass
class Run:
    delay_s: float
    gap_s: float
    steps: list[StepRecord] = field(default_factory=list)
    changes: list[tuple[float, list[str]]] = field(default_factory=list)
    end_s: float = 0.0
    settled: list[list[str]] = field(default_factory=list)
    passed: bool = False
    why: str = ""
    min_dwell_ms: int | None = None  # the shortest dwell (5 ms steps) at which it still passes
    wall_s: float = 0.0


def _ry(theta_rad: float) -> np.ndarray:
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


class Driver:
    """Runs steps on a plant, 1 ms at a time, recording every change of the ground truth."""

    def __init__(self, plant: Plant, run: Run) -> None:
        self.plant = plant
        self.run = run
        self.last: frozenset[str] | None = None
        self.t0 = plant.time_s

    def now(self) -> float:
        return self.plant.time_s - self.t0

    def _tick(self, target_w_m: np.ndarray, tilt_rad: float) -> frozenset[str]:
        self.plant.command_flange(target_w_m, None, tilt_rad)
        self.plant.step()
        truth = frozenset(str(c) for c in self.plant.ground_truth().contacts)
        if truth != self.last:
            self.run.changes.append((round(self.now(), 4), sorted(truth)))
            self.last = truth
        return truth

    def hold(self, duration_s: float) -> None:
        target, tilt = self.plant.flange_target_w_m().copy(), self.plant.tilt_target_rad()
        for _ in range(round(duration_s / DT)):
            self._tick(target, tilt)

    def do(self, step: Step) -> StepRecord:
        flange0 = self.plant.flange_target_w_m().copy()
        tilt0 = self.plant.tilt_target_rad()
        linear = step.kind == "linear"
        acc, stop_acc = (LINEAR_ACC * 1e3, LINEAR_STOP * 1e3) if linear else (TILT_ACC, TILT_STOP)
        unit = np.asarray(step.direction, float)
        unit = unit / np.linalg.norm(unit)
        pivot = flange0 + np.asarray(step.pivot_mm) * 1e-3
        shift = np.asarray(step.shift_mm_per_deg) * 1e-3
        guard = GUARDS[step.guard] if step.guard else None
        record = StepRecord(
            step.label,
            self.now(),
            0.0,
            0.0,
            step.guard,
            flange_start_mm=(
                float(flange0[0] * 1e3),
                float(flange0[1] * 1e3),
                float(flange0[2] * 1e3),
            ),
            tilt_start_deg=math.degrees(tilt0),
        )
        s, v = 0.0, 0.0  # progress (mm or deg) and its rate
        stopping = False
        while True:
            if stopping:
                v = max(0.0, v - stop_acc * DT)
            else:
                remaining = step.amount - s
                if v * v / (2 * acc) >= remaining - 1e-12:
                    v = max(0.0, v - acc * DT)
                else:
                    v = min(step.speed, v + acc * DT)
            s = min(step.amount, s + v * DT)
            if linear:
                target, tilt = flange0 + unit * s * 1e-3, tilt0
            else:
                theta = math.radians(s)
                target = pivot + _ry(theta) @ (flange0 - pivot) + shift * s
                tilt = tilt0 + theta
            truth = self._tick(target, tilt)
            t = self.now()
            if guard is not None and record.truth_s is None and guard(truth):
                record.truth_s = t
                record.detect_s = t + self.run.delay_s
            if (
                guard is not None
                and not stopping
                and record.detect_s is not None
                and t >= record.detect_s - 1e-9
            ):
                stopping, record.stopped = True, True
                record.held_at_detect = guard(truth)
            if v <= 0.0 and (stopping or s >= step.amount - 1e-9):
                break
        record.travel, record.end_s = s, t
        return record


def settle(
    changes: Sequence[tuple[float, list[str]]], end_s: float, dwell_s: float = MIN_DWELL_S
) -> list[list[str]]:
    """The sets that lasted ``dwell_s``, repeats merged (ScenarioRun.settled's rule)."""
    times = [t for t, _ in changes] + [end_s]
    lasting = [c for j, (_, c) in enumerate(changes) if times[j + 1] - times[j] >= dwell_s - 1e-9]
    return [c for j, c in enumerate(lasting) if j == 0 or c != lasting[j - 1]]


def judge(settled: list[list[str]]) -> tuple[bool, str]:
    want = [[], [E1], sorted([E1, E3])]
    if settled[:3] != want:
        return False, "start"
    rest = settled[3:]
    on_f1 = [sorted([F1]), sorted([F1, VF2])]
    k = 0
    while k < len(rest) and rest[k] in on_f1:
        k += 1
    if k == 0:
        return False, "no E/F1 set after E1&E3"
    if rest[k:] != [sorted([F1, F2])]:
        return False, "end"
    return True, ""


def execute(
    plan: Sequence[Step],
    delay_s: float,
    gap_s: float,
    hold_s: float = 2.0,
    scenario: Scenario | None = None,
) -> Run:
    wall = time.monotonic()
    plant = start(scenario or groove_task())
    run = Run(delay_s, gap_s)
    driver = Driver(plant, run)
    driver._tick(plant.flange_target_w_m().copy(), plant.tilt_target_rad())
    for j, step in enumerate(plan):
        record = driver.do(step)
        run.steps.append(record)
        if step.guard and not record.stopped:
            run.why = f"step {j + 1} ({step.label}) reached its limit"
            break
        driver.hold(gap_s if j + 1 < len(plan) else hold_s)
    run.end_s = driver.now()
    run.settled = settle(run.changes, run.end_s)
    if not run.why:
        run.passed, run.why = judge(run.settled)
        if run.passed:  # how short a bounce it takes to break the sequence: the margin
            run.min_dwell_ms = next(
                ms for ms in range(5, 55, 5) if judge(settle(run.changes, run.end_s, ms / 1e3))[0]
            )
    run.wall_s = time.monotonic() - wall
    return run


def plan(
    press_on_mm: float = 4.0,
    trigger_speed_deg_s: float = 0.25,
    trigger_pivot_mm: tuple[float, float, float] = (114.6, -0.6, -39.8),
    behind_deg: float = 12.0,
    behind_pivot_mm: tuple[float, float, float] = (52.8, -0.1, -53.6),
    behind_speed_deg_s: float = 0.25,
    f1_speed_mm_s: float = 1.0,
    f1_direction: tuple[float, float, float] = (0.0, 0.0, -1.0),
    f2_speed_deg_s: float = 0.5,
    f2_shift_mm_per_deg: float = -0.1333,
    final_press_mm: float = 1.0,
) -> tuple[Step, ...]:
    """The controller's steps (pivots relative to the flange target at each step's start)."""
    steps = [
        Step("linear", 10.0, 1.0, guard="E1", label="1 down to E1"),
        Step("linear", press_on_mm, 1.0, label="2 press-on"),
        Step(
            "tilt",
            10.0,
            trigger_speed_deg_s,
            guard="E1&E3",
            pivot_mm=trigger_pivot_mm,
            label="3 tilt about E1 to E3",
        ),
        Step(
            "tilt",
            behind_deg,
            behind_speed_deg_s,
            pivot_mm=behind_pivot_mm,
            label="4 tilt behind E1",
        ),
        Step(
            "linear", 8.0, f1_speed_mm_s, guard="F1", direction=f1_direction, label="5 down to F1"
        ),
        Step(
            "tilt",
            15.0,
            f2_speed_deg_s,
            guard="F1&F2",
            shift_mm_per_deg=(0.0, f2_shift_mm_per_deg, 0.0),
            label="6 tilt (+shift) to F2",
        ),
        Step("linear", final_press_mm, 0.5, label="7 press"),
    ]
    return tuple(s for s in steps if s.amount > 0)


PLAN = plan()


def report(run: Run) -> str:
    lines = [
        f"d={run.delay_s} g={run.gap_s}: {'PASS' if run.passed else 'FAIL ' + run.why}"
        f"  (passes down to a {run.min_dwell_ms} ms dwell; {run.wall_s:.0f} s wall)"
    ]
    for r in run.steps:
        unit = "deg" if "tilt" in r.label else "mm"
        extra = ""
        if r.guard:
            extra = (
                f" truth {r.truth_s:.3f} s, detected {r.detect_s:.3f} s"
                if r.truth_s is not None
                else " no transition"
            )
        lines.append(
            f"  {r.label:28s} {r.start_s:7.3f}-{r.end_s:7.3f} s  {r.travel:7.3f} {unit}" + extra
        )

    def short(c: list[str]) -> str:
        return "{" + ",".join(x.replace("groove.", "") for x in c) + "}"

    lines.append("  settled: " + " -> ".join(short(c) for c in run.settled))
    return "\n".join(lines)


COMBOS = [(d, g) for d in (0.3, 0.45, 0.6) for g in (0.02, 0.3)]


def matrix(
    plan: Sequence[Step], combos: Sequence[tuple[float, float]] = COMBOS, workers: int = 2
) -> list[Run]:
    with ProcessPoolExecutor(workers) as pool:
        futures = [pool.submit(execute, plan, d, g) for d, g in combos]
        return [f.result() for f in futures]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", help="delay,gap")
    parser.add_argument("--json", help="write the runs here")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    combos = COMBOS
    if args.only:
        delay, gap = (float(x) for x in args.only.split(","))
        combos = [(delay, gap)]
    runs = matrix(PLAN, combos, args.workers)
    for run in runs:
        print(report(run), flush=True)
    if args.json:
        with open(args.json, "w") as file:
            json.dump([asdict(r) for r in runs], file, indent=1)
    return 0 if all(r.passed for r in runs) else 1


if __name__ == "__main__":
    sys.exit(main())
