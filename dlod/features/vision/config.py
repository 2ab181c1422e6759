"""The settings of the vision pipeline (a ``[vision]`` section of the cell file, when it has one).

::

    [vision]
    mode = "difference"  # or "single_frame"
    reference_image = "empty-cell.png"  # the cell without the DLO, relative to the cell file
    gripper_region_px = [60, 180, 130, 240]  # u_min, v_min, u_max, v_max: the gripped end
    spacing_px = 12  # Manhattan distance between base points
    max_width_px = 24  # the widest DLO the camera sees

Everything is in image pixels (u = column, v = row) and 8-bit grey levels. The defaults suit a
640 x 480 camera about 0.6 m from a hose (6 mm: 9 px) or a wire (1 mm: 1.5 px).
"""

from __future__ import annotations

from typing import Literal, Self

from pydantic import BaseModel, ConfigDict, Field, model_validator


class VisionConfig(BaseModel):
    """Segmentation, contour following and feature settings."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    min_contrast: float = Field(
        20.0,
        gt=0,
        le=255,
        description="binarisation floor, grey levels: differences below it are never workpiece",
    )
    mean_factor: float = Field(
        3.0,
        ge=0,
        le=100,
        description="the floor is at least this times the mean grey value of the difference "
        "image (the paper's threshold 'near the mean grey value')",
    )
    edge_level: float = Field(
        0.5,
        gt=0,
        lt=1,
        description="an edge lies where the difference reaches this fraction of the "
        "workpiece's own contrast nearby (0.5: half way, where a blurred step crosses)",
    )
    blur_px: float = Field(
        0.75,
        ge=0,
        le=5,
        description="the camera's edge spread as a Gaussian's sigma: optics and pixel area "
        "(sqrt(optics^2 + 1/12)); places the edges of DLOs a few pixels wide, whose contrast "
        "the blur lowers",
    )
    max_width_px: float = Field(
        24.0,
        ge=1,
        le=200,
        description="the widest DLO the camera sees; sizes the local windows and the "
        "single-frame background filter",
    )
    expected_width_px: float | None = Field(
        None,
        gt=0,
        description="the DLO's width in the image (from its diameter and the calibration); a "
        "workpiece wider or narrower by more than width_tolerance is refused (a fold, two DLOs "
        "side by side, another object); None: not checked",
    )
    width_tolerance: float = Field(
        0.5, gt=0, le=10, description="relative tolerance of expected_width_px"
    )
    min_area_px: int = Field(
        30, ge=1, description="a piece of the difference image smaller than this is noise"
    )
    min_elongation: float = Field(
        3.0,
        ge=1,
        description="a workpiece is at least this many times longer than wide (else not a DLO)",
    )
    spacing_px: int = Field(12, ge=2, le=200, description="Manhattan distance of base points")
    tangent_px: float = Field(
        20.0, gt=0, description="the free end's tangent is taken over this much of the curve"
    )
    max_base_points: int = Field(
        512, ge=3, description="a curve with more base points than this is refused"
    )
    gripper_region_px: tuple[int, int, int, int] | None = Field(
        None,
        description="u_min, v_min, u_max, v_max of the image region the gripped end is in (from "
        "the camera calibration); None: the end nearer the left image border is the gripped one",
    )
    max_grip_step_px: float = Field(
        30.0,
        gt=0,
        description="the gripped end moves less than this from frame to frame: a pipeline takes "
        "the end nearest the last frame's gripped end, and the gripper region only without one",
    )
    border_margin_px: int = Field(
        1,
        ge=0,
        le=100,
        description="a workpiece this close to the image border outside the gripper region "
        "leaves the image",
    )
    refresh_reference: bool = Field(
        True, description="take the pixels that show no workpiece into the reference"
    )
    reference_margin_px: int = Field(
        6, ge=0, le=100, description="pixels this close to the workpiece are not refreshed"
    )
    mode: Literal["difference", "single_frame"] = Field(
        "difference",
        description="difference: a stationary camera against reference_image; single_frame: "
        "the background estimated from each frame (a hand camera, an uncluttered scene)",
    )
    reference_image: str | None = Field(
        None,
        description="the empty cell as the camera sees it (a PNG), relative to the cell file; "
        "difference mode without one waits for a reference taken at run time",
    )

    @model_validator(mode="after")
    def _region_is_a_box(self) -> Self:
        """The gripper region has its minimum corner first."""
        region = self.gripper_region_px
        if region is not None and (region[2] <= region[0] or region[3] <= region[1]):
            raise ValueError(f"gripper_region_px {region} is not (u_min, v_min, u_max, v_max)")
        return self
