"""The features of a workpiece's base points (section 4.2.1 of the paper) and Table 2's four.

Image coordinates: u is the column (to the right), v the row (down), in pixels; angles are in
radians in (-pi, pi], measured from the +u axis towards +v (clockwise as the image is shown).

- ``l`` (:attr:`VisionFeatures.length_px`): the sum of the lines between the base points.
- ``a`` (:attr:`~VisionFeatures.angle_rad`): the angle of the line from the gripped end to the
  free end.
- ``p`` (:attr:`~VisionFeatures.free_end_px`): the free end, the centre of its end cap (half a
  width inside the tip of the silhouette).
- ``g`` (:attr:`~VisionFeatures.tangent_rad`): the tangent angle at the free end, the direction
  of the centre line over its last ``tangent_px``.
- Curvature per base point, the discretisation of the curvature of a regular plane curve the
  paper takes from [27] (its typeset formula lost its primes):

  .. math::  k_i = \\frac{u'_i v''_i - v'_i u''_i}{(u'^2_i + v'^2_i)^{3/2}}

  with central differences over the base points, ``u'_i = (u_{i+1} - u_{i-1}) / 2`` and
  ``u''_i = u_{i+1} - 2 u_i + u_{i-1}`` (and so for v). The base points are equally spaced
  along the curve, so the parameter step cancels and ``k`` is in 1/px; positive where the curve
  turns from +u towards +v. The two end points have no neighbour on one side; they take the
  value of their neighbour. The maximum curvature is the largest ``|k_i|``, the sum of
  curvatures the sum of the signed ``k_i`` (times the spacing, it is the curve's total turning).

Table 2 names four features: curvature ``u`` (here the sum of curvatures), end point ``p``,
tangent angle in the end point ``g``, and angle between the end points ``n``, which is the
paper's ``a``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from dlod.features.vision.border import Points, point_back_along

NAN = math.nan
NO_POINTS = np.zeros((0, 2))
NO_VALUES = np.zeros(0)


class VisionStatus(enum.Enum):
    """Whether a frame gave one workpiece's curve, and if not why."""

    OK = "ok"  # one workpiece, its curve and features
    NO_REFERENCE = "no reference"  # the stationary camera has no image of the empty cell yet
    NO_WORKPIECE = "no workpiece"  # nothing in the image differs from the background
    SEVERAL_PIECES = "several pieces"  # more than one workpiece, or one cut in two by an obstacle
    CROSSES_ITSELF = "crosses itself"  # the workpiece encloses background: a loop or a crossing
    NOT_A_DLO = "not a DLO"  # a piece with no two ends of a linear object
    LEAVES_IMAGE = "leaves the image"  # it reaches the image border away from the gripper
    NO_GRIPPED_END = "no gripped end"  # neither end is in the configured gripper region


@dataclass(frozen=True, eq=False)
class VisionFeatures:
    """One frame's workpiece curve and features; NaN and empty arrays when not ``valid``."""

    status: VisionStatus
    reason: str = ""  # what was found, for the log ("2 pieces of 3807 and 412 px: ...")
    base_points: Points = field(default_factory=NO_POINTS.copy)  # (N, 2) u, v, px, gripped first
    curvature: NDArray[np.float64] = field(default_factory=NO_VALUES.copy)  # (N,) 1/px
    length_px: float = NAN  # l: sum of the lines between the base points
    angle_rad: float = NAN  # a: gripped end to free end against +u
    free_end_px: tuple[float, float] = (NAN, NAN)  # p = (u, v)
    gripped_end_px: tuple[float, float] = (NAN, NAN)
    tangent_rad: float = NAN  # g: direction of the curve into the free end against +u
    curvature_max: float = NAN  # largest |k|, 1/px
    curvature_sum: float = NAN  # sum of the signed k, 1/px
    width_px: float = NAN  # the workpiece's width
    pieces: int = 0  # pieces of the difference image above min_area_px
    threshold: float = NAN  # the binarisation floor used, grey levels

    @property
    def valid(self) -> bool:
        """True when the frame showed exactly one workpiece whose curve was found."""
        return self.status is VisionStatus.OK

    @property
    def l(self) -> float:  # noqa: E743 - the paper's name
        """The paper's l: pixel length."""
        return self.length_px

    @property
    def a(self) -> float:
        """The paper's a: angle of the end-point line."""
        return self.angle_rad

    @property
    def p(self) -> tuple[float, float]:
        """The paper's p (Table 2's end point): the free end (u, v)."""
        return self.free_end_px

    @property
    def g(self) -> float:
        """The paper's g (Table 2's tangent angle in the end point)."""
        return self.tangent_rad

    @property
    def u(self) -> float:
        """Table 2's curvature u: the sum of curvatures."""
        return self.curvature_sum

    @property
    def n(self) -> float:
        """Table 2's angle between the end points n: the paper's a."""
        return self.angle_rad

    def scalars(self) -> dict[str, float]:
        """The 1-D features a detector takes, by name (NaN when not valid)."""
        return {
            "l": self.length_px,
            "a": self.angle_rad,
            "p_u": self.free_end_px[0],
            "p_v": self.free_end_px[1],
            "g": self.tangent_rad,
            "u": self.curvature_sum,
            "n": self.angle_rad,
            "curvature_max": self.curvature_max,
            "curvature_sum": self.curvature_sum,
        }


def curvature(points: Points) -> NDArray[np.float64]:
    """The discrete curvature at each of equally spaced points (see the module), 1/px."""
    count = len(points)
    if count < 3:
        return np.zeros(count)
    u, v = points[:, 0], points[:, 1]
    du, dv = (u[2:] - u[:-2]) / 2, (v[2:] - v[:-2]) / 2
    ddu, ddv = u[2:] - 2 * u[1:-1] + u[:-2], v[2:] - 2 * v[1:-1] + v[:-2]
    speed = np.maximum(du**2 + dv**2, 1e-12) ** 1.5
    inner = (du * ddv - dv * ddu) / speed
    return np.concatenate([inner[:1], inner, inner[-1:]])


def measure(
    base: Points,
    line: Points,
    tangent_px: float,
    *,
    width_px: float = NAN,
    pieces: int = 1,
    threshold: float = NAN,
) -> VisionFeatures:
    """The features of base points (gripped end first) and the dense centre line they lie on."""
    steps = np.diff(base, axis=0)
    length = float(np.hypot(*steps.T).sum())
    grip, free = base[0], base[-1]
    chord = free - grip
    into_end = free - point_back_along(line, tangent_px)
    k = curvature(base)
    return VisionFeatures(
        status=VisionStatus.OK,
        base_points=base,
        curvature=k,
        length_px=length,
        angle_rad=math.atan2(chord[1], chord[0]),
        free_end_px=(float(free[0]), float(free[1])),
        gripped_end_px=(float(grip[0]), float(grip[1])),
        tangent_rad=math.atan2(into_end[1], into_end[0]),
        curvature_max=float(np.abs(k).max()),
        curvature_sum=float(k.sum()),
        width_px=width_px,
        pieces=pieces,
        threshold=threshold,
    )
