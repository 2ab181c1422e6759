"""Fixed images of the fake camera: the table surface behind the scene, and the lens and lamp gain.

Both are procedural and depend only on the image size, the parameters and the seed.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from fakes.camera.raster import Bgr, Image

_OCTAVES = ((64, 0.55), (16, 0.3), (4, 0.15))  # (cell size in px, weight) of the mottling
_SPECKS_PER_MEGAPIXEL = 150  # small dark marks such as those on the real table photograph


def table_texture(width_px: int, height_px: int, albedo: Bgr, contrast: float, seed: int) -> Image:
    """A matte table top: mottled albedo (relative std ``contrast``), a faint tint, dark specks."""
    rng = np.random.default_rng([seed, 1])
    size = (width_px, height_px)
    mottle = _fractal_noise(rng, size)
    tint = np.stack([_fractal_noise(rng, size) for _ in range(3)], axis=-1)
    grain = rng.standard_normal((height_px, width_px)).astype(np.float32)
    relative = 1.0 + contrast * (mottle + 0.3 * grain)[..., None] + 0.15 * contrast * tint
    texture = relative * np.asarray(albedo, dtype=np.float32)
    return texture * _specks(rng, size)[..., None]


def gain_map(width_px: int, height_px: int, vignetting: float, gradient: float, seed: int) -> Image:
    """Relative exposure per pixel: lens vignetting times a lamp's linear fall-off, mean near 1.

    ``vignetting`` is the loss in the corners; ``gradient`` the difference in gain between two
    opposite image edges, along a direction chosen by the seed.
    """
    u, v = np.meshgrid(
        np.arange(width_px, dtype=np.float32), np.arange(height_px, dtype=np.float32)
    )
    du, dv = u - (width_px - 1) / 2, v - (height_px - 1) / 2
    corner2 = ((width_px - 1) / 2) ** 2 + ((height_px - 1) / 2) ** 2
    lens = 1.0 - vignetting * (du**2 + dv**2) / corner2
    angle = np.random.default_rng([seed, 2]).uniform(0.0, 2.0 * math.pi)
    lamp = 1.0 + gradient * (math.cos(angle) * du / width_px + math.sin(angle) * dv / height_px)
    return (lens * lamp).astype(np.float32)


def _fractal_noise(rng: np.random.Generator, size: tuple[int, int]) -> Image:
    """Smooth noise of unit standard deviation, the sum of a few octaves."""
    width, height = size
    total = np.zeros((height, width), np.float32)
    for cell_px, weight in _OCTAVES:
        shape = (height // cell_px + 2, width // cell_px + 2)
        coarse = rng.standard_normal(shape).astype(np.float32)
        big = cv2.resize(
            coarse, (shape[1] * cell_px, shape[0] * cell_px), interpolation=cv2.INTER_CUBIC
        )
        total += weight * big[:height, :width]
    return np.asarray((total - total.mean()) / max(float(total.std()), 1e-6), dtype=np.float32)


def _specks(rng: np.random.Generator, size: tuple[int, int]) -> Image:
    """Multiplicative darkening by small round marks (1 elsewhere)."""
    width, height = size
    layer = np.zeros((height, width), np.float32)
    count = round(_SPECKS_PER_MEGAPIXEL * width * height / 1e6)
    for _ in range(count):
        centre = (int(rng.integers(width)), int(rng.integers(height)))
        radius = int(rng.integers(1, 3))
        cv2.circle(layer, centre, radius, float(rng.uniform(0.1, 0.4)), -1, cv2.LINE_AA)
    return 1.0 - cv2.GaussianBlur(layer, (0, 0), 0.8)
