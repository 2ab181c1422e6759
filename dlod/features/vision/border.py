"""From the workpiece's border to its centre line and base points (no thinning).

The paper follows one border line of the workpiece and collects base points along it. The border
here is the closed outer border that Suzuki's border following (``cv2.findContours``) traces
pixel by pixel around the segmented workpiece; it is cut into its two border lines at the two
tips, and the two lines are paired into the centre line:

1. **Tips.** Where a border turns back on itself, its points ``k`` steps before and after lie
   close together (a chord shorter than the width) and the turn is convex; along a side they are
   ``2k`` apart. ``k`` is a little more than the width. The smallest such chord is one tip, the
   smallest at least a quarter of the border away the other. The inner side of a hairpin bend
   turns the other way and is never taken for a tip.
2. **Border lines.** The border from tip to tip one way and the other way, both running from
   the first tip to the second (8-connected border pixels, 1 to 1.4 px apart).
3. **Centre line.** Every third point of the longer line is paired with its nearest point on
   the other line within a window around the proportional position (pairs never run
   backwards), and the pair's mid-point is a centre-line point. The nearest point across a
   bend is the radial one, so the mid-points follow the centre of bends. Mid-points within half
   a width of a tip lie on the end cap; they are replaced by the end point, half a width
   inside the tip along the line. For a wire one or two pixels wide both border lines run over
   the same pixels and the centre line is that chain of pixels.
4. **Checks.** Border lines of very different length, a median gap unlike the piece's width
   (its area over its length), or pairs that part by more than twice the width over more than
   a width mean the outline is not one DLO's (a crossing, a branch, two DLOs touching): it is
   refused, never averaged into a curve. A DLO folded onto itself looks like one twice as
   wide; ``expected_width_px`` (in the pipeline) tells them apart.
5. **Base points** lie on the (smoothed) centre line at equal Manhattan distance along it,
   ``spacing_px``, the last one at the end of the line.

Pairing both border lines is the refinement over following one of them: a point on one border
line is half a width off the centre line, which the features of a thick hose would carry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

Points = NDArray[np.float64]  # (n, 2): u, v

SMOOTHING_SAMPLES = 2.0  # Gaussian sigma along the centre line, in samples (a sample is 2-4 px)
WINDOW_MARGIN_PX = 3  # pairing window beyond the border lines' length difference and width
PAIR_STRIDE = 3  # every third border point is paired: a centre-line point every 2-4 px
MIN_SIDE_RATIO = 0.5  # the shorter border line between the tips is at least this long a part
BRANCH_MARGIN_PX = 3  # the border lines may part by twice the width and this (pixel noise)


class NotACurveError(Exception):
    """The border has no two ends of a linear object (a blob, a ring, a speck)."""


@dataclass(frozen=True, eq=False)
class CentreLine:
    """The centre line of a workpiece from its border, from one end to the other."""

    points_px: Points  # (m, 2) about one pixel apart, ends included
    tips_px: Points  # (2, 2) where the border turns back, in the line's order
    width_px: float  # median distance between the border lines (outer edges: + 1 px)


def centre_line(contour: NDArray[np.int32], width_hint_px: float) -> CentreLine:
    """The centre line of a workpiece with this outer border ((n, 2), in order).

    :raises NotACurveError: the border is too short, or has no two tips.
    """
    border = contour.astype(np.float64)
    n = len(border)
    if n < 8:
        raise NotACurveError(f"a border of {n} pixels is a speck")
    k = min(max(2, math.ceil(width_hint_px) + 2), n // 4)
    first, second = _tips(border, k)
    side_a = _cyclic(border, first, second)
    side_b = _cyclic(border, second, first)[::-1]
    if len(side_a) < len(side_b):
        side_a, side_b = side_b, side_a
    if len(side_b) < MIN_SIDE_RATIO * len(side_a):
        raise NotACurveError(
            f"the border lines between the ends are {len(side_a)} and {len(side_b)} px long: "
            "the ends are not a DLO's two tips"
        )
    middle, gaps = _pair(side_a, side_b, width_hint_px)
    inner = gaps[len(gaps) // 4 : max(len(gaps) * 3 // 4, len(gaps) // 4 + 1)]
    width = float(np.partition(inner, len(inner) // 2)[len(inner) // 2])  # the median
    _check_parallel(gaps, width, width_hint_px - 1.0)
    tips = border[[first, second]]
    points = _with_ends(middle, tips, width / 2)
    return CentreLine(_smooth(points), tips, width + 1.0)


def base_points(line: Points, spacing_px: float) -> Points:
    """Points at equal Manhattan distance along ``line``, its first and last point included.

    A remainder shorter than a quarter of the spacing joins the last interval, so the last
    interval is between 0.25 and 1.25 spacings long.
    """
    steps = np.abs(np.diff(line, axis=0)).sum(axis=1)
    along = np.concatenate([[0.0], np.cumsum(steps)])
    total = float(along[-1])
    marks = np.arange(0.0, total, spacing_px)
    if len(marks) > 1 and total - marks[-1] < spacing_px / 4:
        marks = marks[:-1]
    marks = np.append(marks, total)
    return np.stack([np.interp(marks, along, line[:, 0]), np.interp(marks, along, line[:, 1])], 1)


def point_back_along(line: Points, distance_px: float) -> Points:
    """The point ``distance_px`` (Euclidean, along the line) before the line's last point."""
    steps = np.hypot(*np.diff(line, axis=0).T)
    along = np.concatenate([[0.0], np.cumsum(steps)])
    at = max(float(along[-1]) - distance_px, 0.0)
    return np.array([np.interp(at, along, line[:, 0]), np.interp(at, along, line[:, 1])])


def _tips(border: Points, k: int) -> tuple[int, int]:
    """Indices of the two tips: the shortest convex chords over ``2k`` border steps."""
    n = len(border)
    ring = np.concatenate([border[-k:], border, border[:k]])
    incoming, outgoing = border - ring[:n], ring[2 * k :] - border
    chord = np.hypot(*(incoming + outgoing).T)
    turn = incoming[:, 0] * outgoing[:, 1] - incoming[:, 1] * outgoing[:, 0]
    turn *= _orientation(border)
    score = np.where(turn >= -0.5 * k, chord, np.inf)  # concave (inner side of a bend): no tip
    first = int(np.argmin(score))
    offset = np.abs(np.arange(n) - first)
    score[np.minimum(offset, n - offset) < n // 4] = np.inf
    second = int(np.argmin(score))
    if max(chord[first], score[second]) >= 2 * k - 1:  # no turn back, or only one
        raise NotACurveError("the border has no two ends that turn back")
    return first, second


def _orientation(border: Points) -> float:
    """+1 or -1: the sign of the border's enclosed area (the direction it runs round)."""
    u, v = border[:, 0], border[:, 1]
    twice_area = float(np.dot(u[:-1], v[1:]) - np.dot(v[:-1], u[1:]) + u[-1] * v[0] - v[-1] * u[0])
    return math.copysign(1.0, twice_area)


def _check_parallel(gaps: NDArray[np.float64], median: float, expected: float) -> None:
    """The border lines keep the distance the piece's width says (``expected``, between border
    pixel centres): where they part by more than twice that, something branches off."""
    if abs(median - expected) > 0.5 * expected + BRANCH_MARGIN_PX:
        raise NotACurveError(
            f"the border lines are {median:.0f} px apart where the piece is {expected:.0f} px "
            "wide: a crossing, a branch or two DLOs touching"
        )
    wide = gaps > 2 * max(expected, median) + BRANCH_MARGIN_PX
    stretch = int(wide.sum()) * PAIR_STRIDE  # about that many pixels of border
    if stretch > 2 * expected + BRANCH_MARGIN_PX:
        raise NotACurveError(
            f"the border lines part by up to {gaps.max():.0f} px (width {expected + 1:.0f} px) "
            f"over {stretch} px: a branch, a crossing or two DLOs touching"
        )


def _cyclic(border: Points, start: int, stop: int) -> Points:
    """The border from index ``start`` forwards to ``stop``, both included."""
    if stop >= start:
        return border[start : stop + 1]
    return np.concatenate([border[start:], border[: stop + 1]])


def _pair(long: Points, short: Points, width_px: float) -> tuple[Points, NDArray[np.float64]]:
    """Mid-points of every PAIR_STRIDE-th point of ``long`` (and its last) and its nearest point
    on ``short``, searched around the proportional position; and the pairs' gaps."""
    n_long, n_short = len(long), len(short)
    window = math.ceil(n_long - n_short + 2 * width_px) + WINDOW_MARGIN_PX
    picked = np.arange(0, n_long + PAIR_STRIDE - 1, PAIR_STRIDE)
    picked[-1] = n_long - 1
    centre = np.rint(picked * ((n_short - 1) / max(n_long - 1, 1))).astype(np.intp)
    points = long[picked]
    partner = short[np.maximum.accumulate(_nearest(points, short, centre, window))]
    return (points + partner) / 2, np.hypot(*(points - partner).T)


def _nearest(
    points: Points, line: Points, around: NDArray[np.intp], window: int
) -> NDArray[np.intp]:
    """For each point, the index of the nearest point of ``line`` within ``around +- window``."""
    candidates = np.clip(around[:, None] + np.arange(-window, window + 1), 0, len(line) - 1)
    du = line[:, 0][candidates] - points[:, :1]
    dv = line[:, 1][candidates] - points[:, 1:]
    best = np.argmin(du * du + dv * dv, axis=1)
    nearest: NDArray[np.intp] = np.take_along_axis(candidates, best[:, None], axis=1)[:, 0]
    return nearest


def _with_ends(middle: Points, tips: Points, half_width: float) -> Points:
    """The mid-points without the end caps, with the end points half a width inside the tips.

    Mid-points closer to a tip than half a width and a pixel lie on its end cap. The end point
    is half a width from the tip towards the first mid-point a width and two pixels in (the
    axis of the end). Only the first and last few mid-points are looked at: the caps are there.
    """
    look = min(len(middle), math.ceil(4 * half_width) + 16)
    head, tail = middle[:look], middle[::-1][:look]
    from_first = np.hypot(head[:, 0] - tips[0, 0], head[:, 1] - tips[0, 1])
    from_second = np.hypot(tail[:, 0] - tips[1, 0], tail[:, 1] - tips[1, 1])
    start = _first_above(from_first, half_width + 1.0)
    stop = len(middle) - _first_above(from_second, half_width + 1.0)
    if start >= stop:
        raise NotACurveError("the border lines meet everywhere: no centre line between the tips")
    axis = 2 * half_width + 2
    first = _towards(tips[0], head[min(_first_above(from_first, axis), look - 1)], half_width)
    last = _towards(tips[1], tail[min(_first_above(from_second, axis), look - 1)], half_width)
    return np.concatenate([first[None], middle[start:stop], last[None]])


def _first_above(values: NDArray[np.float64], limit: float) -> int:
    """Index of the first value above ``limit`` (len if none)."""
    above = values > limit
    index = int(np.argmax(above))
    return index if above[index] else len(values)


def _towards(tip: Points, point: Points, distance: float) -> Points:
    """The point ``distance`` from ``tip`` towards ``point``."""
    direction = point - tip
    norm = math.hypot(direction[0], direction[1])
    return tip + direction * (distance / norm) if norm > 0 else tip.copy()


def _smooth(points: Points) -> Points:
    """A Gaussian along the line (sigma SMOOTHING_SAMPLES samples); the two end points stay."""
    if len(points) < 5:
        return points
    size = 2 * math.ceil(3 * SMOOTHING_SAMPLES) + 1
    column = np.ascontiguousarray(points).reshape(-1, 1, 2)
    smooth = cv2.GaussianBlur(
        column, (1, size), 0, sigmaY=SMOOTHING_SAMPLES, borderType=cv2.BORDER_REPLICATE
    )
    smooth = np.asarray(smooth, np.float64).reshape(-1, 2)
    smooth[0], smooth[-1] = points[0], points[-1]
    return smooth
