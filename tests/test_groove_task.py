"""The groove task's tilts on the simulated cell: the controller drives the plant the paper's way.

``examples/tasks/hose_into_groove.json`` tilts the tool (RSI's B) about pivots. Its trigger step
(tilt about E1 until E3 touches) waits for a transition the wrist sensor does not show in
simulation, so here it is a fixed tilt of 7 degrees, ``groove-insertion-tilt``'s own
(``fakes.scenarios.groove``): with that, the task's first four steps, run by the control loop
through the sampler and ``SimCell``'s B, take the plant's ground truth through N, E/E1 and
E/E1 & E/E3, the paper's first three states, and keep them while it tilts about a point behind
E1.
"""

from __future__ import annotations

import asyncio
import json
import math
from pathlib import Path

import pytest

from dlod.control.clock import SimulatedClock
from dlod.control.loop import ControlLoop
from dlod.control.safety import ControlConfig, SafetyMonitor
from dlod.features.stream import FeatureStream
from dlod.skills.runner import TaskReport, TaskRunner
from dlod.skills.task_file import parse_task
from fakes.plant.truth import GroundTruth
from fakes.scenarios.catalog import scenarios
from fakes.scenarios.groove import TRIGGER_TILT_DEG
from fakes.scenarios.scenario import MIN_DWELL_S
from fakes.sim import SimCell

TASK = Path(__file__).parents[1] / "examples" / "tasks" / "hose_into_groove.json"


def _as_far_as_the_tilt_behind_e1() -> str:
    task = json.loads(TASK.read_text())
    trigger = task["steps"][2]
    assert trigger["name"] == "tilt about E1 onto E3"
    tilt = {**trigger["tilt"], "angle_deg": TRIGGER_TILT_DEG}
    fixed = {"skill": "move_keeping", "name": trigger["name"], "tilt": tilt, "timeout_s": 60}
    task["steps"] = [*task["steps"][:2], fixed, task["steps"][3]]
    return json.dumps(task)


async def _run(text: str) -> tuple[TaskReport, SimCell]:
    cell = SimCell(scenarios()["groove-insertion-tilt"])
    stream = FeatureStream()
    cell.connect(stream)
    clock = SimulatedClock(0.01, start_s=cell.now_s(), on_advance=cell.advance_to)
    loop = ControlLoop(clock, cell, stream, SafetyMonitor(ControlConfig()))

    def truth(t_s: float) -> str:
        return _contacts(cell.truth_at(t_s))

    report = await TaskRunner(loop, material="hose", truth=truth).run(parse_task(text).model)
    return report, cell


def _contacts(truth: GroundTruth) -> str:
    return " & ".join(sorted(str(c) for c in truth.contacts)) or "N"


def test_the_tasks_tilts_take_the_plant_onto_e1_and_e3_and_keep_both():
    report, cell = asyncio.run(_run(_as_far_as_the_tilt_behind_e1()))
    assert report.ok, "\n".join(r.line() for r in report.steps)
    both = "E/groove.E1 & E/groove.E3"
    assert [r.truth for r in report.steps] == ["E/groove.E1", "E/groove.E1", both, both]
    assert [r.unit for r in report.steps] == ["mm", "mm", "deg", "deg"]
    assert report.steps[2].travel == pytest.approx(TRIGGER_TILT_DEG)
    assert report.steps[3].travel == pytest.approx(12.0)
    assert cell.plant.tilt_target_rad() == pytest.approx(math.radians(TRIGGER_TILT_DEG + 12.0))
    ends = [change.t_s for change in cell.truth[1:]] + [cell.now_s()]
    settled = [  # as the scenarios count them: a set that lasts (E3 chatters as it comes)
        _contacts(change.truth)
        for change, end_s in zip(cell.truth, ends, strict=True)
        if end_s - change.t_s >= MIN_DWELL_S
    ]
    assert settled == ["N", "E/groove.E1", both]  # no contact lost or gained in between
