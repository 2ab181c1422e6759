"""The paper's groove task on the simulated tilting cell, end to end.

``examples/tasks/hose_into_groove.json`` on ``groove-insertion-tilt``, in simulated time, as
``dlod run --sim`` runs it (about 130 s of the cell, a minute here). Every step ends in its state,
confirmed by the ground truth; the transitions the wrist sensor shows are recognised from it:
the lay onto E1, the slide off E1 against F1 by the hose's ringing
(``dlod.contact.ft_table.SLIDE_OFF_TABLE``), and the end lying down on F2 by the slight upward
bend of |M| that the last step's long windows see (2.5 % of the tilt's own slope). The trigger,
E3 while E1 is kept, shows in no sensor of this cell (README): its step tilts a fixed angle.
"""

from __future__ import annotations

import asyncio
import json
import math
from pathlib import Path
from typing import Any

import pytest

from dlod.control.safety import ControlConfig
from dlod.skills.runner import TaskReport, TaskRunner
from dlod.skills.task_file import parse_task
from fakes.scenarios.catalog import scenarios
from fakes.sim import SimCell

TASK = Path(__file__).parents[1] / "examples" / "tasks" / "hose_into_groove.json"
E1, BOTH = "E/groove.E1", "E/groove.E1 & E/groove.E3"
ON_F1 = "E/groove.F1 & V/groove.F2"  # its end on the floor too, as the plant settles
ON_F2 = "E/groove.F1 & E/groove.F2"  # lying on the floor


async def _run(text: str) -> tuple[TaskReport, SimCell]:
    cell = SimCell(scenarios()["groove-insertion-tilt"])

    def truth(t_s: float) -> str:
        return cell.truth_at(t_s).text()

    runner = TaskRunner(cell.control_loop(ControlConfig()), material="hose", truth=truth)
    report = await runner.run(parse_task(text).model)
    return report, cell


def _overshoot_bound_deg(step: dict[str, Any]) -> float:
    """The tilt after the detected change: the detector's delay (k + eps + 1 samples at 10 ms),
    two ticks, and the stop ramp at ``stop_decel_deg_s2``."""
    speed, slope = float(step["tilt"]["speed_deg_s"]), step["detect"]["slope"]
    delay_s = (int(slope["k"]) + int(slope["eps_search"]) + 1) * 0.01 + 0.02
    return speed * delay_s + speed**2 / (2 * ControlConfig().stop_decel_deg_s2)


def test_the_groove_task_succeeds_and_the_truth_confirms_every_step():
    task = json.loads(TASK.read_text())
    assert task["cell"]["simulation"] == "groove-insertion-tilt"
    report, cell = asyncio.run(_run(json.dumps(task)))
    steps = report.steps
    assert len(steps) == 7
    assert report.ok
    assert [r.ok for r in steps] == [True] * 7
    assert [r.truth for r in steps] == [E1, E1, BOTH, BOTH, ON_F1, ON_F1, ON_F2]
    assert [r.recognised for r in steps if r.transition.endswith(("E/E", "E/F"))] == [
        "E/E",  # onto E1
        "E/F",  # off E1 against F1
        "E/F",  # F2, the second contact, while F1 is kept
    ]
    assert [r.unit for r in steps] == ["mm", "mm", "deg", "deg", "mm", "mm", "deg"]
    assert [r.skill for r in steps[1:4]] == ["move_keeping"] * 3  # blind: press, trigger, tilt
    onto_f2 = steps[6]
    assert onto_f2.overshoot is not None
    assert 0 < onto_f2.overshoot <= _overshoot_bound_deg(task["steps"][6])  # 1.13 deg
    tilted = [r.travel or 0.0 for r in steps if r.unit == "deg"]
    assert tilted[:2] == pytest.approx([6.95, 12.0])
    assert 6 < tilted[2] < 15  # stopped at F2, after its detection began
    b_rad = cell.plant.tilt_target_rad()  # RSI's B, what the drives were sent last
    assert b_rad == pytest.approx(math.radians(sum(tilted)), abs=math.radians(0.01))
