"""The vision figures of README.md: a fake-camera frame and the real rope, features drawn.

    python docs/vision/figures.py  # writes docs/vision/fake-hose.png and trackdlo-rope.png
    (PYTHONPATH=. from the repository root if dlod is not installed)

The fake frame is the cell camera's view of the paper's task (scenario ``groove-insertion``,
3 s in: the hose above the groove), segmented against the reference frame; the rope is
the photograph in shared/data/real-images, segmented in the single-frame mode.
"""

from __future__ import annotations

import itertools
import math
import sys
from pathlib import Path

import cv2
import numpy as np

from dlod.features.vision import VisionConfig, analyse
from dlod.features.vision.draw import SCALE, draw_features

HERE = Path(__file__).resolve().parent
ROPE = HERE.parents[1] / ".." / "shared" / "data" / "real-images" / "trackdlo-rope.png"
SCENARIO, AT_S = "groove-insertion", 3.0


def fake_frame() -> None:
    """The fake camera's frame with the features, into fake-hose.png."""
    from fakes.camera import RenderConfig, Renderer  # the sim extra: imported only here
    from fakes.plant.motion import targets
    from fakes.scenarios.catalog import scenarios
    from fakes.scenarios.frames import cell_camera
    from fakes.scenarios.scenario import start

    scenario = scenarios()[SCENARIO]
    plant = start(scenario)  # the DLO at rest, then the moves up to AT_S
    period = plant.model.opt.timestep
    for target in itertools.islice(
        targets(plant.flange_target_w_m(), list(scenario.moves), period), round(AT_S / period)
    ):
        plant.command_flange(target)
        plant.step()
    render = RenderConfig()
    scene = plant.scene()
    rendering = Renderer(cell_camera(), render).render(scene)
    u, v = rendering.centreline_px[0]
    config = VisionConfig(
        gripper_region_px=(round(u) - 30, round(v) - 30, round(u) + 30, round(v) + 30),
        blur_px=math.sqrt(render.blur_sigma_px**2 + 1 / 12),
    )
    segmentation, features = analyse(rendering.image_bgr, rendering.reference_bgr, config)
    title = f"fake camera, {SCENARIO} at {AT_S} s (rows 80-400 of 480)"
    picture = draw_features(rendering.image_bgr, features, segmentation.mask, title)
    frame_rows = rendering.image_bgr.shape[0] * SCALE
    rows = np.r_[80 * SCALE : 400 * SCALE, frame_rows : len(picture)]  # the hose's band, legend
    _write(HERE / "fake-hose.png", picture[rows])


def rope() -> None:
    """The real photograph with the features (single-frame mode), into trackdlo-rope.png."""
    read = cv2.imread(str(ROPE), cv2.IMREAD_COLOR)
    if read is None:
        print(f"skipped: no {ROPE}", file=sys.stderr)  # noqa: T201
        return
    image = np.asarray(read, np.uint8)
    segmentation, features = analyse(image, None, VisionConfig())
    title = "TrackDLO rope.png, single frame"
    _write(HERE / "trackdlo-rope.png", draw_features(image, features, segmentation.mask, title))


def _write(path: Path, picture: cv2.typing.MatLike) -> None:
    if not cv2.imwrite(str(path), picture, [cv2.IMWRITE_PNG_COMPRESSION, 9]):
        raise OSError(f"cannot write {path}")
    print(path)  # noqa: T201


if __name__ == "__main__":
    fake_frame()
    rope()
