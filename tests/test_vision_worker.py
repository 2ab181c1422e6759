"""The vision worker: camera and pipeline in a child process, fed by the fake camera's MJPEG
stream over HTTP; samples newest only, the child's end reported, nothing left running."""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import math
import multiprocessing
import os
import pickle
import signal
import socket
import time
from collections.abc import Iterator

import cv2
import numpy as np
import pytest

from dlod.drivers.camera import CameraConfig
from dlod.errors import ConfigError, DeviceError, DeviceTimeoutError, LinkLostError
from dlod.features.vision import VisionConfig, VisionStatus
from dlod.features.vision.worker import VisionEventKind, VisionWorker
from fakes.camera import FakeCamera, MjpegServer, Renderer
from fakes.camera.demo import demo_camera, demo_scene
from fakes.scene import SceneSnapshot

_CLAMP_U, _CLAMP_V = np.rint(demo_camera().project(demo_scene(0.0).dlo_centreline_w_m[:1])[0])
GRIPPER_PX = (int(_CLAMP_U) - 30, int(_CLAMP_V) - 30, int(_CLAMP_U) + 30, int(_CLAMP_V) + 30)
"""Where the calibrated demo camera sees the hose's clamped end, with a margin."""
PERIOD_S = 0.04  # the fake camera's 25 Hz


class Stage:
    """The demo scene (a hose swaying above a box) on the wall clock; ``empty`` lifts the hose
    2 m out of view, as the cell looks before the robot brings it."""

    def __init__(self, empty: bool = True, obstacles: bool = True) -> None:
        self.empty = empty
        self.obstacles = obstacles
        self.started = time.monotonic()

    def __call__(self) -> SceneSnapshot:
        scene = demo_scene(time.monotonic() - self.started)
        if not self.obstacles:
            scene = dataclasses.replace(scene, parts=())
        if self.empty:
            lifted = scene.dlo_centreline_w_m + np.array([0.0, 0.0, 2.0])
            scene = dataclasses.replace(scene, dlo_centreline_w_m=lifted)
        return scene


@pytest.fixture(scope="module")
def renderer():
    return Renderer(demo_camera())


@contextlib.contextmanager
def served(renderer: Renderer, stage: Stage) -> Iterator[MjpegServer]:
    with FakeCamera(stage, renderer) as camera, MjpegServer(camera) as server:
        assert camera.wait_frame(timeout_s=5) is not None
        yield server


def camera(url: str, **changes: object) -> CameraConfig:
    return CameraConfig.model_validate({"source": url, "open_timeout_s": 5.0, **changes})


@pytest.fixture
def no_children():
    yield
    assert not multiprocessing.active_children()


async def test_feature_samples_of_the_stream(renderer, no_leaks, no_children):
    stage = Stage(empty=True)
    config = VisionConfig(gripper_region_px=GRIPPER_PX)
    with served(renderer, stage) as server:
        vision = VisionWorker(camera(server.url), config)
        async with vision:
            assert vision.pid is not None
            assert vision.pid != os.getpid()
            first = await vision.next_sample(timeout_s=2.0)
            assert first.features.status is VisionStatus.NO_REFERENCE
            taken = await vision.take_reference()
            assert taken >= first.index
            empty = await vision.next_sample(timeout_s=2.0)
            assert empty.features.status is VisionStatus.NO_WORKPIECE
            stage.empty = False
            samples = [await vision.next_sample(timeout_s=2.0) for _ in range(10)]
            stats = vision.stats()
        assert not vision.stats().alive
        assert vision.stats().exit_code == 0
        await vision.close()  # again: nothing happens
    valid = [s for s in samples if s.features.valid]
    assert len(valid) >= 8  # the first frames after the switch may still be the empty cell
    for sample in valid:
        features = sample.features
        assert 400 < features.l < 560  # the 0.3 m hose, seen from 0.5 m at a slant
        assert GRIPPER_PX[0] <= features.gripped_end_px[0] <= GRIPPER_PX[2]
        assert features.p[0] > 450  # it hangs to the right
    indexes = [s.index for s in samples]
    assert indexes == sorted(set(indexes))
    captured = np.array([s.capture_s for s in samples])
    assert np.all(np.diff(captured) > 0)
    assert np.median(np.diff(captured)) == pytest.approx(PERIOD_S, abs=0.01)
    assert all(0 <= s.done_s - s.capture_s < 0.2 for s in samples)
    assert stats.alive
    assert stats.link_up
    assert stats.received >= 12
    assert 0 < stats.latency.p50_s < 0.2  # capture to features here
    assert stats.interval.p50_s == pytest.approx(PERIOD_S, abs=0.01)
    assert stats.valid >= 8
    assert stats.age_s < 0.5
    assert len(pickle.dumps(samples[-1])) < 16_000  # features, never an image


async def test_a_control_process_that_reads_late_gets_the_newest_sample(
    renderer, no_leaks, no_children
):
    with served(renderer, Stage(empty=False, obstacles=False)) as server:
        async with VisionWorker(camera(server.url), mode="single_frame") as vision:
            before = await vision.next_sample(timeout_s=2.0)
            time.sleep(0.6)  # noqa: ASYNC251 - the loop blocked while about 15 frames come and go
            await asyncio.sleep(0)  # the wake-up pipe is read
            newest = await vision.next_sample(timeout_s=2.0)
            stats = vision.stats()
            after = await vision.next_sample(timeout_s=2.0)
            fresh = vision.fresh()
    assert newest.index - before.index >= 8  # not the frame after: no backlog
    assert stats.dropped >= newest.index - before.index - 3
    assert newest.age_s() < 1.0
    assert after.index > newest.index
    assert after.capture_s - newest.capture_s < 4 * PERIOD_S  # it waited for a new one
    assert fresh.index >= after.index
    assert newest.features.valid, newest.features.reason  # single frame, hose without a box


async def test_the_death_of_the_child_is_reported(renderer, no_leaks, no_children):
    with served(renderer, Stage()) as server:
        async with VisionWorker(camera(server.url)) as vision:
            await vision.next_sample(timeout_s=2.0)
            assert vision.pid is not None
            os.kill(vision.pid, signal.SIGKILL)
            with pytest.raises(LinkLostError, match="exited with code -9"):
                await every_sample(vision)
            with pytest.raises(LinkLostError, match="exited"):
                vision.fresh()
            with pytest.raises(LinkLostError):
                await vision.take_reference()
            assert vision.stats().exit_code == -signal.SIGKILL
            assert not vision.stats().alive
            assert vision.stats().link_losses == 1
            (exited,) = [e for e in vision.pending_events() if e.kind is VisionEventKind.EXITED]
            assert isinstance(exited.error, LinkLostError)


async def test_a_camera_that_cannot_be_opened(no_leaks, no_children):
    with socket_nobody_listens() as url:
        vision = VisionWorker(camera(url, open_timeout_s=0.5, read_timeout_s=0.5))
        with pytest.raises((DeviceTimeoutError, DeviceError)) as raised:
            await vision.open()
    assert "vision" in str(raised.value)
    assert not vision.stats().alive
    with pytest.raises(LinkLostError, match="closed"):
        await vision.next_sample(timeout_s=0.1)


async def test_a_reference_image_file(renderer, tmp_path, no_leaks, no_children):
    stage = Stage(empty=True)
    reference = tmp_path / "empty-cell.png"
    cv2.imwrite(str(reference), renderer.render(stage()).image_bgr)
    stage.empty = False
    with served(renderer, stage) as server:
        config = VisionConfig(gripper_region_px=GRIPPER_PX)
        async with VisionWorker(camera(server.url), config, reference_image=reference) as vision:
            sample = await vision.next_sample(timeout_s=2.0)
            if not sample.features.valid:  # the first frame may be older than the switch
                sample = await vision.next_sample(timeout_s=2.0)
    assert sample.features.valid, sample.features.reason
    assert math.isfinite(sample.features.l)
    with pytest.raises(ConfigError, match="no such image"):
        VisionWorker(camera("http://127.0.0.1:1/x"), reference_image=tmp_path / "none.png")


async def test_frames_come_as_jpeg_with_their_samples_when_asked(renderer, no_leaks, no_children):
    stage = Stage(empty=False)
    config = VisionConfig(gripper_region_px=GRIPPER_PX)
    with served(renderer, stage) as server:
        source = camera(server.url)
        async with VisionWorker(source, config, mode="single_frame") as plain:
            without = await plain.next_sample(timeout_s=2.0)
        async with VisionWorker(source, config, frame_jpeg_quality=85) as vision:
            samples = [await vision.next_sample(timeout_s=2.0) for _ in range(5)]
            stats = vision.stats()
    assert without.jpeg is None
    assert stats.frames_unsent == 0
    for sample in samples:
        assert sample.jpeg is not None
        image = cv2.imdecode(np.frombuffer(sample.jpeg, np.uint8), cv2.IMREAD_COLOR)
        assert image is not None
        assert image.shape == (480, 640, 3)
        assert 5_000 < len(sample.jpeg) < 200_000
    with pytest.raises(ConfigError, match="not 1-100"):
        VisionWorker(source, frame_jpeg_quality=0)


async def every_sample(vision: VisionWorker) -> None:
    while True:
        await vision.next_sample(timeout_s=2.0)


@contextlib.contextmanager
def socket_nobody_listens() -> Iterator[str]:
    """A URL on 127.0.0.1 whose port nothing listens on (bound, then closed)."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    yield f"http://127.0.0.1:{port}/stream.mjpg"
