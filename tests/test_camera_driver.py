"""The camera driver against the fake camera's MJPEG stream over HTTP, recordings, and faults."""

from __future__ import annotations

import asyncio
import contextlib
import glob
import logging
import os
import socket
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest

from dlod.drivers.camera import Camera, CameraConfig, CameraEventKind, Frame, SourceState
from dlod.errors import ConfigError, DeviceError, DeviceTimeoutError, LinkLostError
from fakes.camera import FakeCamera, MjpegServer, Renderer
from fakes.camera import Frame as FakeFrame
from fakes.camera.demo import demo_camera, demo_scene

RATE_HZ = 25.0
PERIOD_S = 1.0 / RATE_HZ
FAST_RECONNECT = {"reconnect_initial_s": 0.05, "reconnect_max_s": 0.2}


@pytest.fixture(scope="module")
def renderer():
    return Renderer(demo_camera())


@contextlib.contextmanager
def fake_camera(renderer: Renderer, rate_hz: float = RATE_HZ) -> Iterator[FakeCamera]:
    """The in-process fake camera, rendering the demo scene on the wall clock."""
    started = time.monotonic()
    with FakeCamera(
        lambda: demo_scene(time.monotonic() - started), renderer, rate_hz=rate_hz
    ) as cam:
        assert cam.wait_frame(timeout_s=5) is not None
        yield cam


@contextlib.contextmanager
def served(renderer: Renderer, rate_hz: float = RATE_HZ) -> Iterator[MjpegServer]:
    """The fake camera as an IP camera on 127.0.0.1."""
    with fake_camera(renderer, rate_hz) as cam, MjpegServer(cam) as server:
        yield server


def config(source: str, **changes: object) -> CameraConfig:
    return CameraConfig.model_validate({"source": source, "open_timeout_s": 5.0, **changes})


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def record(path: Path, frames: int, fps: float = 50.0) -> Path:
    """A short MJPEG recording whose frame k has grey level 10 k (so frames can be told apart)."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), fps, (160, 120))
    assert writer.isOpened()
    try:
        for k in range(frames):
            writer.write(np.full((120, 160, 3), 10 * k, np.uint8))
    finally:
        writer.release()
    return path


def grey_level(frame: Frame) -> int:
    return round(float(frame.image.mean()) / 10)


async def wait_until(condition, timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "condition not met in time"
        await asyncio.sleep(0.01)


async def test_frames_from_the_mjpeg_stream(renderer, no_leaks):
    with served(renderer) as server:
        async with Camera(config(server.url)) as camera:
            frames = [await camera.next_frame(timeout_s=1.0) for _ in range(6)]
            stats = camera.stats()
    assert all(frame.image.shape == (480, 640, 3) for frame in frames)
    assert all(frame.image.dtype == np.uint8 for frame in frames)
    indexes = [frame.index for frame in frames]
    assert indexes == sorted(set(indexes))
    stamps = np.array([frame.capture_s for frame in frames])
    assert np.all(np.diff(stamps) > 0)
    assert np.median(np.diff(stamps)) == pytest.approx(PERIOD_S, abs=0.01)
    assert (stats.width_px, stats.height_px, stats.fourcc) == (640, 480, "MJPG")
    assert stats.state is SourceState.STREAMING
    assert stats.received >= 6
    assert stats.reconnects == stats.open_failures == stats.read_failures == 0
    assert stats.interval.p50_s == pytest.approx(PERIOD_S, abs=0.01)
    assert stats.age_s < 0.2


async def test_a_slow_consumer_gets_the_newest_frame_and_drops_are_counted(renderer, no_leaks):
    with served(renderer) as server:
        async with Camera(config(server.url)) as camera:
            first = await camera.next_frame(timeout_s=1.0)
            await asyncio.sleep(0.5)  # about 12 frames come and go meanwhile
            newest = await camera.next_frame(timeout_s=1.0)
            source_newest = camera.stats()
            after = await camera.next_frame(timeout_s=1.0)
    assert newest.index - first.index >= 8  # no backlog: not the frame after the first
    assert 0 < time.monotonic() - newest.capture_s < 1.0  # stamped on the monotonic clock
    assert source_newest.dropped >= newest.index - first.index - 2
    assert after.index > newest.index
    assert after.capture_s - newest.capture_s < 3 * PERIOD_S  # it waited for a new one


async def test_the_stream_survives_the_server_going_away(renderer, no_leaks, caplog):
    caplog.set_level(logging.INFO, logger="dlod.drivers.camera")
    with fake_camera(renderer) as cam:
        server = MjpegServer(cam).start()
        port, url = server.port, server.url
        settings = config(url, max_frame_age_s=0.2, **FAST_RECONNECT)
        try:
            async with Camera(settings) as camera:
                before = await camera.next_frame(timeout_s=1.0)
                server.close()  # holds this loop 0.1 s: the events must still come in order
                await wait_until(lambda: camera.stats().open_failures >= 3)
                with pytest.raises(DeviceTimeoutError, match="no reply to a new frame"):
                    await camera.next_frame(timeout_s=0.1)
                await wait_until(lambda: camera.stale)
                with pytest.raises(LinkLostError, match=r"newest is .* ms old") as lost:
                    camera.fresh()
                assert lost.value.silence_s is not None
                assert lost.value.silence_s > 0.2
                await asyncio.sleep(0.6)  # back-off: 0.05, 0.1, 0.2, 0.2, ... s
                down = camera.stats()
                server = MjpegServer(cam, port=port).start()
                again = await camera.next_frame(timeout_s=3.0)
                await wait_until(lambda: not camera.stale)
                assert camera.fresh().index >= again.index
                stats = camera.stats()
                events = camera.pending_events()
        finally:
            server.close()
    assert down.state is SourceState.OPENING
    assert down.read_failures == 1
    assert 4 <= down.open_failures <= 10  # doubling back-off; without it, hundreds
    assert "cannot open" in (down.last_error or "")
    assert again.index > before.index
    assert again.capture_s > before.capture_s
    assert stats.reconnects == 1
    assert stats.link_losses == 1
    assert stats.state is SourceState.STREAMING
    assert "link lost: no frame for" in caplog.text
    assert "link restored: frames again" in caplog.text
    kinds = [event.kind for event in events]
    assert kinds[0] is CameraEventKind.READ_FAILED
    assert kinds.count(CameraEventKind.OPEN_FAILED) == stats.open_failures
    assert kinds.count(CameraEventKind.LINK_LOST) == kinds.count(CameraEventKind.RECONNECTED) == 1
    lost_at = kinds.index(CameraEventKind.LINK_LOST)
    assert kinds.index(CameraEventKind.RECONNECTED) > lost_at
    assert kinds[-1] is CameraEventKind.LINK_RESTORED
    assert all(
        e.error is not None
        for e in events
        if e.kind is not CameraEventKind.RECONNECTED and e.kind is not CameraEventKind.LINK_RESTORED
    )


async def test_a_source_that_never_opens_is_a_clear_timeout(no_leaks):
    url = f"http://127.0.0.1:{free_port()}/stream.mjpg"
    started = time.monotonic()
    with pytest.raises(DeviceTimeoutError, match=f"opening {url} within 500 ms") as failed:
        async with Camera(config(url, open_timeout_s=0.5, **FAST_RECONNECT)):
            pass
    assert time.monotonic() - started < 1.5
    assert isinstance(failed.value, TimeoutError)
    assert "OpenCV cannot open" in str(failed.value)


async def test_a_missing_recording_is_a_config_error(tmp_path, no_leaks):
    with pytest.raises(ConfigError, match="no such recording"):
        async with Camera(config(str(tmp_path / "missing.avi"))):
            pass


async def test_a_recording_plays_at_its_rate_and_ends(tmp_path, no_leaks):
    path = record(tmp_path / "run.avi", frames=12, fps=50.0)
    async with Camera(config(str(path))) as camera:
        frames = [frame async for frame in camera]
        stats = camera.stats()
        with pytest.raises(LinkLostError, match="ended"):
            await camera.next_frame()
    assert [grey_level(frame) for frame in frames] == list(range(12))
    assert [frame.index for frame in frames] == list(range(12))
    stamps = np.array([frame.capture_s for frame in frames])
    assert np.all(np.diff(stamps) > 0)
    assert np.median(np.diff(stamps)) == pytest.approx(0.02, abs=0.005)
    assert stats.state is SourceState.ENDED
    assert stats.dropped == 0
    assert stats.read_failures == 0  # the end of a recording is not a failure


async def test_a_looped_recording_starts_again(tmp_path, no_leaks):
    path = record(tmp_path / "run.avi", frames=5, fps=100.0)
    async with Camera(config(str(path), loop_file=True)) as camera:
        levels = [grey_level(await camera.next_frame(timeout_s=1.0)) for _ in range(12)]
        assert camera.stats().reconnects == 0
    assert levels[:5] == [0, 1, 2, 3, 4]
    assert levels[5:10] == [0, 1, 2, 3, 4]


async def test_close_is_idempotent_and_ends_waiting_consumers(renderer, no_leaks):
    with served(renderer) as server:
        camera = Camera(config(server.url))
        await camera.open()
        frames: list[Frame] = []

        async def consume() -> None:
            async for frame in camera:
                frames.append(frame)  # noqa: PERF401 - seen while iterating

        consumer = asyncio.create_task(consume(), name="test: consumer")
        await wait_until(lambda: len(frames) >= 3)
        await camera.close()
        await asyncio.wait_for(consumer, 1.0)  # the iteration ended, no error
        await camera.close()
        with pytest.raises(LinkLostError, match="closed"):
            await camera.next_frame()
        with pytest.raises(DeviceError, match="opens once"):
            await camera.open()
    assert len(frames) >= 3


async def test_tasks_threads_and_errors_carry_the_name(renderer, no_leaks):
    with served(renderer) as server:
        async with Camera(config(server.url), name="hand camera") as camera:
            tasks = {task.get_name() for task in asyncio.all_tasks()}
            threads = {thread.name for thread in threading.enumerate()}
        with pytest.raises(LinkLostError, match=r"^hand camera: the camera is closed"):
            await camera.next_frame()
    assert "hand camera: watchdog" in tasks
    assert "hand camera: capture" in threads


async def test_before_open_frames_are_an_error_and_the_stats_say_nothing_came():
    camera = Camera(config("0"))
    with pytest.raises(DeviceError, match="camera: the driver is not open"):
        await camera.next_frame()
    with pytest.raises(LinkLostError, match="no value yet"):
        camera.fresh()
    stats = camera.stats()
    assert (stats.received, stats.link_up, stats.age_s) == (0, False, float("inf"))
    assert stats.as_dict()["age_ms"] is None


VIDEO_DEVICES = sorted(glob.glob("/dev/video*"))


@pytest.mark.hardware
async def test_a_v4l2_device_delivers_frames(no_leaks):
    assert VIDEO_DEVICES, "--hardware was given, but there is no /dev/video* here"
    settings = config(VIDEO_DEVICES[0], fourcc="MJPG", width_px=640, height_px=480)
    async with Camera(settings) as camera:
        frames = [await camera.next_frame(timeout_s=2.0) for _ in range(5)]
        stats = camera.stats()
    assert all(frame.image.ndim in (2, 3) for frame in frames)
    assert stats.width_px > 0
    assert stats.height_px > 0


class ScriptedCapture:
    """A capture that delivers ``frames`` frames, then fails (``None``: never fails)."""

    def __init__(self, frames: int | None, opened: bool = True, period_s: float = 0.005) -> None:
        self.left = frames
        self.opened = opened
        self.period_s = period_s
        self.released = False
        self.grabbing = threading.Event()  # set while a grab blocks

    def isOpened(self) -> bool:  # noqa: N802 - OpenCV's name
        return self.opened

    def grab(self) -> bool:
        self.grabbing.set()
        time.sleep(self.period_s)
        self.grabbing.clear()
        if self.left is not None:
            if self.left <= 0:
                return False
            self.left -= 1
        return True

    def retrieve(self) -> tuple[bool, np.ndarray]:
        return True, np.zeros((4, 6, 3), np.uint8)

    def get(self, prop_id: int) -> float:
        return {cv2.CAP_PROP_FRAME_WIDTH: 6.0, cv2.CAP_PROP_FRAME_HEIGHT: 4.0}.get(prop_id, 0.0)

    def set(self, prop_id: int, value: float) -> bool:
        return False

    def release(self) -> None:
        self.released = True


class Script:
    """An opener that hands out the scripted captures in turn (an exception is raised)."""

    def __init__(self, *steps: ScriptedCapture | Exception) -> None:
        self.steps = list(steps)
        self.opened_s: list[float] = []
        self.captures: list[ScriptedCapture] = []

    def __call__(self, config: CameraConfig) -> ScriptedCapture:
        self.opened_s.append(time.monotonic())
        step = self.steps.pop(0) if len(self.steps) > 1 else self.steps[0]
        if isinstance(step, Exception):
            raise step
        self.captures.append(step)
        return step


async def test_failures_are_counted_and_the_link_comes_back(no_leaks):
    script = Script(
        ScriptedCapture(frames=3),  # then the read fails
        ScriptedCapture(frames=0, opened=False),
        cv2.error("no such device"),
        ScriptedCapture(frames=None),
    )
    settings = config("0", reconnect_initial_s=0.01, reconnect_max_s=0.02)
    async with Camera(settings, opener=script) as camera:
        await wait_until(lambda: camera.stats().reconnects == 1)
        frame = await camera.next_frame(timeout_s=1.0)
        stats = camera.stats()
    assert (stats.read_failures, stats.open_failures, stats.reconnects) == (1, 2, 1)
    assert "no such device" in (stats.last_error or "")
    assert (frame.width_px, frame.height_px) == (6, 4)
    assert (stats.width_px, stats.height_px, stats.fourcc, stats.source_fps_hz) == (6, 4, "", 0)
    assert all(capture.released for capture in script.captures)


async def test_the_back_off_doubles_up_to_its_ceiling(no_leaks):
    script = Script(ScriptedCapture(frames=0, opened=False))
    settings = config("0", open_timeout_s=0.45, reconnect_initial_s=0.02, reconnect_max_s=0.08)
    with pytest.raises(DeviceTimeoutError):
        async with Camera(settings, opener=script):
            pass
    waits = np.diff(script.opened_s)
    assert len(waits) >= 5
    assert waits[:4] == pytest.approx([0.02, 0.04, 0.08, 0.08], abs=0.015)
    assert np.all(waits[3:] < 0.08 + 0.03)


class FakeCameraCapture:
    """The in-process fake camera behind the capture interface: no HTTP, no JPEG."""

    def __init__(self, camera: FakeCamera) -> None:
        self.camera = camera
        self.frame: FakeFrame | None = None

    def isOpened(self) -> bool:  # noqa: N802 - OpenCV's name
        return not self.camera.closed

    def grab(self) -> bool:
        after = -1 if self.frame is None else self.frame.index
        self.frame = self.camera.wait_frame(after, timeout_s=1.0)
        return self.frame is not None

    def retrieve(self) -> tuple[bool, np.ndarray | None]:
        return (
            self.frame is not None,
            None if self.frame is None else self.frame.rendering.image_bgr,
        )

    def get(self, prop_id: int) -> float:
        return {cv2.CAP_PROP_FPS: RATE_HZ}.get(prop_id, 0.0)

    def set(self, prop_id: int, value: float) -> bool:
        return False

    def release(self) -> None:
        pass


async def test_the_in_process_fake_camera_as_a_backend(renderer, no_leaks):
    with fake_camera(renderer) as cam:
        async with Camera(config("0"), opener=lambda _: FakeCameraCapture(cam)) as camera:
            frame = await camera.next_frame(timeout_s=1.0)
            newest = cam.latest()
            stats = camera.stats()
    assert newest is not None
    assert newest.index - 1 <= frame.index <= newest.index
    assert frame.image.shape == (480, 640, 3)
    assert stats.source_fps_hz == RATE_HZ


async def test_a_missing_v4l2_device_never_opens(no_leaks, monkeypatch):
    monkeypatch.setenv("OPENCV_VIDEOIO_V4L_SELECT_TIMEOUT", "")  # restored (or removed) after
    monkeypatch.delenv("OPENCV_VIDEOIO_V4L_SELECT_TIMEOUT")
    with pytest.raises(DeviceTimeoutError, match="opening /dev/video99 within 300 ms"):
        async with Camera(config("/dev/video99", open_timeout_s=0.3, read_timeout_s=1.5)):
            pass
    assert os.environ["OPENCV_VIDEOIO_V4L_SELECT_TIMEOUT"] == "2"  # whole seconds, rounded up


async def test_an_unexpected_error_in_the_worker_is_raised_not_hung(no_leaks, caplog):
    script = Script(RuntimeError("a bug in the opener"))
    with pytest.raises(DeviceError, match="capture failed: RuntimeError: a bug in the opener"):
        async with Camera(config("0"), opener=script):
            pass
    assert "capture failed" in caplog.text
    assert len(script.opened_s) == 1  # not retried


async def test_frames_from_the_whole_cell_in_a_subprocess(no_leaks):
    """``python -m fakes.cell``: the plant's camera, served from another process."""
    argv = ["--scenario", "end-onto-face", "--rsi", "127.0.0.1:9", "--can", "virtual:cam-test"]
    cell = await asyncio.create_subprocess_exec(
        *[sys.executable, "-m", "fakes.cell", *argv, "--camera-port", "0", "--seconds", "30"],
        stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.DEVNULL,
    )
    try:
        assert cell.stdout is not None
        lines = [(await cell.stdout.readline()).decode().strip() for _ in range(3)]
        endpoints = dict(line.split(": ", 1) for line in lines)
        async with Camera(config(endpoints["camera"])) as camera:
            frames = [await camera.next_frame(timeout_s=1.0) for _ in range(5)]
            stats = camera.stats()
    finally:
        cell.terminate()
        await cell.wait()
    assert all(frame.image.shape == (480, 640, 3) for frame in frames)
    assert np.all(np.diff([frame.capture_s for frame in frames]) > 0)
    assert stats.fourcc == "MJPG"
    assert stats.dropped == 0


class StallingMjpegServer:
    """Serves MJPEG by hand: the first client gets three frames and then silence, later ones
    a frame every 20 ms (a camera that freezes, and one that works after a reconnect)."""

    def __init__(self) -> None:
        self.jpeg = cv2.imencode(".jpg", np.zeros((48, 64, 3), np.uint8))[1].tobytes()
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.listener.settimeout(0.05)
        self.url = f"http://127.0.0.1:{self.listener.getsockname()[1]}/stream.mjpg"
        self.stop = threading.Event()
        self.clients = 0
        self.thread = threading.Thread(target=self._serve, name="test: stalling mjpeg")

    def __enter__(self) -> StallingMjpegServer:
        self.thread.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop.set()
        self.thread.join()
        self.listener.close()

    def _serve(self) -> None:
        while not self.stop.is_set():
            try:
                client, _ = self.listener.accept()
            except TimeoutError:
                continue
            with client:
                self.clients += 1
                self._answer(client, frames=3 if self.clients == 1 else None)

    def _answer(self, client: socket.socket, frames: int | None) -> None:
        client.recv(4096)
        head = b"HTTP/1.0 200 OK\r\nContent-Type: multipart/x-mixed-replace; boundary=frame\r\n"
        part = b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\n\r\n" % len(self.jpeg)
        with contextlib.suppress(OSError):  # the driver hung up
            client.sendall(head + b"\r\n")
            sent = 0
            while not self.stop.wait(0.02):
                if frames is None or sent < frames:
                    client.sendall(part + self.jpeg + b"\r\n")
                    sent += 1
                elif self._hung_up(client):
                    return  # stalled until the driver gave up

    @staticmethod
    def _hung_up(client: socket.socket) -> bool:
        try:
            return client.recv(1, socket.MSG_DONTWAIT | socket.MSG_PEEK) == b""
        except BlockingIOError:
            return False


async def test_a_frozen_stream_times_out_and_is_reopened(no_leaks):
    with StallingMjpegServer() as server:
        settings = config(server.url, read_timeout_s=0.4, max_frame_age_s=0.2, **FAST_RECONNECT)
        async with Camera(settings) as camera:
            await wait_until(lambda: camera.stats().reconnects == 1)
            frame = await camera.next_frame(timeout_s=1.0)
            stats = camera.stats()
    assert frame.image.shape == (48, 64, 3)
    assert server.clients == 2
    assert stats.read_failures == 1
    assert stats.link_losses == 1
    assert "reading" in (stats.last_error or "")


async def test_a_cancelled_close_never_blocks_the_loop_and_the_worker_still_ends(no_leaks):
    capture = ScriptedCapture(frames=None, period_s=0.3)  # each grab blocks 0.3 s
    camera = Camera(config("0"), opener=Script(capture))
    await camera.open()
    await wait_until(capture.grabbing.is_set)  # the worker is in a read (not still starting)
    closing = asyncio.create_task(camera.close(), name="test: close")
    await asyncio.sleep(0.02)
    cancelled_at = time.monotonic()
    closing.cancel()
    with pytest.raises(asyncio.CancelledError):
        await closing
    assert time.monotonic() - cancelled_at < 0.15  # not the rest of the 0.3 s read
    await wait_until(
        lambda: not any(thread.name == "camera: capture" for thread in threading.enumerate())
    )
    await camera.close()
