"""The groove task: the U-groove's named primitives, and the task's contact sequence."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from dlod.contact import ObstaclePrimitive
from fakes.plant.materials import HOSE
from fakes.plant.obstacles import GrooveGeometry, Obstacle, Part, groove
from fakes.plant.truth import PLANE_TOLERANCE_M, GroundTruth
from fakes.scenarios.groove import (
    EXPECTED,
    PAPER_SEQUENCE,
    TILT_LAYOUT,
    TRIGGER_EXPECTED,
    GrooveLayout,
    clearance,
    groove_geometry,
    groove_task,
    trigger_task,
)
from fakes.scenarios.scenario import ScenarioRun, rest, run
from fakes.scene import Points


@pytest.fixture(scope="module")
def task_run() -> ScenarioRun:
    return run(trigger_task())


@pytest.fixture(scope="module")
def tilt_run() -> ScenarioRun:
    return run(groove_task())


def _contacts(truth: GroundTruth) -> list[str]:
    return sorted(str(c) for c in truth.contacts)


def test_the_tilting_task_follows_the_papers_whole_sequence(tilt_run):
    assert EXPECTED == PAPER_SEQUENCE
    settled = [_contacts(truth) for truth in tilt_run.settled()]
    assert tilt_run.follows(PAPER_SEQUENCE), settled
    assert tilt_run.follows(tilt_run.scenario.expected)
    # each state of the paper as a contact set of its own, in order: no other set lasts
    assert settled == [
        [],
        ["E/groove.E1"],
        ["E/groove.E1", "E/groove.E3"],
        ["E/groove.F1", "V/groove.F2"],  # off E1 against F1, its end down on the floor
        ["E/groove.F1", "E/groove.F2"],
    ]


def test_each_transition_comes_during_its_move(tilt_run):
    """E1 during the move down, E3 during the tilt about E1, F1 during the move down after
    the tilt about the point behind E1, F2 during the last tilt (the module docstring)."""
    ends = np.cumsum([move.duration_s() for move in tilt_run.scenario.moves])
    lasting = {_name_of(truth): t for t, truth in _lasting(tilt_run)}
    assert 0.0 < lasting["E/groove.E1"] < ends[0]
    assert ends[0] < lasting["E/groove.E1,E/groove.E3"] < ends[1]
    assert ends[2] < lasting["E/groove.F1,V/groove.F2"] < ends[3]
    assert ends[3] < lasting["E/groove.F1,E/groove.F2"] < ends[4]


def _name_of(truth: GroundTruth) -> str:
    return ",".join(_contacts(truth))


def _lasting(result: ScenarioRun) -> list[tuple[float, GroundTruth]]:
    """(start, contacts) of the sets that lasted the settled dwell, first time each."""
    end = float(result.wrench[-1, 0])
    times = [t for t, _ in result.changes] + [end]
    found: list[tuple[float, GroundTruth]] = []
    for j, (t, truth) in enumerate(result.changes):
        if times[j + 1] - t >= 0.05 and all(truth != seen for _, seen in found):
            found.append((t, truth))
    return found


def test_the_tilting_task_needs_the_tilt_joint_and_nothing_else():
    scenario = groove_task()
    assert (scenario.name, scenario.row, scenario.material) == (
        "groove-insertion-tilt",
        "task",
        HOSE,
    )
    assert scenario.tilt_joint
    assert not scenario.yaw_joint
    assert scenario.config().tilt_axis == (0.0, 1.0, 0.0)
    assert sum(move.tilt_deg for move in scenario.moves) == pytest.approx(29.8)


def test_the_tilting_tasks_groove_is_inclined_and_crossed_from_the_channel():
    geometry = groove_geometry(TILT_LAYOUT)
    assert geometry.inclination_deg == 4.0
    assert geometry.yaw_deg > 0
    at = rest(HOSE, TILT_LAYOUT.pitch_deg)
    obstacle = groove("groove", geometry)
    gaps = {part.name: clearance(part, at) for part in obstacle.parts}
    assert gaps["near_wall"] == pytest.approx(TILT_LAYOUT.gap_m, abs=5e-5)
    assert min(gaps["base"], gaps["far_wall"]) > 2 * TILT_LAYOUT.gap_m


def test_the_trigger_task_produces_its_sequence(task_run):
    settled = [truth.contacts for truth in task_run.settled()]
    assert task_run.follows(TRIGGER_EXPECTED), [sorted(map(str, s)) for s in settled]
    assert [len(s) for s in settled] == [0, 1, 2, 1]  # E1, then E1 and E3, then E3 alone


def test_scenario_follows_accepts_the_trigger_task(task_run):
    assert task_run.follows(task_run.scenario.expected)


def test_the_trigger_task_is_a_short_slow_press(task_run):
    scenario = task_run.scenario
    assert (scenario.name, scenario.row, scenario.material) == ("groove-insertion", "task", HOSE)
    assert task_run.wrench[-1, 0] < 25.0
    assert all(abs(move.offset_m[0]) + abs(move.offset_m[1]) == 0 for move in scenario.moves)


def test_the_hose_at_rest_clears_the_groove_and_is_nearest_to_e1():
    layout = GrooveLayout()
    at = rest(HOSE, layout.pitch_deg)
    obstacle = groove("groove", groove_geometry(layout))
    gaps = {part.name: clearance(part, at) for part in obstacle.parts}
    assert gaps["near_wall"] == pytest.approx(layout.gap_m, abs=5e-5)
    assert min(gaps["base"], gaps["far_wall"]) > 2 * layout.gap_m


def _frame(geometry: GrooveGeometry) -> tuple[Points, Points, Points]:
    """The groove's centre, its axis and its left (towards the far wall), world frame."""
    yaw = math.radians(geometry.yaw_deg)
    axis = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    left = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    return np.asarray(geometry.centre_w_m), axis, left


def _named(obstacle: Obstacle, name: str) -> tuple[Part, list[tuple[Points, float]]]:
    """The part a name belongs to and the (normal, offset) of the faces it lies on."""
    (part_name, faces) = next(key for key, value in obstacle.names.items() if value == name)
    part = next(p for p in obstacle.parts if p.name == part_name)
    normals, offsets = part.planes
    return part, [(normals[f], float(offsets[f])) for f in sorted(faces)]


GEOMETRIES = [GrooveGeometry(), GrooveGeometry(yaw_deg=-6.0), groove_geometry()]
IDS = ["along-x", "turned", "task"]


@pytest.mark.parametrize("geometry", GEOMETRIES, ids=IDS)
def test_the_named_primitives_are_where_the_docstring_says(geometry):
    obstacle = groove("groove", geometry)
    centre, _, left = _frame(geometry)
    up = np.array([0.0, 0.0, 1.0])
    inner, outer = geometry.width_m / 2, geometry.width_m / 2 + geometry.wall_thickness_m
    top = centre[2] + geometry.wall_height_m

    def plane(normal: Points, distance: float) -> tuple[Points, float]:
        """The plane with this outward normal at this signed distance from the centre."""
        return normal, float(normal @ centre + distance)

    expected = {
        "E1": ("near_wall", [plane(left, -inner), (up, top)]),  # channel side, top
        "E2": ("far_wall", [plane(-left, -inner), (up, top)]),
        "E3": ("near_wall", [plane(-left, outer), (up, top)]),  # away from the channel, top
        "F1": ("near_wall", [plane(left, -inner)]),  # faces the channel
        "F2": ("base", [(up, float(centre[2]))]),  # the channel floor
    }
    for name, (part_name, planes) in expected.items():
        part, faces = _named(obstacle, name)
        assert part.name == part_name, name
        assert len(faces) == len(planes), name
        for want_normal, want_offset in planes:
            assert any(
                np.allclose(normal, want_normal, atol=1e-9)
                and offset == pytest.approx(want_offset, abs=1e-9)
                for normal, offset in faces
            ), (name, want_normal)
    near = next(p for p in obstacle.parts if p.name == "near_wall")
    far = next(p for p in obstacle.parts if p.name == "far_wall")
    assert (
        (near.vertices_w_m.mean(axis=0) - centre) @ left
        < 0
        < (far.vertices_w_m.mean(axis=0) - centre) @ left
    )


@pytest.mark.parametrize("geometry", GEOMETRIES, ids=IDS)
def test_points_on_the_primitives_are_classified_by_their_names(geometry):
    obstacle = groove("groove", geometry)
    centre, axis, left = _frame(geometry)
    top = geometry.wall_height_m
    inner, outer = geometry.width_m / 2, geometry.width_m / 2 + geometry.wall_thickness_m
    along = 0.3 * geometry.length_m * axis  # away from the middle, well inside the ends
    points = {
        "E1": centre + along - inner * left + [0, 0, top],
        "E2": centre + along + inner * left + [0, 0, top],
        "E3": centre + along - outer * left + [0, 0, top],
        "F1": centre + along - inner * left + [0, 0, top / 2],
        "F2": centre + along,
    }
    for name, point in points.items():
        part, _ = _named(obstacle, name)
        normals, offsets = part.planes
        distance = normals @ point - offsets
        faces = frozenset(
            int(f) for f in np.flatnonzero(distance >= distance.max() - PLANE_TOLERANCE_M)
        )
        kind, label = obstacle.primitive(part, faces)
        assert label == name
        assert kind is (ObstaclePrimitive.F if name.startswith("F") else ObstaclePrimitive.E)


def test_an_inclined_groove_is_the_level_one_turned_about_its_left():
    level, inclined = GrooveGeometry(yaw_deg=6.0), GrooveGeometry(yaw_deg=6.0, inclination_deg=4.0)
    assert all(
        np.array_equal(a.vertices_w_m, b.vertices_w_m)
        for a, b in zip(
            groove("g", level).parts,
            groove("g", GrooveGeometry(yaw_deg=6.0, inclination_deg=0.0)).parts,
            strict=True,
        )
    )
    obstacle = groove("groove", inclined)
    _, axis, left = _frame(inclined)
    part, [(normal, _)] = _named(obstacle, "F2")
    down_the_axis = math.radians(4.0)
    assert normal == pytest.approx(
        np.array([0, 0, 1]) * math.cos(down_the_axis) + axis * math.sin(down_the_axis)
    )
    assert part.box_half_m is None  # a convex mesh
    centre = np.asarray(inclined.centre_w_m)
    for a, b in zip(groove("g", level).parts, obstacle.parts, strict=True):  # rigidly turned
        assert np.linalg.norm(a.vertices_w_m[0] - centre) == pytest.approx(
            np.linalg.norm(b.vertices_w_m[0] - centre)
        )
        assert (b.vertices_w_m - centre) @ left == pytest.approx((a.vertices_w_m - centre) @ left)
