"""Every face, edge and vertex of an obstacle is named, and contacts map to the right one."""

from __future__ import annotations

from collections import Counter

import pytest

pytest.importorskip("mujoco")

from dlod.contact import ObstaclePrimitive
from fakes.plant.obstacles import Obstacle, box, pyramid, wedge


def _kinds(obstacle: Obstacle) -> Counter[str]:
    return Counter(name[0] for name in obstacle.names.values())


def test_a_box_has_six_faces_twelve_edges_eight_vertices():
    assert _kinds(box("box", (0, 0, 0), (0.1, 0.05, 0.02))) == {"F": 6, "E": 12, "V": 8}


def test_a_wedge_has_five_faces_nine_edges_six_vertices():
    assert _kinds(wedge("wedge", (0, 0, 0), (0.02, 0.05, 0.01))) == {"F": 5, "E": 9, "V": 6}


def test_a_pyramids_apex_is_one_vertex_on_all_four_side_faces():
    obstacle = pyramid("pyramid", (0, 0, 0), 0.05, 0.01, (0.01, 0.0))
    (part,) = obstacle.parts
    assert _kinds(obstacle) == {"F": 5, "E": 8, "V": 5}
    apex = max(range(len(part.vertices_w_m)), key=lambda v: part.vertices_w_m[v][2])
    sides = frozenset(f for f, face in enumerate(part.faces) if apex in face)
    assert len(sides) == 4
    kind, name = obstacle.primitive(part, sides)
    assert kind is ObstaclePrimitive.V
    for left_out in sides:  # a contact within tolerance of three of the four is the apex too
        assert obstacle.primitive(part, sides - {left_out}) == (kind, name)
    neighbours = {
        f: {g for g in sides if len(set(part.faces[f]) & set(part.faces[g])) == 2} for f in sides
    }
    face, *_ = sides
    (opposite,) = sides - neighbours[face] - {face}
    assert obstacle.primitive(part, frozenset({face, opposite})) == (kind, name)  # meet at the apex
