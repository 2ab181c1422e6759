"""The groove task: the U-groove's named primitives, and the task's contact sequence."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from dlod.contact import ObstaclePrimitive
from fakes.plant.materials import HOSE
from fakes.plant.obstacles import GrooveGeometry, Obstacle, Part, groove
from fakes.plant.truth import PLANE_TOLERANCE_M
from fakes.scenarios.groove import (
    EXPECTED,
    GrooveLayout,
    clearance,
    groove_geometry,
    groove_task,
)
from fakes.scenarios.scenario import ScenarioRun, rest, run
from fakes.scene import Points


@pytest.fixture(scope="module")
def task_run() -> ScenarioRun:
    return run(groove_task())


def test_the_task_produces_its_sequence(task_run):
    settled = [truth.contacts for truth in task_run.settled()]
    assert task_run.follows(EXPECTED), [sorted(map(str, s)) for s in settled]
    assert [len(s) for s in settled] == [0, 1, 2, 1]  # E1, then E1 and E3, then E3 alone


def test_scenario_follows_accepts_the_task(task_run):
    assert task_run.follows(task_run.scenario.expected)


def test_the_task_is_a_short_slow_press(task_run):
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


@pytest.mark.parametrize("geometry", GEOMETRIES, ids=["along-x", "turned", "task"])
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


@pytest.mark.parametrize("geometry", GEOMETRIES, ids=["along-x", "turned", "task"])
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
