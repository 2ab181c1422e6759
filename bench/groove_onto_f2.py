"""How the groove task's last step finds F2: ``examples/tasks/hose_into_groove.json`` run to its
end in simulated time, the last tilt's speed and detection start varied.

The end lying down on the floor (V/F2 to E/F2, while F1 is kept) bends |M| up by a few per cent
of the tilt's own slope; the step watches it with long windows (k = 200). A run is ``ok`` when
every step succeeds with the ground truth as expected (the same as ``tests/test_groove_task.py``)
and the last tilt's first reported change is the one it stops at. The columns: the truth's
change to E/F1 & E/F2, the detectors' estimate of it, the tilt's angle at the truth's change
and at standstill (degrees into the step), the overshoot the step reports.

    python bench/groove_onto_f2.py            # speeds 0.4, 0.5, 0.6 deg/s x start 0, 6 deg
    python bench/groove_onto_f2.py --speeds 0.5 --starts 6

About 80 s of wall time a run (one core); the six take 8 minutes.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dlod.control.loop import TickContext
from dlod.control.safety import ControlConfig
from dlod.features.stream import FeatureStream
from dlod.skills.runner import TaskReport, TaskRunner
from dlod.skills.task_file import parse_task
from fakes.scenarios.catalog import scenarios
from fakes.sim import SimCell

TASK = Path(__file__).parents[1] / "examples" / "tasks" / "hose_into_groove.json"
ON_F2 = "E/groove.F1 & E/groove.F2"
EXPECTED_TRUTH = [
    "E/groove.E1",
    "E/groove.E1",
    "E/groove.E1 & E/groove.E3",
    "E/groove.E1 & E/groove.E3",
    "E/groove.F1 & V/groove.F2",
    "E/groove.F1 & V/groove.F2",
    ON_F2,
]


@dataclass
class Row:
    speed_deg_s: float
    start_after_deg: float
    truth_t_s: float | None
    change_t_s: float | None
    truth_deg: float | None
    stop_deg: float | None
    overshoot_deg: float | None
    events: int
    ok: bool


class LastStepWatch:
    """A tick listener: the truth's change to E/F1 & E/F2, the tilt's angle, the events."""

    def __init__(self, cell: SimCell, steps: int) -> None:
        self.cell, self.steps = cell, steps
        self.step = 0
        self.b_start = 0.0
        self.truth_t_s: float | None = None
        self.truth_deg: float | None = None
        self.changes: list[float] = []

    def started(self, index: int, _step: object, _stream: FeatureStream) -> None:
        self.step = index
        self.b_start = self.cell.sampler.offset[4]

    def __call__(self, context: TickContext) -> None:
        if self.step != self.steps - 1:
            return
        if self.truth_t_s is None and self.cell.truth_at(context.now_s).text() == ON_F2:
            self.truth_t_s = context.now_s
            self.truth_deg = context.sampler.offset[4] - self.b_start
        self.changes += [event.change_t_s for event in context.events]


def run(speed_deg_s: float, start_after_deg: float) -> Row:
    task: dict[str, Any] = json.loads(TASK.read_text())
    last = task["steps"][-1]
    last["tilt"]["speed_deg_s"] = speed_deg_s
    last["detect"]["start_after_deg"] = start_after_deg
    last["timeout_s"] = 60
    report, watch = asyncio.run(_run(json.dumps(task), len(task["steps"])))
    final = report.steps[-1]
    ok = report.ok and [r.truth for r in report.steps] == EXPECTED_TRUTH and len(watch.changes) == 1
    stop = final.travel if final.ok else None
    return Row(
        speed_deg_s,
        start_after_deg,
        watch.truth_t_s,
        watch.changes[0] if watch.changes else None,
        watch.truth_deg,
        stop,
        final.overshoot,
        len(watch.changes),
        ok,
    )


async def _run(text: str, steps: int) -> tuple[TaskReport, LastStepWatch]:
    cell = SimCell(scenarios()["groove-insertion-tilt"])
    loop = cell.control_loop(ControlConfig())
    watch = LastStepWatch(cell, steps)
    loop.add_listener(watch)

    def truth(t_s: float) -> str:
        return cell.truth_at(t_s).text()

    runner = TaskRunner(loop, material="hose", truth=truth, on_start=watch.started)
    return await runner.run(parse_task(text).model), watch


def _cell(value: float | None, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--speeds", default="0.4,0.5,0.6", help="deg/s, comma-separated")
    parser.add_argument("--starts", default="0,6", help="start_after_deg, comma-separated")
    args = parser.parse_args(argv)
    speeds = [float(s) for s in args.speeds.split(",")]
    starts = [float(s) for s in args.starts.split(",")]
    print(
        "| speed deg/s | start after deg | truth s | change s | truth deg | stop deg "
        "| overshoot deg | changes | result |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    failed = 0
    for speed in speeds:
        for start in starts:
            row = run(speed, start)
            failed += not row.ok
            print(
                f"| {speed} | {start:g} | {_cell(row.truth_t_s, 2)} | {_cell(row.change_t_s, 2)} "
                f"| {_cell(row.truth_deg, 2)} | {_cell(row.stop_deg, 2)} "
                f"| {_cell(row.overshoot_deg, 2)} | {row.events} | {'ok' if row.ok else 'FAIL'} |",
                flush=True,
            )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
