"""Vision features on drawn images: the API, base points, curvature, ends, refusals, refresh."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from pydantic import ValidationError

from dlod.features.vision import (
    VisionConfig,
    VisionFeatures,
    VisionPipeline,
    VisionStatus,
    curvature,
    draw_features,
    extract,
    segment,
)
from dlod.features.vision.border import base_points

SIZE = (480, 640)
TABLE_BGR = (166.0, 170.0, 168.0)
HOSE_BGR = (105.0, 52.0, 16.0)


def scene(
    lines: list[np.ndarray],
    width: int = 9,
    seed: int = 0,
    background: np.ndarray | None = None,
    colour: tuple[float, float, float] = HOSE_BGR,
) -> tuple[np.ndarray, np.ndarray]:
    """A frame with DLOs drawn along polylines (u, v), and a reference without them."""
    rng = np.random.default_rng(seed)
    table = np.empty((*SIZE, 3)) if background is None else background.astype(np.float64)
    if background is None:
        table[:] = TABLE_BGR
    drawn = table.copy()
    for line in lines:
        points = np.rint(line * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(drawn, [points], False, colour, width, cv2.LINE_AA, shift=4)
    frames = []
    for image in (drawn, table):
        blurred = cv2.GaussianBlur(image, (0, 0), 0.7)
        noisy = blurred + rng.normal(0.0, 1.0, blurred.shape)
        frames.append(np.clip(np.rint(noisy), 0, 255).astype(np.uint8))
    return frames[0], frames[1]


def straight(start: tuple[float, float], end: tuple[float, float], count: int = 200) -> np.ndarray:
    return np.linspace(start, end, count)


def arc(
    centre: tuple[float, float], radius: float, from_rad: float, to_rad: float, count: int = 300
) -> np.ndarray:
    angles = np.linspace(from_rad, to_rad, count)
    return np.stack([centre[0] + radius * np.cos(angles), centre[1] + radius * np.sin(angles)], 1)


def length(line: np.ndarray) -> float:
    return float(np.hypot(*np.diff(line, axis=0).T).sum())


LINE = straight((100.0, 150.0), (500.0, 330.0))
LEFT = (80, 130, 120, 170)  # a gripper region around LINE's first point
RIGHT = (480, 310, 520, 350)  # and around its last


# --- the API ------------------------------------------------------------------------------------


def test_segment_gives_a_uint8_mask_of_the_frame():
    image, reference = scene([LINE])
    mask = segment(image, reference)
    assert mask.shape == SIZE
    assert mask.dtype == np.uint8
    assert set(np.unique(mask)) == {0, 255}
    u, v = np.rint(LINE[::10]).astype(int).T
    assert (mask[v, u] == 255).all()
    assert mask[50, 50] == 0


def test_extract_gives_the_features_of_a_straight_hose():
    image, reference = scene([LINE])
    features = extract(image, reference, VisionConfig(gripper_region_px=LEFT))
    assert features.valid
    assert features.status is VisionStatus.OK
    assert features.reason == ""
    assert features.pieces == 1
    assert features.l == pytest.approx(length(LINE), rel=0.01)
    assert features.a == pytest.approx(math.atan2(180, 400), abs=0.01)
    assert features.g == pytest.approx(features.a, abs=0.02)
    assert features.n == features.a  # Table 2's angle between the end points
    assert np.hypot(*(np.asarray(features.p) - LINE[-1])) < 1.0
    assert np.hypot(*(np.asarray(features.gripped_end_px) - LINE[0])) < 1.0
    assert features.p == features.free_end_px
    assert features.curvature_max < 0.01
    assert 9 <= features.width_px <= 11.5  # OpenCV's anti-aliased 9 px line, at half contrast


def test_base_points_are_equally_spaced_in_manhattan_distance():
    image, reference = scene([arc((320, 400), 250, -2.6, -0.5)])
    spacing = 12
    features = extract(image, reference, VisionConfig(spacing_px=spacing))
    steps = np.abs(np.diff(features.base_points, axis=0)).sum(axis=1)
    assert steps[:-1] == pytest.approx(spacing, abs=0.3)  # chords of a 12 px arc length
    assert 0.25 * spacing <= steps[-1] <= 1.25 * spacing + 0.3
    assert len(features.curvature) == len(features.base_points)


def test_base_points_of_a_polyline_follow_it():
    line = np.array([[0.0, 0.0], [30.0, 0.0], [30.0, 45.0]])  # 75 px of Manhattan length
    points = base_points(line, 10)
    assert len(points) == 9  # 0, 10, ..., 70, and the end at 75 (a half interval stays)
    assert points[3] == pytest.approx([30.0, 0.0])
    assert points[-1] == pytest.approx([30.0, 45.0])
    assert len(base_points(line, 9.5)) == 9  # 0 ... 66.5 and the end: 8.5 px is an interval
    joined = base_points(line, 10.5)  # 0 ... 63 and the end: the 1.5 px remainder joins
    assert len(joined) == 8
    assert joined[-1] == pytest.approx([30.0, 45.0])


def test_the_scalar_features_have_table_2s_names():
    image, reference = scene([LINE])
    scalars = extract(image, reference).scalars()
    assert set(scalars) == {"l", "a", "p_u", "p_v", "g", "u", "n", "curvature_max", "curvature_sum"}
    assert all(math.isfinite(value) for value in scalars.values())
    refused = VisionFeatures(VisionStatus.NO_WORKPIECE, "nothing")
    assert all(math.isnan(value) for value in refused.scalars().values())
    assert not refused.valid
    assert refused.base_points.shape == (0, 2)


# --- curvature ----------------------------------------------------------------------------------


def test_the_discrete_curvature_of_a_circle_is_one_over_its_radius():
    radius = 100.0
    turning = arc((0, 0), radius, 0.0, 2.0, count=21)  # from +u towards +v: positive
    assert curvature(turning) == pytest.approx(1 / radius, rel=5e-3)
    assert curvature(turning[::-1]) == pytest.approx(-1 / radius, rel=5e-3)
    assert curvature(straight((0, 0), (50, 20), count=9)) == pytest.approx(0.0, abs=1e-12)
    assert len(curvature(turning[:2])) == 2


def test_the_curvature_of_a_drawn_arc():
    radius = 200.0
    image, reference = scene([arc((320, 440), radius, -2.4, -0.7)])
    features = extract(image, reference, VisionConfig(spacing_px=16))
    middle = features.curvature[2:-2]
    assert np.median(middle) == pytest.approx(1 / radius, rel=0.1)
    assert features.curvature_max == pytest.approx(1 / radius, rel=0.5)
    turning = features.curvature_sum * 16 / math.sqrt(2)  # about the arc's turning (1.7 rad)
    assert 1.0 < turning < 2.5
    assert features.u == features.curvature_sum


# --- which end is gripped -----------------------------------------------------------------------


def test_the_gripper_region_says_which_end_is_gripped():
    image, reference = scene([LINE])
    from_left = extract(image, reference, VisionConfig(gripper_region_px=LEFT))
    from_right = extract(image, reference, VisionConfig(gripper_region_px=RIGHT))
    assert from_right.valid
    assert np.hypot(*(np.asarray(from_right.p) - LINE[0])) < 1.0
    assert from_right.l == pytest.approx(from_left.l, abs=1.0)
    assert from_right.a == pytest.approx(from_left.a - math.pi, abs=0.02)
    nowhere = extract(image, reference, VisionConfig(gripper_region_px=(300, 10, 340, 50)))
    assert nowhere.status is VisionStatus.NO_GRIPPED_END
    assert "gripper region" in nowhere.reason


def test_a_pipeline_follows_the_gripped_end_out_of_its_region():
    config = VisionConfig(gripper_region_px=RIGHT)
    pipeline = VisionPipeline(config)
    for shift in range(0, 90, 10):  # the gripper carries the hose's right end 80 px left
        line = LINE - np.array([shift, 0.0])
        image, reference = scene([line], seed=shift)
        if pipeline.reference is None:
            pipeline.set_reference(reference)
        features = pipeline.process(image)
        assert features.valid, features.reason
        assert np.hypot(*(np.asarray(features.gripped_end_px) - line[-1])) < 1.5
    assert not VisionPipeline(config, reference).process(image).valid  # a new one: no track


# --- refusals -----------------------------------------------------------------------------------


def test_an_empty_frame_has_no_workpiece():
    image, reference = scene([])
    features = extract(image, reference)
    assert features.status is VisionStatus.NO_WORKPIECE
    assert features.pieces == 0
    assert not segment(image, reference).any()


def test_two_hoses_are_refused():
    image, reference = scene([LINE, straight((100, 400), (500, 420))])
    features = extract(image, reference)
    assert features.status is VisionStatus.SEVERAL_PIECES
    assert features.pieces == 2
    assert "2 pieces" in features.reason
    assert (segment(image, reference) > 0).sum() > 2 * 400 * 8  # both in the mask


def test_a_hose_that_crosses_itself_is_refused():
    loop = arc((320, 240), 80, 0.0, 2 * math.pi * 1.15)
    image, reference = scene([np.concatenate([loop, straight(loop[-1], (560, 100))])])
    features = extract(image, reference)
    assert features.status is VisionStatus.CROSSES_ITSELF


def test_a_blob_is_not_a_dlo():
    image, reference = scene([straight((300, 240), (330, 250))], width=40)
    assert extract(image, reference).status is VisionStatus.NOT_A_DLO


def test_a_hose_leaving_the_image_is_refused_unless_at_the_gripper():
    line = straight((100.0, 240.0), (700.0, 240.0))  # runs out on the right
    image, reference = scene([line])
    assert extract(image, reference).status is VisionStatus.LEAVES_IMAGE
    entering = straight((-50.0, 240.0), (400.0, 300.0))  # comes in at the gripper on the left
    image, reference = scene([entering])
    features = extract(image, reference, VisionConfig(gripper_region_px=(0, 200, 40, 280)))
    assert features.valid, features.reason
    assert features.gripped_end_px[0] < 8
    assert np.hypot(*(np.asarray(features.p) - entering[-1])) < 1.0


def test_no_reference_yet():
    image, _ = scene([LINE])
    pipeline = VisionPipeline(needs_reference=True)
    features = pipeline.process(image)
    assert features.status is VisionStatus.NO_REFERENCE
    assert pipeline.mask is not None
    assert not pipeline.mask.any()


# --- modes and inputs ---------------------------------------------------------------------------


def test_single_frame_mode_on_an_unevenly_lit_table():
    u = np.arange(SIZE[1])[None, :, None]
    lit = np.broadcast_to(120 + 0.15 * u, (*SIZE, 3)).astype(np.float64)
    line = arc((320, 600), 420, -2.2, -0.9)
    image, _ = scene([line], background=lit)
    features = extract(image)
    assert features.valid, features.reason
    assert features.l == pytest.approx(length(line), rel=0.02)


def test_grey_frames():
    image, reference = scene([LINE])
    grey = [np.asarray(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY), np.uint8) for f in (image, reference)]
    features = extract(grey[0], grey[1], VisionConfig(gripper_region_px=LEFT))
    assert features.valid
    assert features.l == pytest.approx(length(LINE), rel=0.01)


def test_a_colour_difference_without_a_grey_one_is_seen():
    """A yellow cable on a white table differs in blue only; the difference is the largest
    channel's, not the grey value's."""
    white = np.full((*SIZE, 3), 230.0)
    image, reference = scene([LINE], background=white, colour=(60.0, 225.0, 230.0))
    grey = [cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) for frame in (image, reference)]
    u, v = np.rint(LINE).astype(int).T
    assert np.median(cv2.absdiff(grey[0], grey[1])[v, u]) < 25  # about the floor: lost
    features = extract(image, reference)
    assert features.valid
    assert features.l == pytest.approx(length(LINE), rel=0.01)


@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((*SIZE, 3), np.float32),
        np.zeros((*SIZE, 4), np.uint8),
        np.zeros(SIZE[0], np.uint8),
    ],
)
def test_frames_that_are_not_images_are_refused(bad):
    with pytest.raises(ValueError, match="8-bit grey"):
        extract(bad)


def test_a_reference_of_another_size_is_refused():
    image, reference = scene([LINE])
    with pytest.raises(ValueError, match="differ in shape"):
        extract(image, reference[:240])
    with pytest.raises(ValueError, match="differ in shape"):
        VisionPipeline(reference=reference[:240]).process(image)


def test_the_config_rejects_unknown_keys_and_bad_regions():
    with pytest.raises(ValidationError, match="extra"):
        VisionConfig.model_validate({"spacing": 10})
    with pytest.raises(ValidationError, match="gripper_region_px"):
        VisionConfig(gripper_region_px=(100, 100, 50, 200))
    with pytest.raises(ValidationError):
        VisionConfig(spacing_px=1)


# --- the reference is refreshed -----------------------------------------------------------------


def test_the_reference_takes_the_frame_away_from_the_workpiece():
    image, reference = scene([LINE])
    brighter = np.clip(image.astype(np.int16) + 6, 0, 255).astype(np.uint8)  # the lamp warms up
    pipeline = VisionPipeline(VisionConfig(reference_margin_px=6), reference)
    assert pipeline.process(brighter).valid
    refreshed = pipeline.reference
    assert refreshed is not None
    assert np.array_equal(refreshed[20, 20], brighter[20, 20])  # far from the hose: the frame's
    u, v = np.rint(LINE[100]).astype(int)
    assert np.array_equal(refreshed[v, u], reference[v, u])  # on the hose: kept
    assert np.array_equal(refreshed[v - 10, u], reference[v - 10, u])  # within the margin: kept
    assert np.array_equal(refreshed[v - 22, u], brighter[v - 22, u])  # beyond it: the frame's
    assert pipeline.refreshed == 1


def test_a_refused_frame_leaves_the_reference_alone():
    image, reference = scene([LINE, straight((100, 400), (500, 420))])
    pipeline = VisionPipeline(reference=reference)
    assert pipeline.process(image).status is VisionStatus.SEVERAL_PIECES
    assert np.array_equal(np.asarray(pipeline.reference), reference)
    assert pipeline.refreshed == 0
    off = VisionPipeline(VisionConfig(refresh_reference=False), reference)
    off.process(scene([LINE])[0])
    assert np.array_equal(np.asarray(off.reference), reference)


@pytest.mark.parametrize(
    "shape",
    [
        [LINE, straight((300, 100), (300, 380))],
        [LINE, straight((300, 240), (360, 420))],
        [LINE, straight((150, 230), (450, 320))],
    ],
    ids=["crossing", "branch", "touching"],
)
def test_outlines_that_are_not_one_dlo_are_refused(shape):
    image, reference = scene(shape)
    features = extract(image, reference)
    assert not features.valid
    assert features.status in (VisionStatus.NOT_A_DLO, VisionStatus.CROSSES_ITSELF)


def test_a_fold_is_refused_where_the_width_is_known():
    """Folded back onto itself the hose looks like one twice as wide: only the known width
    tells them apart."""
    fold = np.concatenate([straight((100, 200), (500, 200)), straight((500, 209), (150, 209))])
    image, reference = scene([fold])
    assert extract(image, reference).valid  # without the width: a wide DLO
    known = extract(image, reference, VisionConfig(expected_width_px=10))
    assert known.status is VisionStatus.NOT_A_DLO
    assert "fold" in known.reason
    assert extract(*scene([LINE]), VisionConfig(expected_width_px=10)).valid


def test_the_features_drawn_on_the_frame():
    image, reference = scene([LINE])
    features = extract(image, reference, VisionConfig(gripper_region_px=LEFT))
    picture = draw_features(image, features, segment(image, reference), title="drawn")
    assert picture.dtype == np.uint8
    assert picture.shape[1] == 2 * SIZE[1]
    assert picture.shape[0] > 2 * SIZE[0]  # and the legend below
    u, v = np.rint(np.asarray(features.p) * 2).astype(int)
    assert tuple(picture[v, u]) == (0, 0, 255)  # the free end: a red disc
    refused = draw_features(image[..., 0], extract(*scene([])))  # a grey frame, nothing in it
    assert refused.shape == picture.shape
