"""The control loop on the simulated cell: moves, safety stops, cancellation, lost devices."""

from __future__ import annotations

import asyncio
import json
import math
from pathlib import Path

import pytest

from dlod.control.loop import ControlLoop, Outcome, TickContext
from dlod.control.safety import ControlConfig
from dlod.control.trajectory import LinearMove, Move, Phase, TiltMove
from dlod.skills.runner import TaskRunner
from dlod.skills.task_file import parse_task
from fakes.scenarios.catalog import scenarios
from fakes.sim import SimCell

DOWN = LinearMove(direction=(0, 0, -1), speed_mm_s=4, accel_mm_s2=20, max_travel_mm=8)


class MoveOnce:
    """The simplest skill: one move, done at standstill."""

    name = "move once"

    def __init__(self, move: Move) -> None:
        self.move = move
        self.ticks = 0

    def begin(self, context: TickContext) -> None:
        context.sampler.start(self.move)

    def step(self, context: TickContext) -> Outcome | None:
        self.ticks += 1
        if context.sampler.phase is Phase.DONE:
            return Outcome(True, "moved")
        return None


def loop_on(cell: SimCell, **limits: object) -> ControlLoop:
    return cell.control_loop(ControlConfig.model_validate(limits))


@pytest.fixture(scope="module")
def scenario():
    return scenarios()["end-onto-face"]  # the wire's end is pressed onto a face after ~2 mm


async def test_a_tilt_turns_the_simulated_tool_about_its_pivot():
    cell = SimCell(scenarios()["groove-insertion-tilt"])  # a plant with a tilt joint
    tilt = TiltMove(angle_deg=3, pivot_mm=(100, 0, -40), speed_deg_s=2, accel_deg_s2=20)
    assert (await loop_on(cell).run(MoveOnce(tilt))).ok
    # the servos interpolate the last robot cycle's 0.0014 deg of braking still
    assert cell.plant.tilt_target_rad() == pytest.approx(math.radians(3.0), abs=3e-5)
    assert cell.tcp_offset_mm == pytest.approx(tilt.tcp_mm(3.0), abs=1e-9)  # round the pivot
    assert cell.tcp_offset_mm[2] > 5.0  # nose down about a point ahead and below: up


async def test_a_move_runs_to_its_end_at_the_control_rate(scenario):
    cell = SimCell(scenario)
    loop = loop_on(cell)
    skill = MoveOnce(DOWN)
    outcome = await loop.run(skill)
    assert outcome.ok
    assert cell.tcp_offset_mm == pytest.approx((0.0, 0.0, -8.0), abs=1e-6)
    duration_s = DOWN.profile(0.0).end_s
    assert skill.ticks == pytest.approx(duration_s / 0.01, abs=2)
    stats = loop.stats()
    assert stats.cycle.count == skill.ticks
    assert stats.clock.overruns == 0
    assert [str(change.truth.state) for change in cell.truth][:2] == ["N", "V/F"]


async def test_a_force_limit_stops_the_robot_with_a_ramp(scenario):
    cell = SimCell(scenario)
    # the pressed end's moment is about 2e-3 N·m, the noise 4e-5 (the force is lost in noise)
    loop = loop_on(cell, max_moment_nm=0.001)
    outcome = await loop.run(MoveOnce(DOWN))
    assert not outcome.ok
    assert outcome.trip is not None
    assert outcome.trip.limit == "max_moment_nm"
    assert outcome.reason.startswith("safety stop: max_moment_nm")
    assert cell.sampler.phase is Phase.DONE
    assert 1.0 < -cell.tcp_offset_mm[2] < 8.0  # stopped after the contact, before the end
    truth = cell.truth_at(outcome.trip.t_s)
    assert str(truth.state) == "V/F"


async def test_a_sensor_gone_silent_is_a_safety_stop(scenario):
    cell = SimCell(scenario)
    loop = loop_on(cell)

    def cut(context: TickContext) -> None:
        if context.now_s > 0.5:
            cell.silence("ft")

    loop.add_listener(cut)
    outcome = await loop.run(MoveOnce(DOWN))
    assert outcome.trip is not None
    assert outcome.trip.limit == "ft_max_age_s"
    assert 0.5 < outcome.trip.t_s < 0.6
    assert cell.sampler.phase is Phase.DONE


async def test_cancelling_a_run_stops_the_robot_before_it_ends(scenario):
    cell = SimCell(scenario)
    loop = loop_on(cell)
    later = asyncio.Event()
    loop.add_listener(lambda context: later.set() if context.now_s >= 0.8 else None)
    run = asyncio.ensure_future(loop.run(MoveOnce(DOWN)))
    await later.wait()
    run.cancel()
    with pytest.raises(asyncio.CancelledError):
        await run
    assert cell.sampler.phase is Phase.DONE
    assert 1.0 < -cell.tcp_offset_mm[2] < 4.0  # 0.8 s at up to 4 mm/s, and the ramp
    assert cell.sampler.speed == 0.0


async def test_a_task_step_that_would_leave_the_workspace_is_refused_and_reported(scenario):
    task = json.loads((Path(__file__).parents[1] / "examples/tasks/retreat.json").read_text())
    task["steps"][0]["max_travel_mm"] = 80  # up 80 mm: the box allows 50 above the start
    cell = SimCell(scenario)
    loop = loop_on(cell, workspace_min_mm=(-50, -50, -50), workspace_max_mm=(50, 50, 50))
    report = await TaskRunner(loop, material="wire").run(parse_task(json.dumps(task)).model)
    (result,) = report.steps
    assert not result.ok
    assert result.reason.startswith("refused: control: the move would take z to 80.0 mm")
    assert cell.tcp_offset_mm == (0.0, 0.0, 0.0)  # nothing moved


async def test_the_simulated_camera_feeds_vision_features_at_its_frame_rate():
    cell = SimCell(scenarios()["arch-onto-ceiling"], camera=True)
    loop = loop_on(cell)
    up = LinearMove(direction=(0, 0, 1), speed_mm_s=2, accel_mm_s2=20, max_travel_mm=2)
    assert (await loop.run(MoveOnce(up))).ok
    series = loop.stream.series("vision.p_v")
    assert len(series) == pytest.approx(cell.now_s() / 0.04, abs=2)  # 25 frames a second
    assert series.valid.all()  # one hose, seen whole
    assert series.value[-1] < series.value[0] - 1.0  # its free end rose in the image (v down)
    assert "camera" in cell.ages_s(cell.now_s())
