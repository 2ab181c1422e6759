"""Vision accuracy against ground truth: the fake camera's frames of the scenarios, the fake
camera made noisy, blurred and drifting, an empty scene, and a real photograph.

The scenarios are run (from the DLO at rest) only up to the snapshots taken here, about ten
seconds of computing; ``DLOD_VISION_ALL_SCENARIOS=1`` takes the end of every move of every
scenario instead (a few minutes).
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("mujoco")

from dlod.features.vision import VisionConfig, VisionPipeline, VisionStatus, analyse, extract
from fakes.camera import RenderConfig, Renderer, Rendering
from fakes.plant.motion import targets
from fakes.scenarios.catalog import scenarios
from fakes.scenarios.frames import cell_camera
from fakes.scenarios.scenario import start
from fakes.scene import SceneSnapshot

REAL_IMAGES = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "real-images"
ROPE = REAL_IMAGES / "trackdlo-rope.png"
ROPE_MASK = REAL_IMAGES / "trackdlo-rope.mask.png"
ROPE_TIPS = np.array([(571.0, 131.0), (558.0, 241.0)])  # the README beside the photograph
ROPE_LENGTH_PX = 1104.0

MIN_IOU = 0.9
MAX_END_ERROR_PX = 3.0
MAX_LENGTH_ERROR = 0.03
GRIPPER_BOX_PX = 30  # the gripper region: this far around where the calibration puts the clamp

# (scenario, scene times after the start of the moves): ends of moves (settled states) and a
# few moments in motion; wire and hose, floors, ridges, ceilings and the groove
SNAPSHOTS: dict[str, tuple[float, ...]] = {
    "end-onto-face": (1.6, 3.2),
    "end-lies-down": (2.95,),
    "body-onto-ridge": (2.2,),
    "body-slides-over-bend": (2.2, 4.0, 6.15),
    "arch-onto-ceiling": (2.5, 5.05),
    "arch-onto-ceiling-edge": (4.05,),
    "groove-insertion": (3.0,),
}


def edge_spread_px(config: RenderConfig) -> float:
    """The fake camera's edge spread: its optical blur and the pixel's area (1/12 px^2)."""
    return math.sqrt(config.blur_sigma_px**2 + 1 / 12)


def vision_config(rendering: Rendering, render: RenderConfig, **changes: object) -> VisionConfig:
    """The cell's settings: the gripper region where the calibration projects the clamp."""
    u, v = rendering.centreline_px[0]
    box = GRIPPER_BOX_PX
    region = (round(u) - box, round(v) - box, round(u) + box, round(v) + box)
    settings = {"gripper_region_px": region, "blur_px": edge_spread_px(render), **changes}
    return VisionConfig.model_validate(settings)


def run_to(name: str, times_s: tuple[float, ...]) -> list[SceneSnapshot]:
    """The scenario's scene at each time (s after the start of its moves)."""
    scenario = scenarios()[name]
    plant = start(scenario)
    period = plant.model.opt.timestep
    wanted = sorted(times_s)
    taken: list[SceneSnapshot] = []
    for k, target in enumerate(targets(plant.flange_target_w_m(), list(scenario.moves), period)):
        plant.command_flange(target)
        plant.step()
        if (k + 1) * period >= wanted[len(taken)] - 1e-9:
            taken.append(plant.scene())
            if len(taken) == len(wanted):
                break
    return taken


def all_move_ends() -> dict[str, tuple[float, ...]]:
    ends = {}
    for name, scenario in scenarios().items():
        durations = np.cumsum([move.duration_s() for move in scenario.moves])
        ends[name] = tuple(float(t) - 1e-3 for t in durations)
    return ends


def cases() -> list[tuple[str, float]]:
    chosen = all_move_ends() if os.environ.get("DLOD_VISION_ALL_SCENARIOS") else SNAPSHOTS
    return [(name, t) for name, times in chosen.items() for t in times]


@pytest.fixture(scope="module")
def renderer():
    return Renderer(cell_camera())


@pytest.fixture(scope="module")
def scenes():
    by_name: dict[str, tuple[float, ...]] = {}
    for name, t in cases():
        by_name[name] = (*by_name.get(name, ()), t)
    return {
        (name, t): scene
        for name, times in by_name.items()
        for t, scene in zip(sorted(times), run_to(name, times), strict=True)
    }


def iou(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a > 0, b > 0
    return float((a & b).sum() / max((a | b).sum(), 1))


def centreline(rendering: Rendering) -> np.ndarray:
    return rendering.centreline_px[rendering.centreline_visible]


def polyline_length(points: np.ndarray) -> float:
    return float(np.hypot(*np.diff(points, axis=0).T).sum())


def gt_pieces(rendering: Rendering) -> int:
    count, _ = cv2.connectedComponents(rendering.mask, connectivity=8)
    return count - 1


def assert_accurate(
    features, rendering: Rendering, mask: np.ndarray | None, min_iou: float = MIN_IOU
):
    truth = centreline(rendering)
    assert features.valid, features.reason
    assert mask is not None
    assert iou(mask, rendering.mask) >= min_iou
    end_error = np.hypot(*(np.asarray(features.p) - truth[-1]))
    assert end_error <= MAX_END_ERROR_PX
    grip_error = np.hypot(*(np.asarray(features.gripped_end_px) - truth[0]))
    assert grip_error <= MAX_END_ERROR_PX
    length = polyline_length(truth)
    assert abs(features.l - length) <= MAX_LENGTH_ERROR * length


# --- the scenarios ------------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "time_s"), cases())
def test_scenario_frames_match_the_ground_truth(renderer, scenes, name, time_s):
    """A valid curve is accurate; only a DLO that an obstacle in front cuts in two may be
    refused (a pixel hidden under a ridge's apex leaves one piece in the image: valid)."""
    rendering = renderer.render(scenes[name, time_s])
    config = vision_config(rendering, renderer.config)
    segmentation, features = analyse(rendering.image_bgr, rendering.reference_bgr, config)
    if not features.valid:
        assert gt_pieces(rendering) > 1, features.reason
        assert features.status is VisionStatus.SEVERAL_PIECES
        return
    assert rendering.centreline_visible[[0, -1]].all()
    assert_accurate(features, rendering, segmentation.mask)
    assert features.base_points[0] == pytest.approx(features.gripped_end_px)
    assert features.base_points[-1] == pytest.approx(features.p)


def test_an_occluded_dlo_is_refused_not_reported_short(renderer, scenes):
    rendering = renderer.render(scenes["body-slides-over-bend", 6.15])
    assert gt_pieces(rendering) == 2  # the ridge's near face hides a stretch of the wire
    features = extract(rendering.image_bgr, rendering.reference_bgr, VisionConfig())
    assert features.status is VisionStatus.SEVERAL_PIECES
    assert not features.valid
    assert math.isnan(features.l)
    assert len(features.base_points) == 0
    assert "2 pieces" in features.reason


def test_the_same_frame_seen_as_a_stream_keeps_its_features(renderer, scenes):
    rendering = renderer.render(scenes["arch-onto-ceiling", 5.05])
    config = vision_config(rendering, renderer.config)
    single = extract(rendering.image_bgr, rendering.reference_bgr, config)
    pipeline = VisionPipeline(config, rendering.reference_bgr)
    for _ in range(3):
        streamed = pipeline.process(rendering.image_bgr)
    assert streamed.base_points == pytest.approx(single.base_points, abs=0.05)
    assert pipeline.mask is not None
    assert iou(pipeline.mask, rendering.mask) >= MIN_IOU


# --- robustness ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("label", "changes", "wire_iou"),
    [
        ("noise x4", {"read_noise": 4.0, "shot_noise": 0.04}, 0.75),
        ("blur 1.2 px", {"blur_sigma_px": 1.2}, 0.8),
        ("no blur, no noise", {"blur_sigma_px": 0.0, "read_noise": 0.0, "shot_noise": 0.0}, 0.9),
    ],
)
@pytest.mark.parametrize("scene", [("end-onto-face", 3.2), ("arch-onto-ceiling", 5.05)])
def test_noise_and_blur(scenes, scene, label, changes, wire_iou):
    """The features hold; the mask of the 1.4 px wire loses overlap to noise and blur at its
    edges, where one pixel is half its width (the 9 px hose keeps 0.9)."""
    render = RenderConfig(**changes)
    rendering = Renderer(cell_camera(), render).render(scenes[scene])
    segmentation, features = analyse(
        rendering.image_bgr, rendering.reference_bgr, vision_config(rendering, render)
    )
    min_iou = wire_iou if scene[0].startswith("end") else MIN_IOU
    assert_accurate(features, rendering, segmentation.mask, min_iou=min_iou)


def test_the_reference_follows_slow_illumination_drift(scenes):
    """Exposure drifting by +-10 % and +-8 grey levels over 20 s: refreshed from every frame,
    the reference stays the background of the moment, and the features hold."""
    render = RenderConfig(gain_drift=0.1, offset_drift=8.0, drift_period_s=20.0)
    renderer = Renderer(cell_camera(), render)
    scene = scenes["arch-onto-ceiling", 5.05]
    first = renderer.render(dataclasses.replace(scene, time_s=0.0))
    pipeline = VisionPipeline(vision_config(first, render), first.reference_bgr)
    away = cv2.dilate(first.mask, np.ones((31, 31), np.uint8)) == 0  # never near the hose
    gains, stale, kept = [], [], []
    for time_s in np.arange(0.0, 20.0, 0.25):
        rendering = renderer.render(dataclasses.replace(scene, time_s=float(time_s)))
        gains.append(renderer.illumination(float(time_s))[0])
        assert_accurate(pipeline.process(rendering.image_bgr), rendering, pipeline.mask)
        background = rendering.reference_bgr.astype(np.int16)
        stale.append(np.abs(first.reference_bgr - background)[away].mean())
        reference = pipeline.reference
        assert reference is not None
        kept.append(np.abs(reference.astype(np.int16) - background)[away].mean())
    assert max(gains) - min(gains) > 0.1  # the drift was real
    assert pipeline.refreshed == 80
    assert max(stale) > 8  # the first reference drifted far from the background
    assert max(kept) < 2.5  # the refreshed one is the background, up to sensor noise


def test_an_empty_scene_has_no_workpiece(renderer, scenes):
    scene = scenes["arch-onto-ceiling", 5.05]
    away = scene.dlo_centreline_w_m + np.array([0.0, 0.0, 2.0])  # 2 m up: out of view
    gone = dataclasses.replace(scene, dlo_centreline_w_m=away)
    rendering = renderer.render(gone)
    assert not rendering.mask.any()
    pipeline = VisionPipeline(VisionConfig(), rendering.reference_bgr)
    for _ in range(3):
        features = pipeline.process(rendering.image_bgr)
        assert features.status is VisionStatus.NO_WORKPIECE
        assert features.pieces == 0
        assert pipeline.mask is not None
        assert not pipeline.mask.any()
    assert pipeline.refreshed == 3  # nothing there: the whole frame is background


# --- the real photograph ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def rope():
    if not ROPE.is_file() or not ROPE_MASK.is_file():
        pytest.skip(f"the real photograph is not here: {ROPE} (shared/data/real-images)")
    image = cv2.imread(str(ROPE), cv2.IMREAD_COLOR)
    mask = cv2.imread(str(ROPE_MASK), cv2.IMREAD_GRAYSCALE)
    return image, mask


def test_the_real_rope_in_single_frame_mode(rope):
    image, truth = rope
    segmentation, features = analyse(image, None, VisionConfig())
    assert features.valid, features.reason
    assert features.pieces == 1
    assert iou(segmentation.mask, truth) >= 0.85
    ends = np.array([features.gripped_end_px, features.p])
    distances = np.hypot(*(ends[:, None, :] - ROPE_TIPS[None]).transpose(2, 0, 1))
    assert distances.min(axis=0).max() <= 12.0  # each tip found
    assert distances.min(axis=1).max() <= 12.0  # each end at a tip
    assert abs(features.l - ROPE_LENGTH_PX) <= 0.05 * ROPE_LENGTH_PX
    assert 15 <= features.width_px <= 19  # the README: the rope is 15-19 px wide
