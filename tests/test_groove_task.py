"""The paper's groove task on the simulated tilting cell: how far recognition takes it.

``examples/tasks/hose_into_groove.json`` on ``groove-insertion-tilt``, in simulated time, as
``dlod run --sim`` runs it (about 140 s of the cell, 80 s here). Every step up to E/F1 ends in
its state, recognised from the wrist sensor and confirmed by the ground truth: the trigger tilt
about E1 stops within 0.1 degree of E3's coming, and the slide off E1 against F1 is recognised
by the hose's ringing (``dlod.contact.ft_table.SLIDE_OFF_TABLE``). The last step's transition,
the end lying down on F2, happens (the truth says so) but |M| shows nothing: the step fails at
its 15 degrees. This test says what the task does; the last step is the open part (README).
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
from fakes.sim import SimCell

TASK = Path(__file__).parents[1] / "examples" / "tasks" / "hose_into_groove.json"
E1, BOTH = "E/groove.E1", "E/groove.E1 & E/groove.E3"
ON_F1 = "E/groove.F1 & V/groove.F2"  # its end on the floor too, as the plant settles


def _contacts(truth: GroundTruth) -> str:
    return " & ".join(sorted(str(c) for c in truth.contacts)) or "N"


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


def test_the_groove_task_is_recognised_up_to_f1_and_not_onto_f2():
    task = json.loads(TASK.read_text())
    assert task["cell"]["simulation"] == "groove-insertion-tilt"
    report, cell = asyncio.run(_run(json.dumps(task)))
    steps = report.steps
    assert len(steps) == 7
    assert [r.ok for r in steps] == [True] * 6 + [False]
    assert [r.truth for r in steps[:6]] == [E1, E1, BOTH, BOTH, ON_F1, ON_F1]
    assert [r.recognised for r in steps if r.transition.endswith(("E/E", "E/F"))] == [
        "E/E",  # onto E1
        "E/E",  # E3, the second contact (the trigger), while E1 is kept
        "E/F",  # off E1 against F1
        None,  # F2: not seen
    ]
    assert [r.unit for r in steps[:5]] == ["mm", "mm", "deg", "deg", "mm"]
    trigger = steps[2]
    assert trigger.overshoot is not None
    assert 0 < trigger.overshoot <= 0.1  # deg past the detected change
    last = steps[6]
    assert last.reason == "no transition within 15 deg"
    assert last.truth == "E/groove.F1 & E/groove.F2"  # it did lie down
    tilted = [r.travel or 0.0 for r in steps if r.unit == "deg"]
    assert tilted[1:] == pytest.approx([12.0, 15.0])
    assert cell.plant.tilt_target_rad() == pytest.approx(math.radians(sum(tilted)))  # RSI's B
