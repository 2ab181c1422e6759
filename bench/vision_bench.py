"""Per-frame cost of the vision pipeline on 640 x 480 frames, on one core.

Frames: the fake cell camera's view (25 Hz, noise, blur, the reference exposed at the same
instant) of two scenarios in motion, rendered before any timing: the hose in the paper's groove
task and the 1 mm wire sliding its end off a face; and the real rope photograph
(``shared/data/real-images``) in the single-frame mode. Each frame goes through

- ``VisionPipeline.process``, the daemon's path: difference with the kept reference, floor,
  pieces, local binarisation, border following, centre line, base points, features and the
  reference refresh, in images allocated once;
- ``extract``, the pure function (new images every call);
- the three stages of ``process`` timed one by one: difference image; segmentation (floor,
  pieces, local binarisation, holes); curve and features.

The process is pinned to one core and OpenCV to one thread; the frames are visited forth and
back (the motion stays continuous), ``--passes`` times. Reported: p50, p99 and max per frame,
in ms, and how many frames gave a valid curve.

    python bench/vision_bench.py             # 100 frames per scenario, 10 passes: ~1 min
    python bench/vision_bench.py --quick     # 20 frames, 3 passes
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import cv2
import numpy as np

from dlod.features.vision import VisionConfig, VisionPipeline, extract
from dlod.features.vision.pipeline import features_from
from dlod.features.vision.segmentation import (
    Workspace,
    difference_of_planes,
    planes_of,
    segment_difference,
)
from fakes.camera import Renderer
from fakes.plant.motion import targets
from fakes.scenarios.catalog import scenarios
from fakes.scenarios.frames import FRAME_PERIOD_S, cell_camera
from fakes.scenarios.scenario import start

ROPE = Path(__file__).resolve().parents[2] / "shared" / "data" / "real-images" / "trackdlo-rope.png"
SCENES = (("groove-insertion", "hose 6 mm, ~9 px"), ("end-slides-off-side", "wire 1 mm, ~1.5 px"))

Frames = list[tuple[np.ndarray, np.ndarray, VisionConfig]]  # image, reference, config
T = TypeVar("T")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=100, help="frames per scenario")
    parser.add_argument("--passes", type=int, default=10, help="passes over the frames")
    parser.add_argument("--quick", action="store_true", help="20 frames, 3 passes")
    args = parser.parse_args()
    frames, passes = (20, 3) if args.quick else (args.frames, args.passes)
    cores = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cores[-1]})
    cv2.setNumThreads(1)
    print(
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores (pinned to "
        f"core {cores[-1]}), Python {platform.python_version()}, numpy {np.__version__}, "
        f"OpenCV {cv2.__version__}, commit {_commit()}"
    )
    print("| frames | call | valid | p50 ms | p99 ms | max ms |")
    print("|---|---|---|---|---|---|")
    for name, label in SCENES:
        rendered = _scenario_frames(name, frames)
        _report(f"{name} ({label})", rendered, passes)
    if ROPE.is_file():
        rope = np.asarray(cv2.imread(str(ROPE), cv2.IMREAD_COLOR), np.uint8)
        config = VisionConfig()
        single = VisionPipeline(config)
        times, valid = _timed(lambda _: single.process(rope), [rope] * 20, passes)
        _row("rope photograph (single frame)", "process", valid, times)


def _scenario_frames(name: str, count: int) -> Frames:
    """``count`` frames of the scenario at 25 Hz from the start of its moves."""
    scenario = scenarios()[name]
    plant = start(scenario)
    renderer = Renderer(cell_camera())
    period = plant.model.opt.timestep
    every = round(FRAME_PERIOD_S / period)
    frames: Frames = []
    for k, target in enumerate(targets(plant.flange_target_w_m(), list(scenario.moves), period)):
        plant.command_flange(target)
        plant.step()
        if k % every == 0:
            rendering = renderer.render(plant.scene())
            u, v = np.rint(rendering.centreline_px[0]).astype(int)
            config = VisionConfig(gripper_region_px=(u - 30, v - 30, u + 30, v + 30))
            frames.append((rendering.image_bgr, rendering.reference_bgr, config))
            if len(frames) == count:
                break
    return frames


def _report(title: str, frames: Frames, passes: int) -> None:
    frames = frames + frames[::-1]  # forth and back: the motion stays continuous over passes
    images = [image for image, _, _ in frames]
    config = frames[0][2]
    pipeline = VisionPipeline(config, frames[0][1])
    times, valid = _timed(pipeline.process, images, passes)
    _row(title, "process", valid, times)
    pure = [(image, reference) for image, reference, _ in frames]
    times, valid = _timed(lambda pair: extract(pair[0], pair[1], config), pure, passes)
    _row(title, "extract", valid, times)
    for stage, stage_times in _stages(frames, passes).items():
        _row(title, stage, None, stage_times)


def _stages(frames: Frames, passes: int) -> dict[str, list[float]]:
    """The three stages of process() timed one by one, each frame against its own reference."""
    workspace = Workspace()
    references = [planes_of(reference) for _, reference, _ in frames]
    stages: dict[str, list[float]] = {"  difference": [], "  segmentation": [], "  features": []}
    for _ in range(passes):
        for (image, _, config), reference in zip(frames, references, strict=True):
            t0 = time.perf_counter()
            diff = difference_of_planes(workspace.split(image), reference, workspace)
            t1 = time.perf_counter()
            segmentation = segment_difference(diff, config, workspace)
            t2 = time.perf_counter()
            features_from(segmentation, config)
            t3 = time.perf_counter()
            stages["  difference"].append(t1 - t0)
            stages["  segmentation"].append(t2 - t1)
            stages["  features"].append(t3 - t2)
    return stages


def _timed(call: Callable[[T], object], inputs: list[T], passes: int) -> tuple[list[float], int]:
    """Seconds per call over ``passes`` passes, and how many results were valid."""
    call(inputs[0])  # warm up
    times, valid = [], 0
    for _ in range(passes):
        for item in inputs:
            started = time.perf_counter()
            result = call(item)
            times.append(time.perf_counter() - started)
            valid += bool(getattr(result, "valid", False))
    return times, valid


def _row(title: str, call: str, valid: int | None, times: list[float]) -> None:
    p50, p99 = np.percentile(times, [50, 99]) * 1e3
    share = "" if valid is None else f"{valid}/{len(times)}"
    print(f"| {title} | {call} | {share} | {p50:.3f} | {p99:.3f} | {max(times) * 1e3:.3f} |")


def _commit() -> str:
    try:
        done = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],  # noqa: S607 - git from PATH
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).parent,
        )
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return done.stdout.strip()


if __name__ == "__main__":
    main()
