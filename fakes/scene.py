"""What the plant shows the fake devices: geometry of one instant, in the world frame.

The plant (``fakes.plant``) produces these; the fake camera renders them and the fake F/T sensor
and robot read the wrench and drive the flange through plain callables, so each fake can be
tested without MuJoCo.

World frame W: x and y horizontal, z up, metres. The robot base frame B of the RSI link is W
scaled to millimetres (``tcp_base_mm = 1000 * position_w_m``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Points = NDArray[np.float64]


@dataclass(frozen=True)
class ConvexPart:
    """One convex piece of an obstacle body (a groove is three boxes), as a closed polyhedron."""

    body: str  # the obstacle body, e.g. "groove"; primitives are named within it ("groove.E1")
    part: str  # the piece within the body, e.g. "left_wall"
    vertices_w_m: Points  # (n, 3)
    faces: tuple[tuple[int, ...], ...]  # vertex indices, counter-clockwise seen from outside


@dataclass(frozen=True)
class SceneSnapshot:
    """The cell at one instant."""

    time_s: float
    dlo_centreline_w_m: Points  # (n, 3), from the gripped end to the free end
    dlo_radius_m: float  # half the visible thickness (for a strip, half its width)
    parts: tuple[ConvexPart, ...]
    flange_w_m: Points  # (3,) position of the robot flange
