"""A small scene for trying the fake camera without the plant: a hose swaying above a box."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from fakes.camera.model import PinholeCamera
from fakes.scene import ConvexPart, SceneSnapshot

HOSE_RADIUS_M = 0.003  # the paper's polyurethane hose, 6 mm outer diameter
HOSE_LENGTH_M = 0.3

# A cube's corners are indexed by bits (x, y, z) = (i & 1, i >> 1 & 1, i >> 2 & 1); each face
# lists them counter-clockwise seen from outside.
_BOX_FACES = ((0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5))


def box_part(
    body: str, part: str, centre_w_m: Sequence[float], size_m: Sequence[float]
) -> ConvexPart:
    """An axis-aligned box as a closed convex polyhedron."""
    corners = np.array([[i & 1, i >> 1 & 1, i >> 2 & 1] for i in range(8)], dtype=np.float64)
    vertices = np.asarray(centre_w_m) + (corners - 0.5) * np.asarray(size_m)
    return ConvexPart(body, part, vertices, _BOX_FACES)


def demo_camera() -> PinholeCamera:
    """The default 640 x 480 camera, in front of and above the box, looking down at 30 degrees."""
    return PinholeCamera().looking_at(eye_w_m=(0.03, -0.5, 0.36), target_w_m=(0.0, 0.0, 0.08))


def demo_scene(time_s: float, points: int = 31) -> SceneSnapshot:
    """The hose gripped at its left end, sagging to the right above a box and swaying slowly."""
    s = np.linspace(0.0, 1.0, points)
    sway_m = 0.03 * math.sin(2 * math.pi * time_s / 4.0)
    bend = 0.55 * s**2
    x = -0.15 + HOSE_LENGTH_M * np.cumsum(np.gradient(s) * np.cos(bend))
    z = 0.17 - HOSE_LENGTH_M * np.cumsum(np.gradient(s) * np.sin(bend))
    centreline = np.stack([x, sway_m * s**2, z], axis=1)
    box = box_part("box", "box", (0.07, 0.0, 0.035), (0.12, 0.09, 0.07))
    return SceneSnapshot(
        time_s=time_s,
        dlo_centreline_w_m=centreline,
        dlo_radius_m=HOSE_RADIUS_M,
        parts=(box,),
        flange_w_m=centreline[0] + np.array([0.0, 0.0, 0.05]),
    )
