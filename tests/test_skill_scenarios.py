"""Skills on the simulated cell, in simulated time: each scenario's transitions as guarded moves
(fakes.scenarios.tasks) that stop at them, recognised from the F/T sensor alone.

The scenarios listed here are those a task of guarded moves follows to the end with the F/T
table of ``dlod/contact/ft_table.py``: the recognised state of every step is the ground truth
at its end (a ``move_keeping``'s, the state it kept, having recognised nothing). ``docs/skills.md``
has the table of all 23 and says why the others fail.

The overshoot bound: a guarded move stops at ``t_detect``; the detectors put the change at
``t_change``; from there the gripper goes on at its cruise speed v until the stop ramp begins,
then brakes at the stop deceleration a. So overshoot <= v (t_detect - t_change) + v² / 2a, and
t_detect - t_change is at most the F/T recogniser's wait: its detectors' latency (k + ε + 1
ticks) plus the grouping window, 0.56 s with the derived settings, plus two ticks (the group
is judged at the first tick after it closes, and the travel at the change is the travel at the
last tick before it).
"""

from __future__ import annotations

import asyncio

import pytest

from dlod.control.safety import ControlConfig
from dlod.skills.recognition import FT_DETECTION, RecognitionConfig
from dlod.skills.runner import StepResult
from fakes.scenarios.catalog import scenarios
from fakes.scenarios.skills import SkillRun, run_skills

FOLLOWED = (
    "end-onto-face",
    "end-off-face",
    "body-onto-ridge",
    "body-off-ridge",
    "ridge-runs-out-at-end",
    "body-slides-off-ridge-end",
    "arch-onto-ceiling",
    "arch-off-ceiling",
    "arch-onto-ceiling-edge",
    "end-slides-over-front",  # these two only with the servos interpolating (fakes.sim.SimCell)
    "ridge-runs-out-onto-face",
)
TICK_S = 0.01


@pytest.mark.parametrize("name", FOLLOWED)
def test_a_task_of_guarded_moves_recognises_every_transition_of_the_scenario(name):
    _assert_followed(asyncio.run(run_skills(scenarios()[name])))


def _assert_followed(run: SkillRun) -> None:
    scenario = run.scenario
    report = run.report
    assert report.ok, report.table()
    assert run.recognised == run.expected
    assert [r.truth for r in report.steps] == run.expected
    steps = run.task["steps"]
    assert isinstance(steps, list)
    stop_decel = ControlConfig().stop_decel_mm_s2
    wait_s = FT_DETECTION[scenario.material.name].latency_s + RecognitionConfig().group_window_s
    for result, step in zip(report.steps, steps, strict=True):
        if step["skill"] == "retreat":
            continue  # a retreat goes its whole way
        assert result.travel is not None
        if step["skill"] == "move_keeping":  # it went its whole way and saw no transition
            assert result.recognised is None
            assert result.overshoot is None
            assert result.travel == pytest.approx(step["distance_mm"], abs=1e-6)
            continue
        assert result.travel < step["max_travel_mm"]  # it stopped at the transition
        speed = step["speed_mm_s"]
        assert result.overshoot is not None
        bound = speed * (wait_s + 2 * TICK_S) + speed**2 / (2 * stop_decel)
        assert 0 < result.overshoot <= bound, (result.overshoot, bound)


def test_the_press_on_reproduces_the_scenarios_depth():
    # end-off-face presses 8 mm: the guarded move stops short, the move_keeping goes on
    run = asyncio.run(run_skills(scenarios()["end-off-face"]))
    first, press, _lift = run.report.steps
    assert first.travel is not None
    assert press.travel is not None
    assert first.travel < 5.0  # stopped about 2.3 mm past the touch, 2 mm down
    assert first.travel + press.travel == pytest.approx(8.0, abs=0.2)


def test_the_evidence_of_a_step_holds_the_events_and_the_features_at_the_transition():
    run = asyncio.run(run_skills(scenarios()["arch-onto-ceiling"]))
    result, _press = run.report.steps
    assert result.events  # e.g. "ft.M_abs L(0, 0, 1, 1) at 2.24 s"
    assert all(e.startswith("ft.") for e in result.events)
    assert result.truth_at_change in ("N", "E/F")  # the detectors' change, near the touch


def test_evidence_that_fits_no_successor_stops_the_move():
    # at the groove's 1 mm/s the first contact's |M| bends too gently: L(0,0,0,1), no row of N
    run = asyncio.run(run_skills(scenarios()["groove-insertion"]))
    (first,) = run.report.steps
    assert not first.ok
    assert first.reason.startswith("unexpected: ")
    steps = run.task["steps"]
    assert isinstance(steps, list)
    assert first.travel is not None
    assert first.travel < steps[0]["max_travel_mm"]  # stopped, not run to its end
    assert run.cell.sampler.speed == 0.0


def test_a_transition_seen_while_keeping_a_state_stops_the_move():
    # pressing on against the pyramid's side face bends |M| like E/F -> E/E does
    run = asyncio.run(run_skills(scenarios()["arch-over-point"]))
    *_, press = run.report.steps
    assert press.skill == "move_keeping"
    assert not press.ok
    assert press.reason.startswith("E/F not kept: ")
    steps = run.task["steps"]
    assert isinstance(steps, list)
    assert press.travel is not None
    assert press.travel < steps[press.index]["distance_mm"]
    assert press.truth == "E/F"  # a false transition: the contact held
    assert run.cell.sampler.speed == 0.0


def test_a_step_that_recognised_other_than_the_truth_says_so():
    def result(recognised: str, truth: str) -> StepResult:
        return StepResult(
            0, "step 1", "establish_contact", "N -> E/F", "E/F", True, "", recognised, truth
        )

    assert "truth E/block.E2 (not E/F)" in result("E/F", "E/block.E2").line()
    assert "(not" not in result("E/F", "E/block.F5").line()
    assert not result("E/E", "E/groove.E1 & E/groove.E3").wrong  # a double contact: no state
