"""Rasterising the plant's geometry: obstacle faces into a z-buffer, the DLO as a shaded tube.

Colours are float32 BGR radiance on the 0..255 scale before exposure; depths are camera-frame z
in metres (``inf`` where nothing is drawn). Pixel (u, v) has its centre at integer coordinates,
as in OpenCV's projection.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from fakes.camera.model import NEAR_M, PinholeCamera
from fakes.scene import ConvexPart, Points

Image = NDArray[np.float32]
Bgr = tuple[float, float, float]

_SUBPIXEL_BITS = 4  # cv2.fillPoly's shift: polygon corners to 1/16 px
_DISTORTED_STEP_PX = 4.0  # under lens distortion, straight edges are drawn as pieces this long
_OUTSIDE = 1e6  # score offset that ranks pixels just off a capsule after any on one


@dataclass(frozen=True)
class Lighting:
    """One distant light plus ambient light, and the surface response."""

    towards_light_w: NDArray[np.float64]  # unit vector from the surface to the light, world
    ambient: float  # fraction of the albedo seen on faces turned away from the light
    specular: float  # peak of the tube's highlight, as a fraction of full scale (255)
    shininess: float  # Blinn-Phong exponent of the highlight
    edge_darkening: float  # tube brightness lost at its silhouette, fraction

    def lambert(self, normals_w: NDArray[np.float64]) -> NDArray[np.float64]:
        """Diffuse factor ambient + (1 - ambient) max(0, n . l) for unit normals (..., 3)."""
        cosine = np.clip(normals_w @ self.towards_light_w, 0.0, None)
        return self.ambient + (1.0 - self.ambient) * cosine


@dataclass(frozen=True)
class TubeLayer:
    """The DLO drawn into the region [v0:v0+h, u0:u0+w] of the image."""

    u0: int
    v0: int
    coverage: Image  # (h, w) fraction of each pixel the tube covers, anti-aliased
    inside: NDArray[np.bool_]  # (h, w) the pixel centre lies on the tube
    depth_m: Image  # (h, w) camera z of the tube surface seen, inf off the tube
    colour: Image  # (h, w, 3)

    @property
    def region(self) -> tuple[slice, slice]:
        """Row and column slices of the image this layer covers."""
        h, w = self.inside.shape
        return slice(self.v0, self.v0 + h), slice(self.u0, self.u0 + w)


def draw_parts(
    canvas: Canvas, parts: tuple[ConvexPart, ...], albedo: Bgr, lighting: Lighting
) -> None:
    """Draw the front faces of the parts, Lambert-shaded per face, into the canvas."""
    camera = canvas.camera
    centre_w = camera.centre_w_m
    rotation_cw = camera.rotation_cw
    for part in parts:
        vertices_c = camera.to_camera(part.vertices_w_m)
        for face in part.faces:
            corners_w = part.vertices_w_m[list(face)]
            normal_w = _face_normal(corners_w)
            if float(np.dot(corners_w.mean(axis=0) - centre_w, normal_w)) >= 0.0:
                continue  # back face
            shade = np.asarray(albedo) * float(lighting.lambert(normal_w))
            corners_c = _clip_near(vertices_c[list(face)])
            if len(corners_c) >= 3:
                _fill_face(camera, corners_c, rotation_cw @ normal_w, shade, canvas)


def draw_tube(
    camera: PinholeCamera,
    centreline_w_m: Points,
    radius_m: float,
    albedo: Bgr,
    lighting: Lighting,
) -> TubeLayer | None:
    """The DLO as a round tube of ``radius_m`` around its centre line; None when none is in view.

    The tube is the union of one capsule per centre-line segment; each pixel shows the capsule
    whose surface is nearest the camera there, so a DLO crossing itself is drawn in depth order.
    """
    starts_w, ends_w = _visible_segments(camera, np.asarray(centreline_w_m, dtype=np.float64))
    if len(starts_w) == 0:
        return None
    segments = _Segments(camera, starts_w, ends_w, radius_m)
    box = _bounding_box(camera.size, segments.ends_px(), segments.max_reach_px())
    if box is None:
        return None
    return _shade_tube(camera, segments, segments.nearest(box), lighting, albedo)


@dataclass
class Canvas:
    """A colour image with its z-buffer on a grid ``supersampling`` times finer than the camera's.

    Sub-pixel (i, j) of pixel (u, v) is centred at (u + (2 i + 1 - s) / 2s, v + (2 j + 1 - s) / 2s).
    """

    camera: PinholeCamera
    supersampling: int
    colour: Image  # (s height, s width, 3)
    depth_m: Image  # (s height, s width), inf where nothing is drawn
    distorted_rays: Image | None = None  # (s height, s width, 2), needed only with distortion

    @classmethod
    def of(cls, camera: PinholeCamera, background: Image, supersampling: int) -> Canvas:
        """The background (camera resolution) on the fine grid, nothing drawn on it yet."""
        s = supersampling
        fine = (camera.width_px * s, camera.height_px * s)
        colour = cv2.resize(background, fine, interpolation=cv2.INTER_NEAREST)
        rays = None
        if camera.distortion:  # bilinear between the exact rays of the pixel centres
            rays = cv2.resize(camera.normalised_rays(), fine, interpolation=cv2.INTER_LINEAR)
        return cls(
            camera,
            s,
            np.asarray(colour, dtype=np.float32),
            np.full((fine[1], fine[0]), np.inf, np.float32),
            None if rays is None else np.asarray(rays, dtype=np.float32),
        )

    def rays(self, rows: slice, cols: slice) -> tuple[Image, Image]:
        """x/z and y/z seen by the sub-pixels of a region, as broadcastable arrays."""
        if self.distorted_rays is not None:
            region = self.distorted_rays[rows, cols]
            return region[..., 0], region[..., 1]
        camera, s = self.camera, self.supersampling
        u = (np.arange(cols.start, cols.stop, dtype=np.float32) + 0.5) / s - 0.5
        v = (np.arange(rows.start, rows.stop, dtype=np.float32) + 0.5) / s - 0.5
        x = (u - camera.cx_px) / camera.fx_px
        y = (v - camera.cy_px) / camera.fy_px
        return x[None, :].astype(np.float32), y[:, None].astype(np.float32)


def _fill_face(
    camera: PinholeCamera,
    corners_c: Points,
    normal_c: NDArray[np.float64],
    shade: NDArray[np.float64],
    canvas: Canvas,
) -> None:
    s = canvas.supersampling
    outline_px = (camera.project_camera(_outline(camera, corners_c)) + 0.5) * s - 0.5
    height, width = canvas.depth_m.shape
    box = _bounding_box((width, height), outline_px, 1.0)
    if box is None:
        return
    u0, v0, w, h = box
    mask = np.zeros((h, w), np.uint8)
    scaled = np.round((outline_px - [u0, v0]) * (1 << _SUBPIXEL_BITS)).astype(np.int32)
    cv2.fillPoly(mask, [scaled], 1, lineType=cv2.LINE_8, shift=_SUBPIXEL_BITS)
    region = slice(v0, v0 + h), slice(u0, u0 + w)
    x, y = canvas.rays(*region)
    with np.errstate(divide="ignore"):
        # the face's plane n . X = n . X0 met by the ray X = z (x/z, y/z, 1)
        z = float(normal_c @ corners_c[0]) / (normal_c[0] * x + normal_c[1] * y + normal_c[2])
    depth = canvas.depth_m[region]
    drawn = (mask > 0) & (z > NEAR_M) & (z < depth)
    depth[drawn] = z[drawn]
    canvas.colour[region][drawn] = shade


@dataclass(frozen=True)
class _TubePixels:
    """The pixels of a box that the tube touches, each with the segment it shows there."""

    box: tuple[int, int, int, int]  # (u0, v0, width, height)
    pixel: NDArray[np.intp]  # flat index in the box
    segment: NDArray[np.intp]
    signed_px: NDArray[np.float64]  # distance from the segment's axis, signed by side
    radius_px: NDArray[np.float64]
    axis_z_m: NDArray[np.float64]  # camera z of the axis point nearest the pixel


class _Segments:
    """The centre line's segments a -> b, projected, with inverse depths and radii in pixels."""

    def __init__(
        self, camera: PinholeCamera, starts_w: Points, ends_w: Points, radius_m: float
    ) -> None:
        self.starts_w, self.ends_w, self.radius_m = starts_w, ends_w, radius_m
        self.a = camera.project(starts_w)
        self.ab = camera.project(ends_w) - self.a
        self.length2 = np.maximum((self.ab**2).sum(axis=1), 1e-12)
        self.inv_za = 1.0 / camera.to_camera(starts_w)[:, 2]
        self.inv_zb = 1.0 / camera.to_camera(ends_w)[:, 2]
        self.radius_focal = math.sqrt(camera.fx_px * camera.fy_px) * radius_m  # f R
        self.reach_px = self.radius_focal * np.maximum(self.inv_za, self.inv_zb) + 1.0

    def ends_px(self) -> NDArray[np.float64]:
        return np.concatenate([self.a, self.a + self.ab])

    def max_reach_px(self) -> float:
        return float(self.reach_px.max())

    def nearest(self, box: tuple[int, int, int, int]) -> _TubePixels:
        """The pixels within half a pixel of the tube, each with the capsule it shows."""
        pixel, j, u, v = self._pairs(box)
        rel_u, rel_v = u - self.a[j, 0], v - self.a[j, 1]
        t = np.clip((rel_u * self.ab[j, 0] + rel_v * self.ab[j, 1]) / self.length2[j], 0.0, 1.0)
        off_u, off_v = rel_u - t * self.ab[j, 0], rel_v - t * self.ab[j, 1]
        distance = np.hypot(off_u, off_v)
        inv_z = (1.0 - t) * self.inv_za[j] + t * self.inv_zb[j]  # 1/z is linear along the image
        radius = self.radius_focal * inv_z
        near = distance < radius + 0.5  # the pixel's centre within half a pixel of the tube
        pixel, j, distance, radius, inv_z = (x[near] for x in (pixel, j, distance, radius, inv_z))
        cross = (self.ab[j, 0] * rel_v[near] - self.ab[j, 1] * rel_u[near]) >= 0.0
        facing = np.sqrt(np.clip(1.0 - (distance / radius) ** 2, 0.0, 1.0))
        surface_z = 1.0 / inv_z - self.radius_m * facing
        score = np.where(distance <= radius, surface_z, _OUTSIDE + distance - radius)
        order = np.lexsort((score, pixel))
        first = order[np.r_[True, pixel[order][1:] != pixel[order][:-1]]] if len(order) else order
        signed = np.where(cross[first], distance[first], -distance[first])
        return _TubePixels(box, pixel[first], j[first], signed, radius[first], 1.0 / inv_z[first])

    def _pairs(self, box: tuple[int, int, int, int]) -> tuple[NDArray[np.intp], ...]:
        """(flat pixel index in box, segment, u, v) for each pixel in each segment's own box."""
        u0, v0, w, h = box
        ends = np.stack([self.a, self.a + self.ab])
        lower = np.floor(ends.min(axis=0) - self.reach_px[:, None]).astype(np.intp)
        upper = np.ceil(ends.max(axis=0) + self.reach_px[:, None]).astype(np.intp) + 1
        lower = np.maximum(lower, [u0, v0])
        upper = np.minimum(upper, [u0 + w, v0 + h])
        sizes = np.maximum(upper - lower, 0)
        counts = sizes[:, 0] * sizes[:, 1]
        j = np.repeat(np.arange(len(counts)), counts)
        local = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
        width = sizes[j, 0]
        u = lower[j, 0] + local % np.maximum(width, 1)
        v = lower[j, 1] + local // np.maximum(width, 1)
        return (v - v0) * w + (u - u0), j, u, v


def _shade_tube(
    camera: PinholeCamera,
    segments: _Segments,
    pixels: _TubePixels,
    lighting: Lighting,
    albedo: Bgr,
) -> TubeLayer:
    """Blinn-Phong shading of the tube's surface normal at each pixel, and the layer's images."""
    j, signed, radius_px, pixel = pixels.segment, pixels.signed_px, pixels.radius_px, pixels.pixel
    towards_camera, across = _segment_frames(camera, segments.starts_w, segments.ends_w)
    side = np.clip(signed / radius_px, -1.0, 1.0)[:, None]
    facing = np.sqrt(1.0 - side**2)
    normals = facing * towards_camera[j] + side * across[j]
    half = towards_camera[j] + lighting.towards_light_w
    half /= np.linalg.norm(half, axis=1, keepdims=True)
    highlight = np.clip((normals * half).sum(axis=1), 0.0, None) ** lighting.shininess
    darkening = 1.0 - lighting.edge_darkening * (1.0 - facing[:, 0])
    diffuse = lighting.lambert(normals) * darkening
    shaded = diffuse[:, None] * np.asarray(albedo) + 255.0 * lighting.specular * highlight[:, None]
    u0, v0, w, h = pixels.box
    coverage = np.zeros(h * w, np.float32)
    coverage[pixel] = np.clip(radius_px - np.abs(signed) + 0.5, 0.0, 1.0)
    inside = np.zeros(h * w, np.bool_)
    inside[pixel] = np.abs(signed) <= radius_px
    depth = np.full(h * w, np.inf, np.float32)
    depth[pixel] = pixels.axis_z_m - segments.radius_m * facing[:, 0]
    colour = np.zeros((h * w, 3), np.float32)
    colour[pixel] = shaded
    shape = (h, w)
    return TubeLayer(
        u0,
        v0,
        coverage.reshape(shape),
        inside.reshape(shape),
        depth.reshape(shape),
        colour.reshape(*shape, 3),
    )


def _segment_frames(
    camera: PinholeCamera, starts_w: Points, ends_w: Points
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per segment: unit vector to the camera, and the unit normal across the tube whose image
    points to the side of positive signed distance."""
    middle = 0.5 * (starts_w + ends_w)
    axis = _rows_unit(ends_w - starts_w)
    towards_camera = camera.centre_w_m - middle
    towards_camera -= (towards_camera * axis).sum(axis=1, keepdims=True) * axis
    towards_camera = _rows_unit(towards_camera)  # the tube's normal that faces the camera
    across = np.cross(axis, towards_camera)
    a_px, b_px = camera.project(starts_w), camera.project(ends_w)
    probe_px = camera.project(middle + 1e-3 * across) - 0.5 * (a_px + b_px)
    ab = b_px - a_px
    flip = ab[:, 0] * probe_px[:, 1] - ab[:, 1] * probe_px[:, 0] < 0.0
    across[flip] *= -1.0
    return towards_camera, across


def _visible_segments(camera: PinholeCamera, centreline_w: Points) -> tuple[Points, Points]:
    """Segment end points (m, 3), cut to the near plane; finer under lens distortion."""
    starts, ends = centreline_w[:-1].copy(), centreline_w[1:].copy()
    z = camera.to_camera(centreline_w)[:, 2]
    za, zb = z[:-1], z[1:]
    keep = (za > NEAR_M) | (zb > NEAR_M)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((NEAR_M - za) / (zb - za))[:, None]
    cut_start, cut_end = keep & (za <= NEAR_M), keep & (zb <= NEAR_M)
    starts[cut_start] += t[cut_start] * (ends - starts)[cut_start]
    ends[cut_end] = starts[cut_end] + t[cut_end] * (ends - starts)[cut_end]
    starts, ends = starts[keep], ends[keep]
    if not camera.distortion or len(starts) == 0:
        return starts, ends
    length_px = np.linalg.norm(camera.project(ends) - camera.project(starts), axis=1)
    pieces = np.maximum(1, np.ceil(length_px / _DISTORTED_STEP_PX)).astype(int)
    k = np.concatenate([np.arange(n) for n in pieces])
    step = np.repeat((ends - starts) / pieces[:, None], pieces, axis=0)
    fine_starts = np.repeat(starts, pieces, axis=0) + k[:, None] * step
    return fine_starts, fine_starts + step


def _outline(camera: PinholeCamera, corners_c: Points) -> Points:
    """The face's boundary: its corners, with points along each edge under lens distortion."""
    if not camera.distortion:
        return corners_c
    pieces = 16
    t = np.arange(pieces)[:, None] / pieces
    following = np.roll(corners_c, -1, axis=0)
    return np.concatenate([a + t * (b - a) for a, b in zip(corners_c, following, strict=True)])


def _clip_near(corners_c: Points) -> Points:
    """The convex polygon cut to z >= NEAR_M (Sutherland-Hodgman against one plane)."""
    kept: list[NDArray[np.float64]] = []
    for current, following in zip(corners_c, np.roll(corners_c, -1, axis=0), strict=True):
        current_in, following_in = current[2] >= NEAR_M, following[2] >= NEAR_M
        if current_in:
            kept.append(current)
        if current_in != following_in:
            t = (NEAR_M - current[2]) / (following[2] - current[2])
            kept.append(current + t * (following - current))
    return np.array(kept).reshape(-1, 3)


def _face_normal(corners_w: Points) -> NDArray[np.float64]:
    """Unit outward normal of a counter-clockwise (seen from outside) face, by Newell's method."""
    following = np.roll(corners_w, -1, axis=0)
    normal = np.cross(corners_w, following).sum(axis=0)
    return np.asarray(normal / np.linalg.norm(normal), dtype=np.float64)


def _bounding_box(
    size: tuple[int, int], points_px: NDArray[np.float64], margin_px: float
) -> tuple[int, int, int, int] | None:
    """(u0, v0, width, height) around the points plus a margin, cut to the image; None if empty."""
    lower = np.floor(points_px.min(axis=0) - margin_px)
    upper = np.ceil(points_px.max(axis=0) + margin_px)
    u0, v0 = max(int(lower[0]), 0), max(int(lower[1]), 0)
    u1, v1 = min(int(upper[0]) + 1, size[0]), min(int(upper[1]) + 1, size[1])
    if u1 <= u0 or v1 <= v0:
        return None
    return u0, v0, u1 - u0, v1 - v0


def _rows_unit(vectors: NDArray[np.float64]) -> NDArray[np.float64]:
    norms = np.maximum(np.linalg.norm(vectors, axis=1, keepdims=True), 1e-12)
    return np.asarray(vectors / norms, dtype=np.float64)
