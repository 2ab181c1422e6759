"""Frames of the fake camera: a scene snapshot seen through the pinhole model, with ground truth.

The pipeline of one frame: table texture, obstacle faces (z-buffer, Lambert per face), the DLO
as a shaded tube (z-tested against the obstacles), optical blur, exposure (lens vignetting, a
lamp's fall-off, slow drift of gain and offset with scene time), sensor noise (read noise plus
photon noise), 8-bit BGR. The reference frame is the same instant without the DLO, with its own
noise, as a second exposure of the empty cell would be. Everything depends only on the camera,
the config (with its seed) and the snapshot, scene time included.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import cv2
import numpy as np
from numpy.typing import NDArray

from fakes.camera.model import NEAR_M, PinholeCamera, PixelPoints, Vector3
from fakes.camera.raster import Bgr, Canvas, Image, Lighting, TubeLayer, draw_parts, draw_tube
from fakes.camera.texture import gain_map, table_texture
from fakes.scene import ConvexPart, SceneSnapshot

_DRIFT_RATIOS = (1.0, 2.37, 1.61)  # periods of the gain's two terms and of the offset, relative
_NOISE_IMAGES = 4  # noise images drawn once per renderer, each padded by _NOISE_PAD pixels
_NOISE_PAD = 64
_SUPERSAMPLING = 3  # obstacles are drawn on a 3 x 3 finer grid and averaged: anti-aliased edges


@dataclass(frozen=True)
class RenderConfig:
    """What the cell looks like and how the sensor records it; colours are BGR albedos, 0..255."""

    seed: int = 0
    dlo_bgr: Bgr = (105.0, 52.0, 16.0)  # a blue polyurethane hose
    obstacle_bgr: Bgr = (95.0, 140.0, 175.0)  # light wood
    table_bgr: Bgr = (168.0, 170.0, 166.0)  # a light grey table top
    towards_light_w: Vector3 = (0.3, -0.5, 1.0)  # direction to the lamp, world (normalised here)
    ambient: float = 0.4  # share of the albedo seen on faces turned away from the lamp
    specular: float = 0.15  # the tube's highlight, fraction of 255
    shininess: float = 24.0
    edge_darkening: float = 0.35  # the tube's brightness lost at its silhouette
    texture_contrast: float = 0.025  # relative std of the table's mottling
    vignetting: float = 0.2  # exposure lost in the image corners
    illumination_gradient: float = 0.2  # exposure difference between opposite image edges
    blur_sigma_px: float = 0.7  # Gaussian optical blur
    read_noise: float = 1.0  # grey levels, standard deviation
    shot_noise: float = 0.01  # photon noise: variance in grey levels^2 per grey level of signal
    gain_drift: float = 0.03  # relative amplitude of the slow exposure change
    offset_drift: float = 2.0  # grey levels, amplitude of the slow offset change
    drift_period_s: float = 60.0  # period of the fastest drift term

    def __post_init__(self) -> None:
        values = (self.blur_sigma_px, self.read_noise, self.shot_noise, self.gain_drift)
        if min(values) < 0 or self.offset_drift < 0 or self.drift_period_s <= 0:
            raise ValueError(f"blur, noise and drift must be >= 0, the period > 0: {self}")


@dataclass(frozen=True)
class Rendering:
    """One frame of the fake camera and its ground truth."""

    time_s: float  # scene time of the snapshot
    image_bgr: NDArray[np.uint8]  # (height, width, 3)
    mask: NDArray[np.uint8]  # (height, width): 255 where the DLO is seen, not hidden behind
    centreline_px: PixelPoints  # (n, 2) the snapshot's centre-line points projected; NaN behind
    centreline_visible: NDArray[np.bool_]  # (n,) in the image and not hidden by an obstacle
    expose_reference: Callable[[], NDArray[np.uint8]] = field(repr=False, compare=False)

    @cached_property
    def reference_bgr(self) -> NDArray[np.uint8]:
        """The same instant without the DLO, with its own sensor noise; exposed when first
        asked for (a stream has no use for it, and it costs a third of a frame)."""
        return self.expose_reference()


@dataclass(frozen=True)
class _Backdrop:
    """The cell without the DLO: it changes only when the obstacles move."""

    parts: tuple[ConvexPart, ...]
    radiance: Image  # (height, width, 3) before blur
    depth_m: Image  # (height, width) at the pixel centres, inf on the table
    exposed: Image  # blurred, times the gain map: the signal before drift and noise
    noise_sigma: Image  # the sensor noise's standard deviation for that signal


class Renderer:
    """Renders snapshots for one camera; keeps the fixed images and the obstacles between frames."""

    def __init__(self, camera: PinholeCamera, config: RenderConfig | None = None) -> None:
        self.camera = camera
        self.config = config = config or RenderConfig()
        width, height = camera.size
        self._table = table_texture(
            width, height, config.table_bgr, config.texture_contrast, config.seed
        )
        self._gain = gain_map(
            width, height, config.vignetting, config.illumination_gradient, config.seed
        )[..., None]
        light = np.asarray(config.towards_light_w, dtype=np.float64)
        self._lighting = Lighting(
            light / np.linalg.norm(light),
            config.ambient,
            config.specular,
            config.shininess,
            config.edge_darkening,
        )
        self._phases = np.random.default_rng([config.seed, 3]).uniform(0.0, 2 * math.pi, 3)
        self._backdrop: _Backdrop | None = None
        self._noise_images: list[Image] | None = None

    def render(self, scene: SceneSnapshot) -> Rendering:
        """The frame, the reference frame and the ground truth of one snapshot."""
        backdrop = self._backdrop_for(scene.parts)
        tube = draw_tube(
            self.camera,
            scene.dlo_centreline_w_m,
            scene.dlo_radius_m,
            self.config.dlo_bgr,
            self._lighting,
        )
        mask = np.zeros((self.camera.height_px, self.camera.width_px), np.uint8)
        image = self._expose(backdrop.exposed, backdrop.noise_sigma, scene.time_s, stream=0)
        if tube is not None:
            visible = tube.depth_m < backdrop.depth_m[tube.region]
            mask[tube.region][tube.inside & visible] = 255
            inner, signal, sigma = self._composite(backdrop, tube, visible)
            image[inner] = self._expose(signal, sigma, scene.time_s, stream=0, window=inner)
        centreline_px, centreline_visible = self._centreline(scene, backdrop)
        return Rendering(
            time_s=scene.time_s,
            image_bgr=image,
            mask=mask,
            centreline_px=centreline_px,
            centreline_visible=centreline_visible,
            expose_reference=functools.partial(
                self._expose, backdrop.exposed, backdrop.noise_sigma, scene.time_s, 1
            ),
        )

    def illumination(self, time_s: float) -> tuple[float, float]:
        """(gain, offset in grey levels) of the exposure at a scene time; the drift is bounded by
        1 +- gain_drift and +- offset_drift."""
        config = self.config
        angles = 2 * math.pi * time_s / (config.drift_period_s * np.asarray(_DRIFT_RATIOS))
        waves = np.sin(angles + self._phases)
        gain = 1.0 + config.gain_drift * (0.6 * waves[0] + 0.4 * waves[1])
        return float(gain), float(config.offset_drift * waves[2])

    def _backdrop_for(self, parts: tuple[ConvexPart, ...]) -> _Backdrop:
        backdrop = self._backdrop
        if backdrop is not None and _same_parts(backdrop.parts, parts):
            return backdrop
        radiance, depth = self._draw_obstacles(parts)
        exposed = self._blur(radiance) * self._gain
        backdrop = _Backdrop(parts, radiance, depth, exposed, self._noise_sigma(exposed))
        self._backdrop = backdrop
        return backdrop

    def _draw_obstacles(self, parts: tuple[ConvexPart, ...]) -> tuple[Image, Image]:
        """The table with the obstacles on it, anti-aliased, and the depth at pixel centres."""
        width, height = self.camera.size
        if not parts:
            return self._table.copy(), np.full((height, width), np.inf, np.float32)
        s = _SUPERSAMPLING
        canvas = Canvas.of(self.camera, self._table, s)
        draw_parts(canvas, parts, self.config.obstacle_bgr, self._lighting)
        radiance = _float32(
            cv2.resize(canvas.colour, (width, height), interpolation=cv2.INTER_AREA)
        )
        depth = np.ascontiguousarray(canvas.depth_m[s // 2 :: s, s // 2 :: s])
        return radiance, depth

    def _composite(
        self, backdrop: _Backdrop, tube: TubeLayer, visible: NDArray[np.bool_]
    ) -> tuple[tuple[slice, slice], Image, Image]:
        """Lay the tube over the backdrop and blur: the tube's neighbourhood, its signal and
        its noise level (the rest of the frame is the backdrop's)."""
        margin = self._blur_margin_px()
        rows, cols = tube.region
        outer = _grow(rows, cols, 2 * margin, backdrop.exposed.shape)
        inner = _grow(rows, cols, margin, backdrop.exposed.shape)
        patch = backdrop.radiance[outer].copy()
        in_patch = _inside(rows, cols, outer)
        alpha = (tube.coverage * visible)[..., None]
        patch[in_patch] = alpha * tube.colour + (1.0 - alpha) * patch[in_patch]
        exposed = self._blur(patch)[_inside(*inner, outer)] * self._gain[inner]
        return inner, exposed, self._noise_sigma(exposed)

    def _blur(self, radiance: Image) -> Image:
        sigma = self.config.blur_sigma_px
        return _float32(cv2.GaussianBlur(radiance, (0, 0), sigma)) if sigma > 0 else radiance.copy()

    def _blur_margin_px(self) -> int:
        sigma = self.config.blur_sigma_px
        return math.ceil(4 * sigma) + 1 if sigma > 0 else 0  # OpenCV's float kernel: 4 sigma

    def _noise_sigma(self, exposed: Image) -> Image:
        """Read noise plus photon noise for a signal (the drift's few percent are left out)."""
        config = self.config
        variance = config.read_noise**2 + config.shot_noise * np.maximum(exposed, 0.0)
        return np.sqrt(variance).astype(np.float32)

    def _expose(
        self,
        signal: Image,
        sigma: Image,
        time_s: float,
        stream: int,
        window: tuple[slice, slice] | None = None,
    ) -> NDArray[np.uint8]:
        """Drift, noise, rounding and saturation to 8-bit grey levels; ``window``: the signal
        is this part of the frame (and gets that part's noise)."""
        gain, offset = self.illumination(time_s)
        if self.config.read_noise > 0 or self.config.shot_noise > 0:
            width, height = self.camera.size
            noise = self._unit_noise((height, width, 3), time_s, stream)
            noise = (noise if window is None else noise[window]) * sigma
        else:
            noise = np.zeros_like(signal)
        frame = cv2.addWeighted(signal, gain, noise, 1.0, offset, dtype=cv2.CV_8U)
        return np.asarray(frame, dtype=np.uint8)

    def _unit_noise(self, shape: tuple[int, ...], time_s: float, stream: int) -> Image:
        """Standard normal noise of one exposure: a window at a random offset into one of a few
        noise images drawn once. Drawing 0.9 million normals took 3.6 ms, half of a frame; a
        window costs nothing, and two exposures share a pixel's noise only if they pick the
        same image and offset (1 in 16384)."""
        padded = (shape[0] + _NOISE_PAD, shape[1] + _NOISE_PAD, *shape[2:])
        if self._noise_images is None or self._noise_images[0].shape != padded:
            rng = np.random.default_rng([self.config.seed, 5])
            self._noise_images = [
                rng.standard_normal(padded, dtype=np.float32) for _ in range(_NOISE_IMAGES)
            ]
        pick = np.random.default_rng(self._noise_seed(time_s, stream))
        image, dy, dx = pick.integers((_NOISE_IMAGES, _NOISE_PAD, _NOISE_PAD))
        window: Image = self._noise_images[image][dy : dy + shape[0], dx : dx + shape[1]]
        return window

    def _noise_seed(self, time_s: float, stream: int) -> int:
        microseconds = round(time_s * 1e6) % (1 << 63)
        sequence = np.random.SeedSequence([self.config.seed, microseconds, stream])
        return int(sequence.generate_state(1)[0]) & 0x7FFFFFFF

    def _centreline(
        self, scene: SceneSnapshot, backdrop: _Backdrop
    ) -> tuple[PixelPoints, NDArray[np.bool_]]:
        points_c = self.camera.to_camera(scene.dlo_centreline_w_m)
        in_front = points_c[:, 2] > NEAR_M
        pixels = np.full((len(points_c), 2), np.nan)
        pixels[in_front] = self.camera.project_camera(points_c[in_front])
        u = np.rint(np.nan_to_num(pixels[:, 0], nan=-1.0)).astype(np.int64)
        v = np.rint(np.nan_to_num(pixels[:, 1], nan=-1.0)).astype(np.int64)
        width, height = self.camera.size
        visible = in_front & (u >= 0) & (u < width) & (v >= 0) & (v < height)
        hits = np.nonzero(visible)[0]
        visible[hits] = points_c[hits, 2] < backdrop.depth_m[v[hits], u[hits]]
        return pixels, visible


def _float32(image: cv2.typing.MatLike) -> Image:
    return np.asarray(image, dtype=np.float32)


def _same_parts(a: tuple[ConvexPart, ...], b: tuple[ConvexPart, ...]) -> bool:
    if a is b:
        return True
    return len(a) == len(b) and all(
        x.body == y.body
        and x.part == y.part
        and x.faces == y.faces
        and np.array_equal(x.vertices_w_m, y.vertices_w_m)
        for x, y in zip(a, b, strict=True)
    )


def _grow(rows: slice, cols: slice, margin: int, shape: tuple[int, ...]) -> tuple[slice, slice]:
    return (
        slice(max(rows.start - margin, 0), min(rows.stop + margin, shape[0])),
        slice(max(cols.start - margin, 0), min(cols.stop + margin, shape[1])),
    )


def _inside(rows: slice, cols: slice, outer: tuple[slice, slice]) -> tuple[slice, slice]:
    """The region (rows, cols) in the coordinates of the larger region ``outer``."""
    top, left = outer[0].start, outer[1].start
    return slice(rows.start - top, rows.stop - top), slice(cols.start - left, cols.stop - left)
