"""One frame in, one workpiece's features out: segmentation, contour following, features.

:func:`segment` and :func:`extract` are pure functions of a frame (and a reference image of the
cell without the workpiece, for the stationary camera; without one, the single-frame mode).
:class:`VisionPipeline` keeps the reference and refreshes it from every frame, as the paper does
against slow changes of the illumination: the pixels where no workpiece is seen (more than
``reference_margin_px`` from it) replace the reference's, in frames that showed one workpiece or
none. A frame with anything else (two pieces, a loop) leaves the reference alone, so whatever
it saw is not learnt as background.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from dlod.features.vision.border import NotACurveError, Points, base_points, centre_line
from dlod.features.vision.config import VisionConfig
from dlod.features.vision.features import VisionFeatures, VisionStatus, measure
from dlod.features.vision.segmentation import (
    Grey,
    Image,
    Planes,
    Segmentation,
    Workspace,
    difference,
    difference_of_planes,
    estimate_background,
    planes_of,
    segment_difference,
)

DEFAULT_CONFIG = VisionConfig()
NO_REFERENCE_REASON = "no reference image of the cell without the workpiece"
REFRESHING = (VisionStatus.OK, VisionStatus.NO_WORKPIECE)
"""Frames the reference is refreshed from: one workpiece, or none. Anything else (two pieces,
a loop) may be something the reference must not learn."""


def segment(
    image: Image, reference: Image | None = None, config: VisionConfig | None = None
) -> Grey:
    """The workpiece mask of a frame: uint8, 255 = workpiece, the frame's size.

    With ``reference`` (the cell without the workpiece, same size and channels) the difference
    image method; without, the single-frame mode. When the frame shows several pieces the mask
    has all of them.

    :raises ValueError: the image is not 8-bit grey or BGR, or the reference does not match it.
    """
    return analyse(image, reference, config)[0].mask


def extract(
    image: Image, reference: Image | None = None, config: VisionConfig | None = None
) -> VisionFeatures:
    """The workpiece's base points and features in a frame (see :func:`segment`).

    Never raises for what the frame shows: a frame without exactly one workpiece curve gives
    features whose ``valid`` is false, with the ``status`` and ``reason``.

    :raises ValueError: the image is not 8-bit grey or BGR, or the reference does not match it.
    """
    return analyse(image, reference, config)[1]


def analyse(
    image: Image,
    reference: Image | None = None,
    config: VisionConfig | None = None,
    workspace: Workspace | None = None,
    *,
    gripped_near_px: Points | None = None,
) -> tuple[Segmentation, VisionFeatures]:
    """Segmentation and features of a frame (what :func:`segment` and :func:`extract` return).

    ``workspace`` holds the frame-sized images to reuse (a pipeline passes its own); the
    segmentation's images are the workspace's, overwritten by the next frame.
    ``gripped_near_px``: where the gripped end was a frame before (see ``max_grip_step_px``).

    :raises ValueError: the image is not 8-bit grey or BGR, or the reference does not match it.
    """
    config = config or DEFAULT_CONFIG
    workspace = workspace or Workspace()
    _check(image, "image")
    if reference is None:
        reference = estimate_background(image, config)
    else:
        _check(reference, "reference")
    diff = difference(image, reference, workspace)
    segmentation = segment_difference(diff, config, workspace)
    return segmentation, features_from(segmentation, config, gripped_near_px)


class VisionPipeline:
    """:func:`extract` frame after frame, with the reference image kept and refreshed.

    :param config: the settings (defaults if None).
    :param reference: the cell without the workpiece; None for the single-frame mode, unless
        ``needs_reference``, in which case frames give ``NO_REFERENCE`` until one is set.

    The frame-sized images are allocated once and reused; the refreshed reference is the last
    frame's channels with the workpiece's surroundings kept from before (no copy of a frame).
    """

    def __init__(
        self,
        config: VisionConfig | None = None,
        reference: Image | None = None,
        *,
        needs_reference: bool = False,
    ) -> None:
        self.config = config or DEFAULT_CONFIG
        self.needs_reference = needs_reference or reference is not None
        self._reference: Planes | None = None
        self._reference_shape: tuple[int, ...] = ()
        self._workspace = Workspace()
        self._gripped_px: Points | None = None  # the gripped end in the last valid frame
        self.mask: Grey | None = None  # of the last frame (overwritten by the next)
        self.refreshed = 0  # frames taken into the reference
        if reference is not None:
            self.set_reference(reference)

    @property
    def reference(self) -> Image | None:
        """A copy of the current reference image, None before one is set."""
        if self._reference is None:
            return None
        if len(self._reference) == 1:
            return self._reference[0].copy()
        return np.asarray(cv2.merge(self._reference), np.uint8)

    def set_reference(self, image: Image) -> None:
        """Use a frame of the cell without the workpiece as the reference from now on.

        :raises ValueError: the image is not 8-bit grey or BGR.
        """
        _check(image, "reference")
        self._reference = planes_of(image)
        self._reference_shape = image.shape
        self.needs_reference = True

    def process(self, image: Image) -> VisionFeatures:
        """The features of a frame; the reference is refreshed from it when the config says so.

        :raises ValueError: the image is not 8-bit grey or BGR, or does not match the reference.
        """
        _check(image, "image")
        workspace = self._workspace
        if self._reference is None:
            if self.needs_reference:
                workspace.fit(image.shape)
                workspace.mask.fill(0)
                self.mask = workspace.mask
                return VisionFeatures(VisionStatus.NO_REFERENCE, NO_REFERENCE_REASON)
            segmentation, features = analyse(
                image, None, self.config, workspace, gripped_near_px=self._gripped_px
            )
            self.mask = segmentation.mask
            self._track(segmentation, features)
            return features
        if image.shape != self._reference_shape:
            raise ValueError(
                f"image {image.shape} and reference {self._reference_shape} differ in shape"
            )
        diff = difference_of_planes(workspace.split(image), self._reference, workspace)
        segmentation = segment_difference(diff, self.config, workspace)
        features = features_from(segmentation, self.config, self._gripped_px)
        self.mask = segmentation.mask
        self._track(segmentation, features)
        if self.config.refresh_reference and features.status in REFRESHING:
            self._refresh(segmentation)
        return features

    def _track(self, segmentation: Segmentation, features: VisionFeatures) -> None:
        """Remember the valid frame's gripped end for the next frame."""
        if features.valid:
            self._gripped_px = np.array(features.gripped_end_px)

    def _refresh(self, segmentation: Segmentation) -> None:
        """The frame's channels become the reference, but near the workpiece the old one stays."""
        reference, workspace = self._reference, self._workspace
        if reference is None:
            return
        frame = workspace.frame
        if segmentation.workpiece is not None:
            margin = self.config.reference_margin_px
            rows, cols = segmentation.roi
            height, width = segmentation.mask.shape
            roi = (
                slice(max(rows.start - margin, 0), min(rows.stop + margin, height)),
                slice(max(cols.start - margin, 0), min(cols.stop + margin, width)),
            )
            near = segmentation.mask[roi]
            if margin:
                near = np.asarray(cv2.dilate(near, _square(margin)), np.uint8)
            for plane, old in zip(frame, reference, strict=True):
                cv2.copyTo(old[roi], near, plane[roi])
        workspace.frame, self._reference = reference, frame  # the old reference is scratch now
        self.refreshed += 1


def _square(radius: int) -> NDArray[np.uint8]:
    return np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)  # separable: fast to dilate by


def features_from(
    segmentation: Segmentation, config: VisionConfig, gripped_near_px: Points | None = None
) -> VisionFeatures:
    """The features of a segmentation's one workpiece, or why there are none (the second half
    of :func:`analyse`); ``gripped_near_px``: where the gripped end was a frame before."""
    pieces = segmentation.pieces
    if not pieces:
        reason = f"nothing differs from the background by {segmentation.floor:.0f} grey levels"
        return _refused(VisionStatus.NO_WORKPIECE, reason, segmentation)
    workpiece = segmentation.workpiece
    if workpiece is None:
        sizes = ", ".join(f"{p.area_px:.0f}" for p in pieces[:5])
        reason = f"{len(pieces)} pieces of {sizes} px: more than one workpiece, or one cut in two"
        return _refused(VisionStatus.SEVERAL_PIECES, reason, segmentation)
    if segmentation.holes:
        sizes = ", ".join(f"{h.area_px:.0f}" for h in segmentation.holes[:5])
        reason = f"the workpiece encloses background ({sizes} px): it crosses itself"
        return _refused(VisionStatus.CROSSES_ITSELF, reason, segmentation)
    try:
        line = centre_line(workpiece.contour, segmentation.width_px)
    except NotACurveError as error:
        return _refused(VisionStatus.NOT_A_DLO, str(error), segmentation)
    expected = config.expected_width_px
    if expected is not None and abs(line.width_px - expected) > config.width_tolerance * expected:
        reason = (
            f"{line.width_px:.1f} px wide where the DLO is {expected:.1f} px: a fold, two DLOs "
            "side by side or another object"
        )
        return _refused(VisionStatus.NOT_A_DLO, reason, segmentation)
    height, width = segmentation.mask.shape
    outside = _at_border(workpiece.contour, (width, height), config)
    if outside is not None:
        reason = f"the workpiece reaches the image border at {outside}"
        return _refused(VisionStatus.LEAVES_IMAGE, reason, segmentation)
    ordered = _gripped_first(line.points_px, config, gripped_near_px)
    if ordered is None:
        ends = ", ".join(f"({u:.0f}, {v:.0f})" for u, v in line.points_px[[0, -1]])
        reason = f"neither end ({ends}) is in the gripper region {config.gripper_region_px}"
        return _refused(VisionStatus.NO_GRIPPED_END, reason, segmentation)
    base = base_points(ordered, config.spacing_px)
    if len(base) > config.max_base_points:
        reason = f"{len(base)} base points, more than max_base_points {config.max_base_points}"
        return _refused(VisionStatus.NOT_A_DLO, reason, segmentation)
    features = measure(
        base,
        ordered,
        config.tangent_px,
        width_px=line.width_px,
        pieces=len(pieces),
        threshold=segmentation.floor,
    )
    if features.length_px < config.min_elongation * line.width_px:
        reason = f"{features.length_px:.0f} px long, {line.width_px:.0f} px wide: not a DLO"
        return _refused(VisionStatus.NOT_A_DLO, reason, segmentation)
    return features


def _refused(status: VisionStatus, reason: str, segmentation: Segmentation) -> VisionFeatures:
    return VisionFeatures(
        status, reason, pieces=len(segmentation.pieces), threshold=segmentation.floor
    )


def _at_border(
    contour: NDArray[np.int32], size: tuple[int, int], config: VisionConfig
) -> tuple[int, int] | None:
    """A border pixel of the workpiece at the image border outside the gripper region."""
    margin = config.border_margin_px
    u, v = contour[:, 0], contour[:, 1]
    near = (u <= margin) | (v <= margin) | (u >= size[0] - 1 - margin) | (v >= size[1] - 1 - margin)
    region = config.gripper_region_px
    if region is not None:
        near &= ~((u >= region[0]) & (u <= region[2]) & (v >= region[1]) & (v <= region[3]))
    hits = np.nonzero(near)[0]
    return None if len(hits) == 0 else (int(u[hits[0]]), int(v[hits[0]]))


def _gripped_first(
    line: Points, config: VisionConfig, near_px: Points | None = None
) -> Points | None:
    """The centre line from its gripped end; None if neither end is in the gripper region.

    The end within ``max_grip_step_px`` of where the gripped end was a frame before (nearer
    of the two) is the gripped end; else the end in the gripper region; without a region the
    end nearer the left image border.
    """
    first, last = line[0], line[-1]
    if near_px is not None:
        to_first, to_last = (float(np.hypot(*(end - near_px))) for end in (first, last))
        if min(to_first, to_last) <= config.max_grip_step_px:
            return line if to_first <= to_last else line[::-1]
    region = config.gripper_region_px
    if region is None:
        return line if (first[0], first[1]) <= (last[0], last[1]) else line[::-1]
    inside = [_inside(end, region) for end in (first, last)]
    if inside[0] and inside[1]:
        centre = np.array([(region[0] + region[2]) / 2, (region[1] + region[3]) / 2])
        inside[1] = bool(np.hypot(*(last - centre)) < np.hypot(*(first - centre)))
        inside[0] = not inside[1]
    if inside[0]:
        return line
    if inside[1]:
        return line[::-1]
    return None


def _inside(point: Points, region: tuple[int, int, int, int]) -> bool:
    return bool(region[0] <= point[0] <= region[2] and region[1] <= point[1] <= region[3])


def _check(image: Image, name: str) -> None:
    """8-bit grey or BGR, or a ValueError that says what it is."""
    if (
        image.dtype != np.uint8
        or image.ndim not in (2, 3)
        or (image.ndim == 3 and image.shape[2] != 3)
    ):
        raise ValueError(
            f"the {name} must be 8-bit grey (h, w) or BGR (h, w, 3), "
            f"not {image.dtype} {image.shape}"
        )
