"""A frame with its workpiece, base points and features drawn on it (OpenCV only).

::

    picture = draw_features(frame, features, mask)  # BGR, the frame's width, a legend below
    cv2.imwrite("features.png", picture)

The mask is tinted, the base points are white dots (as in the paper's Figure 7), the gripped end
a green square, the free end ``p`` a red disc with the tangent ``g`` as an arrow, the end-point
line of ``a`` dashed; the legend lists l, a, p, g, the curvature and Table 2's u, n.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from dlod.features.vision.features import VisionFeatures
from dlod.features.vision.segmentation import Grey, Image

MASK_BGR = (255, 160, 0)
LINE_BGR = (0, 220, 255)
GRIPPED_BGR = (0, 200, 0)
FREE_BGR = (0, 0, 255)
TEXT_BGR = (20, 20, 20)
REFUSED_BGR = (0, 0, 200)
LEGEND_PX = 92  # height of the legend under the frame
SCALE = 2  # drawn at twice the size, so thin lines and small dots stay legible


def draw_features(
    image: Image, features: VisionFeatures, mask: Grey | None = None, title: str = ""
) -> Image:
    """A new BGR picture: the frame (scaled by SCALE) with the features, and a legend below."""
    colour = image if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    canvas = np.asarray(
        cv2.resize(colour, None, fx=SCALE, fy=SCALE, interpolation=cv2.INTER_NEAREST), np.uint8
    )
    if mask is not None and mask.any():
        big = cv2.resize(mask, None, fx=SCALE, fy=SCALE, interpolation=cv2.INTER_NEAREST) > 0
        canvas[big] = (0.55 * canvas[big] + 0.45 * np.array(MASK_BGR)).astype(np.uint8)
    if features.valid:
        _draw_curve(canvas, features)
    legend = np.full((LEGEND_PX * SCALE, canvas.shape[1], 3), 255, np.uint8)
    for row, text in enumerate(_legend(features, title)):
        colour_row = TEXT_BGR if features.valid or (row == 0 and title) else REFUSED_BGR
        origin = (8 * SCALE, (18 + 21 * row) * SCALE)
        cv2.putText(legend, text, origin, cv2.FONT_HERSHEY_SIMPLEX, 0.45 * SCALE, colour_row, 2)
    return np.concatenate([canvas, legend], axis=0)


def _draw_curve(canvas: Image, features: VisionFeatures) -> None:
    points = features.base_points * SCALE
    grip = np.asarray(features.gripped_end_px) * SCALE
    free = np.asarray(features.p) * SCALE
    _dashed(canvas, grip, free, (90, 90, 90))
    cv2.polylines(canvas, [_pixels(points)], False, LINE_BGR, 2, cv2.LINE_AA)
    for point in points:
        cv2.circle(canvas, _point(point), 4, (0, 0, 0), -1, cv2.LINE_AA)
        cv2.circle(canvas, _point(point), 3, (255, 255, 255), -1, cv2.LINE_AA)
    corner = np.rint(grip).astype(int)
    cv2.rectangle(canvas, tuple(corner - 7), tuple(corner + 7), GRIPPED_BGR, 3)
    tangent = free + 60 * np.array([math.cos(features.g), math.sin(features.g)])
    cv2.arrowedLine(canvas, _point(free), _point(tangent), FREE_BGR, 3, cv2.LINE_AA, tipLength=0.25)
    cv2.circle(canvas, _point(free), 7, FREE_BGR, -1, cv2.LINE_AA)


def _legend(features: VisionFeatures, title: str) -> list[str]:
    lines = [title] if title else []
    if not features.valid:
        return [*lines, features.status.value, features.reason]
    return [
        *lines,
        f"{len(features.base_points)} base points, width {features.width_px:.1f} px, floor "
        f"{features.threshold:.0f} grey levels",
        f"l = {features.l:.1f} px   a = n = {math.degrees(features.a):.1f} deg   "
        f"p = ({features.p[0]:.1f}, {features.p[1]:.1f})   g = {math.degrees(features.g):.1f} deg",
        f"curvature: max {features.curvature_max * 1000:.2f}, sum u = "
        f"{features.curvature_sum * 1000:.2f} (1/1000 px)",
    ]


def _dashed(
    canvas: Image, start: np.ndarray, end: np.ndarray, colour: tuple[int, int, int]
) -> None:
    length = float(np.hypot(*(end - start)))
    dashes = max(1, int(length // 16))
    for k in range(dashes):
        a = start + (end - start) * (k / dashes)
        b = start + (end - start) * ((k + 0.5) / dashes)
        cv2.line(canvas, _point(a), _point(b), colour, 2, cv2.LINE_AA)


def _pixels(points: np.ndarray) -> NDArray[np.int32]:
    pixels: NDArray[np.int32] = np.rint(points).astype(np.int32).reshape(-1, 1, 2)
    return pixels


def _point(point: np.ndarray) -> tuple[int, int]:
    return round(float(point[0])), round(float(point[1]))
