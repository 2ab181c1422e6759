"""Segmentation: the workpiece's pixels from a difference image, binarised locally.

The stationary camera (section 4.2.1 of the paper): the frame is subtracted from a reference
image of the cell without the workpiece; every channel counts, so the difference is the largest
of the three channels' absolute differences (a grey camera gives one). Without a reference (the
hand camera, a photograph) the background is estimated from the frame itself: a median over a
window more than twice as wide as the widest DLO, which a thin object cannot reach, taken on a
shrunken copy and enlarged again. Both modes continue the same way:

1. **Floor.** The difference image is binarised at ``max(min_contrast, mean_factor * mean)``:
   the paper's threshold near the mean grey value, raised to a multiple of it because the mean
   of a difference image is its noise level, and never below a fixed contrast.
2. **Pieces.** The outer borders of the binarised image are followed (Suzuki's border following,
   ``cv2.findContours``); pieces smaller than ``min_area_px`` are noise. None is no workpiece,
   more than one is refused: more than one workpiece, or one that an obstacle cuts in two.
3. **Local binarisation.** Around the one piece only (its bounding box), each pixel is compared
   with the workpiece's own contrast nearby (the largest difference within about half its width):
   it belongs to the workpiece where it reaches ``edge_level`` of it. A blurred step crosses half
   its contrast at the true edge, whatever the contrast, so the border follows the real edge where
   the workpiece crosses a dark obstacle as well as the bright table. For DLOs a few pixels wide
   the blur also lowers the peak; the level is corrected for that with a model of a bar of width
   w blurred by ``blur_px`` (the edge of a 1.5 px wire is at two thirds of its peak). The width
   sets the level and the level the width: three passes from the floor's width.
4. The border of the result is followed again; a hole larger than a DLO's cross-section means the
   workpiece crosses itself (refused), smaller ones (highlights) are filled. Where the local
   level splits the piece (weak contrast where it crosses an obstacle's silhouette), the floor's
   piece is the workpiece and the mask is its locally binarised pixels.

The paper binarises while it follows the border, to save time on a 133 MHz Pentium; here the
floor is one vectorised pass over the frame (about 10 us) and only the local binarisation is
confined to the workpiece, where its cost is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from dlod.features.vision.config import VisionConfig

Image = NDArray[np.uint8]  # (h, w, 3) BGR or (h, w) grey
Grey = NDArray[np.uint8]  # (h, w)
Contour = NDArray[np.int32]  # (n, 2): u, v of border pixels, in order

BACKGROUND_KERNEL = 5  # median window on the shrunken frame, in shrunken pixels
BACKGROUND_REACH = 2.4  # the median window spans this many times max_width_px
MAX_EDGE_RATIO = 0.9  # the thinnest lines keep at least a tenth of their peak as margin
WIDTH_PASSES = 3  # local binarisations of a thin DLO (see _refine)
RATIO_SETTLED = 0.005  # an edge level that moved less than this is not applied again
COVERED = 0.9  # the local piece is the workpiece if it is at least this long a part of it


@dataclass(frozen=True, eq=False)
class Piece:
    """One connected piece of the binarised difference image, by its outer border."""

    contour: Contour  # in frame pixels
    area_px: float  # pixels inside the border, border included
    length_px: float  # half the border's length: the piece's length if it is thin

    @property
    def width_px(self) -> float:
        """Mean width, if the piece is a strip."""
        return self.area_px / max(self.length_px, 1.0)


@dataclass(frozen=True, eq=False)
class Segmentation:
    """What segmentation found in one frame (its images may be a workspace's, reused)."""

    difference: Grey  # the difference image (largest channel difference)
    floor: float  # the binarisation floor, grey levels
    pieces: tuple[Piece, ...]  # every piece above min_area_px, largest first
    workpiece: Piece | None  # the one piece after local binarisation, if there was one piece
    holes: tuple[Piece, ...]  # holes in the workpiece larger than a DLO's cross-section
    mask: Grey  # 255 = workpiece (every piece's floor pixels if there is more than one)
    width_px: float  # the workpiece's width after local binarisation (nan without one)
    roi: tuple[slice, slice]  # rows, columns of the mask that hold the workpiece


Planes = list[Grey]  # an image's channels, each (h, w): one for grey, B, G, R for colour


class Workspace:
    """The images of one frame size, reused frame after frame.

    A fresh array of a megabyte costs its page faults every time it is allocated: on a 2-core
    machine a difference image written into new arrays took 0.7 ms, into these 0.2 ms. Images
    are kept as planes (one per channel): the largest channel difference is then three
    ``absdiff`` and two ``max`` passes over grey images, the fastest way OpenCV offers.
    """

    def __init__(self) -> None:
        self.shape: tuple[int, ...] = ()
        self.frame: Planes = []  # the frame's channels
        self.scratch = np.zeros(0, np.uint8)  # one channel's |frame - reference|
        self.difference = np.zeros(0, np.uint8)
        self.binary = np.zeros(0, np.uint8)
        self.mask = np.zeros(0, np.uint8)

    def fit(self, shape: tuple[int, ...]) -> None:
        """Allocate for images of ``shape`` (h, w) or (h, w, 3), unless already done."""
        if shape == self.shape:
            return
        self.shape = shape
        height, width = shape[:2]
        channels = shape[2] if len(shape) == 3 else 1
        self.frame = [np.zeros((height, width), np.uint8) for _ in range(channels)]
        self.scratch = np.zeros((height, width), np.uint8)
        self.fit_grey((height, width))

    def fit_grey(self, size: tuple[int, ...]) -> None:
        """Allocate the grey images for (h, w), unless already done."""
        if self.difference.shape != size:
            self.difference = np.zeros(size, np.uint8)
            self.binary = np.zeros(size, np.uint8)
            self.mask = np.zeros(size, np.uint8)

    def split(self, image: Image) -> Planes:
        """The image's channels, copied into the workspace's frame planes."""
        self.fit(image.shape)
        if image.ndim == 2:
            np.copyto(self.frame[0], image)
        else:
            cv2.split(image, self.frame)
        return self.frame


def planes_of(image: Image) -> Planes:
    """An image's channels as new arrays."""
    if image.ndim == 2:
        return [image.copy()]
    return [np.ascontiguousarray(image[..., c]) for c in range(image.shape[2])]


def difference(image: Image, reference: Image, workspace: Workspace | None = None) -> Grey:
    """The largest absolute difference over the channels, per pixel.

    :raises ValueError: the two images differ in size or channels.
    """
    if image.shape != reference.shape:
        raise ValueError(f"image {image.shape} and reference {reference.shape} differ in shape")
    workspace = workspace or Workspace()
    return difference_of_planes(workspace.split(image), planes_of(reference), workspace)


def difference_of_planes(frame: Planes, reference: Planes, workspace: Workspace) -> Grey:
    """:func:`difference` of images given as planes (the frame's are the workspace's)."""
    out = workspace.difference
    if len(frame) == 1:
        cv2.absdiff(frame[0], reference[0], dst=out)
        return out
    cv2.absdiff(frame[0], reference[0], dst=out)
    scratch = workspace.scratch  # one plane at a time: less to keep in the cache
    for plane, background in zip(frame[1:], reference[1:], strict=True):
        cv2.absdiff(plane, background, dst=scratch)
        cv2.max(out, scratch, dst=out)
    return out


def estimate_background(image: Image, config: VisionConfig) -> Image:
    """The frame without thin objects: a median over more than twice the widest DLO."""
    height, width = image.shape[:2]
    factor = max(1, math.ceil(BACKGROUND_REACH * config.max_width_px / BACKGROUND_KERNEL))
    small_size = (max(1, round(width / factor)), max(1, round(height / factor)))
    small = cv2.resize(image, small_size, interpolation=cv2.INTER_AREA)
    if min(small_size) >= BACKGROUND_KERNEL:
        small = cv2.medianBlur(small, BACKGROUND_KERNEL)
    background = cv2.resize(small, (width, height), interpolation=cv2.INTER_LINEAR)
    return np.asarray(background, dtype=np.uint8)


def floor_threshold(diff: Grey, config: VisionConfig) -> float:
    """The binarisation floor: a multiple of the mean difference, at least ``min_contrast``."""
    mean = float(cv2.mean(diff)[0])
    return max(config.min_contrast, config.mean_factor * mean)


def segment_difference(
    diff: Grey, config: VisionConfig, workspace: Workspace | None = None
) -> Segmentation:
    """Floor, pieces, local binarisation and holes of a difference image (see the module)."""
    workspace = workspace or Workspace()
    workspace.fit_grey(diff.shape)
    floor = floor_threshold(diff, config)
    binary = workspace.binary
    cv2.threshold(diff, floor, 255, cv2.THRESH_BINARY, dst=binary)
    pieces = find_pieces(binary, config.min_area_px)
    mask = workspace.mask
    mask.fill(0)
    if len(pieces) != 1:
        if pieces:
            cv2.drawContours(mask, [p.contour[:, None, :] for p in pieces], -1, 255, cv2.FILLED)
            cv2.bitwise_and(mask, binary, dst=mask)
        everywhere = (slice(0, diff.shape[0]), slice(0, diff.shape[1]))
        return Segmentation(diff, floor, pieces, None, (), mask, math.nan, everywhere)
    workpiece, holes, width, roi = _refine(diff, binary, pieces[0], config, mask)
    return Segmentation(diff, floor, pieces, workpiece, holes, mask, width, roi)


def find_pieces(
    binary: Grey, min_area_px: float, offset: tuple[int, int] = (0, 0)
) -> tuple[Piece, ...]:
    """The outer borders of a binary image's pieces of at least ``min_area_px``, largest first."""
    contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE, offset=offset)
    shortest = math.sqrt(min_area_px)  # a piece of that area has a longer border than this
    pieces = [_piece(c) for c in contours if len(c) >= shortest]
    return tuple(sorted((p for p in pieces if p.area_px >= min_area_px), key=_by_area))


def edge_ratio(width_px: float, config: VisionConfig) -> float:
    """Where the edge of a bar ``width_px`` wide lies, as a fraction of its blurred peak.

    A bar of contrast C blurred by a Gaussian of sigma s peaks at C erf(w / (2 sqrt2 s)) and
    crosses its edges at C/2 erf(w / (sqrt2 s)); wide bars give ``edge_level``.
    """
    sigma = config.blur_px
    if sigma <= 0 or width_px <= 0:
        return config.edge_level
    scale = math.sqrt(2.0) * sigma
    ratio = config.edge_level * math.erf(width_px / scale) / math.erf(width_px / (2 * scale))
    return min(ratio, MAX_EDGE_RATIO)


def _refine(
    diff: Grey, binary: Grey, piece: Piece, config: VisionConfig, mask: Grey
) -> tuple[Piece, tuple[Piece, ...], float, tuple[slice, slice]]:
    """Local binarisation around the one piece: its border, large holes, width and region; its
    pixels are drawn into ``mask`` (all zero before)."""
    height, width = diff.shape
    reach = math.ceil(piece.width_px / 2) + 2
    u, v, w, h = cv2.boundingRect(piece.contour)
    u0, v0 = max(u - reach, 0), max(v - reach, 0)
    roi = (slice(v0, min(v + h + reach, height)), slice(u0, min(u + w + reach, width)))
    local, floor_roi = diff[roi], binary[roi]
    peak = cv2.dilate(local, np.ones((2 * reach + 1, 2 * reach + 1), np.uint8))
    # The edge level depends on the width, which the level measures: a few passes from the
    # floor's width (wide DLOs settle at once). Always from the floor's width, never from the
    # frame before: the passes drift on (to a mask of the peak pixels only) if continued.
    strip, ratio = piece.width_px, math.nan
    for _ in range(WIDTH_PASSES):
        previous, ratio = ratio, edge_ratio(strip, config)
        if abs(ratio - previous) < RATIO_SETTLED:
            break
        level = cv2.convertScaleAbs(peak, alpha=ratio, beta=0.499)  # rounded up
        inside = np.asarray(
            cv2.bitwise_and(cv2.compare(local, level, cv2.CMP_GE), floor_roi), np.uint8
        )
        strip = cv2.countNonZero(inside) / piece.length_px
    largest_hole = max(config.max_width_px, piece.width_px) ** 2
    found = _outer_with_holes(inside, (u0, v0), config.min_area_px, largest_hole)
    if len(found) == 1 and found[0][0].length_px >= COVERED * piece.length_px:
        refined, holes = found[0]
        _fill(mask[roi], refined, holes, (u0, v0))
        return refined, holes, strip, roi
    # The local level split the piece: a stretch of weak contrast, where the workpiece crosses
    # an obstacle's silhouette edge. The floor's piece holds it together: its border gives the
    # curve (its ends are as far beyond the true ends as its sides beyond the true sides, so
    # the end points half a width inside come out the same); the mask is the local pixels in it.
    holes = tuple(hole for _, piece_holes in found for hole in piece_holes)
    _fill(mask[roi], piece, holes, (u0, v0))
    cv2.bitwise_and(mask[roi], inside, dst=mask[roi])
    return piece, holes, strip, roi


def _outer_with_holes(
    binary: Grey, origin: tuple[int, int], min_area_px: float, min_hole_px: float
) -> list[tuple[Piece, tuple[Piece, ...]]]:
    """Pieces of at least ``min_area_px`` with their holes of more than ``min_hole_px``."""
    contours, hierarchy = cv2.findContours(
        binary, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE, offset=origin
    )
    if len(contours) == 0:
        return []
    parents = hierarchy[0, :, 3]
    shortest = math.sqrt(min_area_px)  # a piece of that area has a longer border than this
    found = []
    for index in np.nonzero(parents < 0)[0].tolist():
        if len(contours[index]) < shortest:
            continue
        outer = _piece(contours[index])
        if outer.area_px < min_area_px:
            continue
        inner = (_piece(contours[j]) for j in np.nonzero(parents == index)[0].tolist())
        found.append((outer, tuple(h for h in inner if h.area_px > min_hole_px)))
    return sorted(found, key=lambda item: _by_area(item[0]))


def _fill(mask: Grey, piece: Piece, holes: tuple[Piece, ...], origin: tuple[int, int]) -> None:
    """Draw a piece filled into ``mask`` (a view at ``origin``), large holes cut out again."""
    shift = -np.asarray(origin, dtype=np.int32)
    cv2.drawContours(mask, [(piece.contour + shift)[:, None, :]], -1, 255, cv2.FILLED)
    if holes:
        rings = [(hole.contour + shift)[:, None, :] for hole in holes]
        cv2.drawContours(mask, rings, -1, 0, cv2.FILLED)
        cv2.drawContours(mask, rings, -1, 255, 1)  # a hole's border pixels are the workpiece's


def _piece(contour: cv2.typing.MatLike) -> Piece:
    """A piece from its border as ``cv2.findContours`` gives it ((n, 1, 2))."""
    points = np.asarray(contour, np.int32).reshape(-1, 2)
    border = cv2.arcLength(contour, closed=True)
    area = abs(cv2.contourArea(contour)) + border / 2 + 1  # pixel centres: add the border's half
    return Piece(points, area, max(border / 2, 1.0))


def _by_area(piece: Piece) -> float:
    return -piece.area_px
