"""Convex obstacles with named primitives: boxes, wedges, pyramids and the paper's U-groove.

Every obstacle body is one or more convex parts. A primitive of a part is the set of its face
planes it lies on: one face (F), two faces meeting in an edge (E), three or more at a vertex (V).
Primitives are numbered per body and kind (``box.F3``, ``groove.E1``) so that they read like the
paper's task names; the groove gives its task primitives the names E1, E2, E3, F1, F2.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from dlod.contact import ObstaclePrimitive
from fakes.scene import ConvexPart, Points

Faces = tuple[tuple[int, ...], ...]


@dataclass(frozen=True)
class Part:
    """A convex polyhedron in the world frame, its faces counter-clockwise seen from outside."""

    body: str
    name: str
    vertices_w_m: Points
    faces: Faces
    box_half_m: tuple[float, float, float] | None = None  # set for axis-aligned boxes

    @cached_property
    def planes(self) -> tuple[Points, Points]:
        """Outward unit normals (f, 3) and offsets (f,): a surface point has n . x = d."""
        normals, offsets = [], []
        for face in self.faces:
            a, b, c = (self.vertices_w_m[j] for j in face[:3])
            normal = np.cross(b - a, c - a)
            normal /= np.linalg.norm(normal)
            normals.append(normal)
            offsets.append(float(normal @ a))
        return np.array(normals), np.array(offsets)

    def as_scene(self) -> ConvexPart:
        """The part as the fake camera draws it."""
        return ConvexPart(self.body, self.name, self.vertices_w_m, self.faces)


@dataclass(frozen=True)
class Obstacle:
    """A named body of convex parts, with a name for each of its primitives."""

    name: str
    parts: tuple[Part, ...]
    names: Mapping[tuple[str, frozenset[int]], str] = field(default_factory=dict)

    def primitive(self, part: Part, faces: frozenset[int]) -> tuple[ObstaclePrimitive, str]:
        """Kind and name (``E1``) of the primitive where these faces of the part meet: the one
        with the fewest faces among those on all of them (two faces that meet only in a vertex,
        or three of a pyramid's four at its apex, are that vertex)."""
        known = self._primitives.get((part.name, faces))
        if known is None:
            known = self._primitives[(part.name, faces)] = self._look_up(part, faces)
        return known

    @cached_property
    def _primitives(self) -> dict[tuple[str, frozenset[int]], tuple[ObstaclePrimitive, str]]:
        return {}  # what primitive() found, by part and faces

    def _look_up(self, part: Part, faces: frozenset[int]) -> tuple[ObstaclePrimitive, str]:
        on_all = [key for (name, key) in self.names if name == part.name and key >= faces]
        if not on_all:  # not on the part's surface; cannot happen for a contact
            raise ValueError(f"{self.name}.{part.name} has no primitive on faces {sorted(faces)}")
        key = min(on_all, key=lambda k: (len(k), sorted(k)))
        kind = (
            ObstaclePrimitive.F
            if len(key) == 1
            else ObstaclePrimitive.E
            if len(key) == 2
            else ObstaclePrimitive.V
        )
        return kind, self.names[(part.name, key)]


def box(name: str, centre_w_m: Iterable[float], half_m: Iterable[float]) -> Obstacle:
    """An axis-aligned box, its primitives numbered automatically."""
    part = _box_part(name, "box", np.asarray(list(centre_w_m)), np.asarray(list(half_m)))
    return _numbered(name, (part,))


def wedge(
    name: str,
    base_centre_w_m: Iterable[float],
    half_m: Iterable[float],
    ridge_offset_m: float = 0.0,
) -> Obstacle:
    """A triangular prism along y: base 2 hx by 2 hy, ridge 2 hz above the base's centre line
    shifted by ``ridge_offset_m`` in x (-hx: a right wedge with a vertical back face)."""
    cx, cy, cz = base_centre_w_m
    hx, hy, hz = half_m
    rx = cx + ridge_offset_m
    vertices = np.array(
        [
            [cx - hx, cy - hy, cz],
            [cx + hx, cy - hy, cz],
            [rx, cy - hy, cz + 2 * hz],
            [cx - hx, cy + hy, cz],
            [cx + hx, cy + hy, cz],
            [rx, cy + hy, cz + 2 * hz],
        ]
    )
    return convex(name, vertices, "wedge")


def bent_ridge(
    name: str,
    base_centre_w_m: Iterable[float],
    half_m: Iterable[float],
    bend_y_m: float,
    drop_m: float,
) -> Obstacle:
    """A wedge whose ridge (along y, 2 hz above the base's centre line) bends down at
    ``bend_y_m`` from the middle and reaches the +y end ``drop_m`` lower: at the bend a vertex,
    beyond it a descending edge."""
    cx, cy, cz = base_centre_w_m
    hx, hy, hz = half_m
    vertices = np.array(
        [
            [cx - hx, cy - hy, cz],
            [cx + hx, cy - hy, cz],
            [cx + hx, cy + hy, cz],
            [cx - hx, cy + hy, cz],
            [cx, cy - hy, cz + 2 * hz],
            [cx, cy + bend_y_m, cz + 2 * hz],
            [cx, cy + hy, cz + 2 * hz - drop_m],
        ]
    )
    return convex(name, vertices, "ridge")


def convex(name: str, vertices_w_m: Points, kind: str = "hull") -> Obstacle:
    """The convex hull of the vertices as one part called ``kind``, its primitives numbered."""
    vertices = np.asarray(vertices_w_m, dtype=float)
    return _numbered(name, (Part(name, kind, vertices, hull_faces(vertices)),))


def hull_faces(vertices: Points, tolerance_m: float = 1e-9) -> Faces:
    """The faces of the convex hull of a few vertices (all of them corners), each wound
    counter-clockwise seen from outside.

    By brute force over vertex triples: for the dozen corners of an obstacle this is simpler
    than a general hull algorithm and, unlike a triangulating one, gives whole polygonal faces.
    """
    planes: list[tuple[Points, float]] = []
    count = len(vertices)
    for i in range(count):
        for j in range(i + 1, count):
            for k in range(j + 1, count):
                normal = np.cross(vertices[j] - vertices[i], vertices[k] - vertices[i])
                if np.linalg.norm(normal) < tolerance_m:
                    continue
                normal = normal / np.linalg.norm(normal)
                side = (vertices - vertices[i]) @ normal
                if side.max() > tolerance_m:
                    normal, side = -normal, -side
                if side.max() <= tolerance_m and not any(
                    np.allclose(normal, n) and abs(normal @ vertices[i] - d) < tolerance_m
                    for n, d in planes
                ):
                    planes.append((normal, float(normal @ vertices[i])))
    return tuple(_face_on_plane(vertices, n, d, tolerance_m) for n, d in planes)


def _face_on_plane(
    vertices: Points, normal: Points, offset: float, tolerance_m: float
) -> tuple[int, ...]:
    on = np.flatnonzero(np.abs(vertices @ normal - offset) < tolerance_m)
    centre = vertices[on].mean(axis=0)
    u = vertices[on[0]] - centre
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    angles = [math.atan2(float((p - centre) @ v), float((p - centre) @ u)) for p in vertices[on]]
    return tuple(int(on[a]) for a in np.argsort(angles))


def pyramid(
    name: str,
    base_centre_w_m: Iterable[float],
    half_base_m: float,
    height_m: float,
    apex_offset_m: tuple[float, float] = (0.0, 0.0),
) -> Obstacle:
    """A square pyramid standing on its base, apex up (shifted by ``apex_offset_m`` in x, y
    from above the base's centre): its apex is a vertex for E/V."""
    cx, cy, cz = base_centre_w_m
    h = half_base_m
    ax, ay = cx + apex_offset_m[0], cy + apex_offset_m[1]
    vertices = np.array(
        [
            [cx - h, cy - h, cz],
            [cx + h, cy - h, cz],
            [cx + h, cy + h, cz],
            [cx - h, cy + h, cz],
            [ax, ay, cz + height_m],
        ]
    )
    return convex(name, vertices, "pyramid")


def _box_part(body: str, name: str, centre: Points, half: Points) -> Part:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    vertices = centre + signs * half
    # vertex j = 4 (x > 0) + 2 (y > 0) + (z > 0)
    faces: Faces = (
        (0, 1, 3, 2),  # -x
        (4, 6, 7, 5),  # +x
        (0, 4, 5, 1),  # -y
        (2, 3, 7, 6),  # +y
        (0, 2, 6, 4),  # -z
        (1, 5, 7, 3),  # +z
    )
    return Part(body, name, vertices, faces, (float(half[0]), float(half[1]), float(half[2])))


def _numbered(
    body: str,
    parts: tuple[Part, ...],
    fixed: Mapping[tuple[str, frozenset[int]], str] | None = None,
) -> Obstacle:
    """Name every primitive: the fixed names first, then F, E and V numbered upwards."""
    names = dict(fixed or {})
    taken = set(names.values())
    counters = {"F": 0, "E": 0, "V": 0}

    def next_name(kind: str) -> str:
        while True:
            counters[kind] += 1
            candidate = f"{kind}{counters[kind]}"
            if candidate not in taken:
                taken.add(candidate)
                return candidate

    for part in parts:
        for key in _primitives(part):
            if (part.name, key) not in names:
                kind = "F" if len(key) == 1 else "E" if len(key) == 2 else "V"
                names[(part.name, key)] = next_name(kind)
    return Obstacle(body, parts, names)


def _primitives(part: Part) -> list[frozenset[int]]:
    """Faces, then edges (faces sharing two vertices), then vertices (faces sharing one)."""
    by_vertex: dict[int, set[int]] = {}
    for f, face in enumerate(part.faces):
        for v in face:
            by_vertex.setdefault(v, set()).add(f)
    faces = [frozenset({f}) for f in range(len(part.faces))]
    edges = sorted(
        {
            frozenset({f, g})
            for f in range(len(part.faces))
            for g in range(f + 1, len(part.faces))
            if len(set(part.faces[f]) & set(part.faces[g])) >= 2
        },
        key=sorted,
    )
    vertices = [frozenset(by_vertex[v]) for v in sorted(by_vertex)]
    return faces + edges + vertices


@dataclass(frozen=True)
class GrooveGeometry:
    """The U-groove of the paper's task (section 2.3): two walls on a base plate, along an axis.

    The axis runs along world x turned by ``yaw_deg`` about the vertical (counter-clockwise seen
    from above). In the groove's own frame (x along the axis, y to its left) the near wall stands
    at y < 0 and the far wall at y > 0, with the channel, ``width_m`` wide, between them.
    ``centre_w_m`` is the middle of the channel floor (the top of the base plate). The groove task
    (``fakes/scenarios/groove.py``) turns it so that the hose crosses it obliquely.
    ``inclination_deg`` tilts the whole groove about its left through ``centre_w_m``: its axis
    falls by that angle towards the +x end of the groove frame (0: level).
    """

    centre_w_m: tuple[float, float, float] = (0.20, 0.0, 0.0)  # top of the base plate, mid-channel
    length_m: float = 0.20
    width_m: float = 0.016  # the 6 mm hose has 5 mm on either side
    wall_height_m: float = 0.012
    wall_thickness_m: float = 0.006
    base_thickness_m: float = 0.010
    yaw_deg: float = 0.0
    inclination_deg: float = 0.0


def groove(name: str = "groove", geometry: GrooveGeometry | None = None) -> Obstacle:
    """The U-groove: base plate and two walls (convex boxes), with the task's E1, E2, E3, F1, F2.

    In the groove's frame, E1 is the top edge of the near wall (y < 0) on the channel side, E2
    the same edge of the far wall, E3 the top outer edge of the near wall (away from the
    channel); F1 is the near wall's inner face (towards the channel), F2 the channel floor (the
    base plate's top face, between the walls). Turned by ``yaw_deg``, the boxes are convex
    meshes; along world x (and level) they stay MuJoCo boxes.
    """
    g = geometry or GrooveGeometry()
    centre = np.asarray(g.centre_w_m, dtype=float)
    yaw = math.radians(g.yaw_deg)
    half_length = g.length_m / 2
    outer = g.width_m / 2 + g.wall_thickness_m
    wall_y = g.width_m / 2 + g.wall_thickness_m / 2
    half_wall = (half_length, g.wall_thickness_m / 2, g.wall_height_m / 2)
    # (part, centre in the groove frame, half-sizes)
    boxes = (
        ("base", (0.0, 0.0, -g.base_thickness_m / 2), (half_length, outer, g.base_thickness_m / 2)),
        ("near_wall", (0.0, -wall_y, g.wall_height_m / 2), half_wall),
        ("far_wall", (0.0, wall_y, g.wall_height_m / 2), half_wall),
    )
    parts = tuple(
        _turned_box_part(name, part, centre + _turn(np.asarray(offset), yaw), np.asarray(half), yaw)
        for part, offset, half in boxes
    )
    if g.inclination_deg:
        left = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
        down = math.radians(g.inclination_deg)
        parts = tuple(_inclined(part, centre, left, down) for part in parts)
    # box faces: 0 -x, 1 +x, 2 -y, 3 +y, 4 -z, 5 +z (in the groove frame)
    fixed = {
        ("near_wall", frozenset({3, 5})): "E1",
        ("far_wall", frozenset({2, 5})): "E2",
        ("near_wall", frozenset({2, 5})): "E3",
        ("near_wall", frozenset({3})): "F1",
        ("base", frozenset({5})): "F2",
    }
    return _numbered(name, parts, fixed)


def _turn(vector: Points, yaw: float) -> Points:
    """The vector turned by ``yaw`` (rad) about the vertical."""
    c, s = math.cos(yaw), math.sin(yaw)
    turned: Points = np.array(
        [c * vector[0] - s * vector[1], s * vector[0] + c * vector[1], vector[2]]
    )
    return turned


def _inclined(part: Part, pivot: Points, axis: Points, angle: float) -> Part:
    """The part turned by ``angle`` (rad) about the horizontal unit ``axis`` through ``pivot``
    (right-handed: about the groove's left, a positive angle lowers its +x end); a convex mesh."""
    c, s = math.cos(angle), math.sin(angle)
    relative = part.vertices_w_m - pivot
    turned = relative * c + np.cross(axis, relative) * s + np.outer(relative @ axis, axis) * (1 - c)
    return Part(part.body, part.name, pivot + turned, part.faces)


def _turned_box_part(body: str, name: str, centre: Points, half: Points, yaw: float) -> Part:
    """A box turned by ``yaw`` about the vertical, its vertices and faces numbered as
    :func:`_box_part` numbers them in the box's own frame (an axis-aligned box when not turned)."""
    if yaw == 0.0:
        return _box_part(body, name, centre, half)
    box = _box_part(body, name, np.zeros(3), half)
    vertices = np.array([centre + _turn(v, yaw) for v in box.vertices_w_m])
    return Part(body, name, vertices, box.faces)
