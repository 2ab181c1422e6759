"""The pinhole camera of the fake: intrinsics, pose and OpenCV's projection with lens distortion.

Camera frame C is OpenCV's: x right, y down, z along the optical axis; metres. A world point
maps to ``X_c = R(rvec_cw) X_w + tvec_cw_m`` and then to pixels (u = column, v = row) through
``cv2.projectPoints``, so distortion follows OpenCV's model exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np
from numpy.typing import NDArray

from fakes.scene import Points

Vector3 = tuple[float, float, float]
PixelPoints = NDArray[np.float64]  # (n, 2): u (column), v (row)

NEAR_M = 0.01
"""Geometry closer to the camera centre than this (along the optical axis) is not drawn."""


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics (pixels) and pose (world to camera) of a stationary camera.

    Defaults: 640 x 480, fx = fy = 900 px (a 39 degree horizontal field, like an 8 mm lens on a
    1/3" sensor), principal point at the image centre, no distortion, identity pose.
    """

    width_px: int = 640
    height_px: int = 480
    fx_px: float = 900.0
    fy_px: float = 900.0
    cx_px: float = 319.5
    cy_px: float = 239.5
    distortion: tuple[float, ...] = ()  # OpenCV order (k1, k2, p1, p2[, k3, ...]); () = none
    rvec_cw: Vector3 = (0.0, 0.0, 0.0)  # Rodrigues vector of R, world to camera
    tvec_cw_m: Vector3 = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.width_px <= 0 or self.height_px <= 0 or self.fx_px <= 0 or self.fy_px <= 0:
            raise ValueError(f"image size and focal lengths must be positive: {self}")
        if len(self.distortion) not in (0, 4, 5, 8, 12, 14):
            raise ValueError(f"OpenCV takes 4, 5, 8, 12 or 14 distortion coefficients, not {self}")

    def looking_at(
        self,
        eye_w_m: Sequence[float],
        target_w_m: Sequence[float],
        up_w: Sequence[float] = (0.0, 0.0, 1.0),
    ) -> PinholeCamera:
        """This camera moved to ``eye_w_m``, looking at ``target_w_m``, image up towards up_w."""
        eye = np.asarray(eye_w_m, dtype=np.float64)
        z_c = _unit(np.asarray(target_w_m, dtype=np.float64) - eye)
        x_c = np.cross(z_c, np.asarray(up_w, dtype=np.float64))
        if np.linalg.norm(x_c) < 1e-9:
            raise ValueError("the viewing direction is parallel to up_w")
        x_c = _unit(x_c)
        rotation_cw = np.stack([x_c, np.cross(z_c, x_c), z_c])
        rvec, _ = cv2.Rodrigues(rotation_cw)
        return replace(self, rvec_cw=_vector3(rvec), tvec_cw_m=_vector3(-rotation_cw @ eye))

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in pixels, the order OpenCV's size arguments take."""
        return self.width_px, self.height_px

    @property
    def matrix(self) -> NDArray[np.float64]:
        """The 3 x 3 intrinsic matrix K."""
        return np.array(
            [[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]]
        )

    @property
    def rotation_cw(self) -> NDArray[np.float64]:
        """R, world to camera."""
        rotation, _ = cv2.Rodrigues(np.asarray(self.rvec_cw, dtype=np.float64))
        return np.asarray(rotation, dtype=np.float64)

    @property
    def centre_w_m(self) -> NDArray[np.float64]:
        """The camera centre (projection centre) in the world frame."""
        return -self.rotation_cw.T @ np.asarray(self.tvec_cw_m, dtype=np.float64)

    def to_camera(self, points_w_m: Points) -> Points:
        """World points (n, 3) in the camera frame C."""
        points = np.asarray(points_w_m, dtype=np.float64).reshape(-1, 3)
        return points @ self.rotation_cw.T + np.asarray(self.tvec_cw_m, dtype=np.float64)

    def project(self, points_w_m: Points) -> PixelPoints:
        """Pixel coordinates (n, 2) of world points; meaningless for points behind the camera."""
        return self.project_camera(self.to_camera(points_w_m))

    def project_camera(self, points_c_m: Points) -> PixelPoints:
        """Pixel coordinates (n, 2) of points given in the camera frame C."""
        points = np.asarray(points_c_m, dtype=np.float64).reshape(-1, 1, 3)
        if len(points) == 0:
            return np.zeros((0, 2))
        pixels, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), self.matrix, self._dist())
        return np.asarray(pixels, dtype=np.float64).reshape(-1, 2)

    def normalised_rays(self) -> NDArray[np.float32]:
        """Undistorted (x/z, y/z) of the points each pixel sees: (height, width, 2)."""
        u, v = np.meshgrid(np.arange(self.width_px), np.arange(self.height_px))
        pixels = np.stack([u, v], axis=-1).reshape(-1, 1, 2).astype(np.float64)
        if self.distortion:
            rays = cv2.undistortPoints(
                pixels, self.matrix, self._dist(), criteria=_UNDISTORT_CRITERIA
            )
        else:
            rays = (pixels - [self.cx_px, self.cy_px]) / [self.fx_px, self.fy_px]
        return np.asarray(rays, dtype=np.float32).reshape(self.height_px, self.width_px, 2)

    def _dist(self) -> NDArray[np.float64]:
        return np.asarray(self.distortion, dtype=np.float64)


_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-9)


def _unit(vector: NDArray[np.float64]) -> NDArray[np.float64]:
    norm = float(np.linalg.norm(vector))
    if norm == 0.0:
        raise ValueError("eye and target coincide")
    return vector / norm


def _vector3(values: object) -> Vector3:
    x, y, z = (float(value) for value in np.asarray(values, dtype=np.float64).reshape(3))
    return x, y, z
