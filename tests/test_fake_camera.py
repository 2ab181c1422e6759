"""The fake camera: pinhole projection, ground truth, image realism, pacing and the MJPEG stream."""

from __future__ import annotations

import contextlib
import itertools
import logging
import socket
import struct
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

from fakes.camera import (
    FakeCamera,
    FakeCameraError,
    ManualClock,
    MjpegServer,
    PinholeCamera,
    RenderConfig,
    Renderer,
    Rendering,
)
from fakes.camera.demo import box_part, demo_camera, demo_scene
from fakes.camera.raster import Lighting, draw_tube
from fakes.camera.stream import SEND_TIMEOUT_S
from fakes.scene import ConvexPart, SceneSnapshot

REAL_IMAGES = Path(__file__).resolve().parents[2] / "shared" / "data" / "real-images"

# Looking straight down from 0.6 m at the origin: world x to the right, world y up the image.
DOWN = PinholeCamera().looking_at((0.0, 0.0, 0.6), (0.0, 0.0, 0.0), up_w=(0.0, 1.0, 0.0))
QUIET = RenderConfig(read_noise=0.0, shot_noise=0.0, gain_drift=0.0, offset_drift=0.0)
HOSE_RADIUS_M = 0.003


def straight_hose(
    z_m: float = 0.1,
    parts: Sequence[ConvexPart] = (),
    time_s: float = 0.0,
    radius_m: float = HOSE_RADIUS_M,
) -> SceneSnapshot:
    """A hose along world x from -0.1 to 0.1 m at height z_m, seen from DOWN at depth 0.6 - z_m."""
    x = np.linspace(-0.1, 0.1, 21)
    centreline = np.stack([x, np.zeros_like(x), np.full_like(x, z_m)], axis=1)
    return SceneSnapshot(time_s, centreline, radius_m, tuple(parts), centreline[0] + [0, 0, 0.05])


def grey(image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    return np.asarray(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), dtype=np.uint8)


def iou(a: NDArray[np.bool_], b: NDArray[np.bool_]) -> float:
    return float((a & b).sum() / (a | b).sum())


def decode(jpeg: bytes) -> NDArray[np.uint8]:
    image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert image is not None
    return np.asarray(image, dtype=np.uint8)


@pytest.fixture(scope="module")
def down():
    return Renderer(DOWN)


@pytest.fixture(scope="module")
def demo():
    return Renderer(demo_camera())


@pytest.fixture(autouse=True)
def no_leaked_threads():
    before = set(threading.enumerate())
    yield
    leaked = [t for t in threading.enumerate() if t not in before and t.is_alive()]
    assert not leaked


# --- the pinhole model --------------------------------------------------------------------------


def test_projection_follows_the_pinhole_formula():
    camera = PinholeCamera(fx_px=800, fy_px=810, cx_px=300, cy_px=250).looking_at(
        (0.1, -0.5, 0.3), (0.0, 0.0, 0.05)
    )
    points = np.random.default_rng(0).uniform(-0.1, 0.1, (20, 3))
    x_c = points @ camera.rotation_cw.T + camera.tvec_cw_m
    expected = np.stack(
        [800 * x_c[:, 0] / x_c[:, 2] + 300, 810 * x_c[:, 1] / x_c[:, 2] + 250], axis=1
    )
    assert camera.project(points) == pytest.approx(expected, abs=1e-9)


def test_look_at_puts_the_target_at_the_principal_point_and_up_upwards():
    camera = PinholeCamera().looking_at((0.1, -0.5, 0.3), (0.0, 0.0, 0.05))
    rotation = camera.rotation_cw
    assert rotation @ rotation.T == pytest.approx(np.eye(3), abs=1e-12)
    assert np.linalg.det(rotation) == pytest.approx(1.0)
    assert camera.centre_w_m == pytest.approx([0.1, -0.5, 0.3], abs=1e-12)
    target, above = camera.project(np.array([[0.0, 0.0, 0.05], [0.0, 0.0, 0.10]]))
    assert target == pytest.approx([camera.cx_px, camera.cy_px], abs=1e-9)
    assert above[1] < target[1]


def test_known_points_land_where_the_straight_down_camera_puts_them():
    pixels = DOWN.project(np.array([[0.1, 0.0, 0.1], [0.0, 0.05, 0.1], [-0.02, -0.03, 0.3]]))
    # depth 0.5 m: 900 px * 0.1 m / 0.5 m = 180 px; depth 0.3 m: 900 * 0.02 / 0.3 = 60 px
    expected = np.array([[499.5, 239.5], [319.5, 149.5], [259.5, 329.5]])
    assert pixels == pytest.approx(expected, abs=1e-9)


def test_lens_distortion_follows_the_radial_model():
    k1, k2 = -0.2, 0.05
    camera = replace(DOWN, distortion=(k1, k2, 0.0, 0.0))
    points = np.array([[0.15, 0.1, 0.0], [-0.2, 0.05, 0.1], [0.0, 0.0, 0.2]])
    x_c = camera.to_camera(points)
    x, y = x_c[:, 0] / x_c[:, 2], x_c[:, 1] / x_c[:, 2]
    r2 = x**2 + y**2
    factor = 1 + k1 * r2 + k2 * r2**2
    expected = np.stack([900 * x * factor + 319.5, 900 * y * factor + 239.5], axis=1)
    assert camera.project(points) == pytest.approx(expected, abs=1e-9)
    rays = camera.normalised_rays()
    sample = rays[::60, ::80].reshape(-1, 2)
    back = camera.project_camera(np.column_stack([sample, np.ones(len(sample))]))
    u, v = np.meshgrid(np.arange(0, 640, 80), np.arange(0, 480, 60))
    assert back == pytest.approx(np.column_stack([u.ravel(), v.ravel()]), abs=1e-3)


# --- ground truth -------------------------------------------------------------------------------


def test_centre_line_ground_truth_is_the_projection(down):
    scene = straight_hose()
    rendering = down.render(scene)
    assert rendering.centreline_px == pytest.approx(DOWN.project(scene.dlo_centreline_w_m))
    assert rendering.centreline_visible.all()
    u, v = np.rint(rendering.centreline_px).astype(int).T
    assert (rendering.mask[v, u] == 255).all()


def test_mask_covers_the_projected_tube_and_nothing_else(down):
    rendering = down.render(straight_hose())
    mask = rendering.mask > 0
    width_px = 2 * 900 * HOSE_RADIUS_M / 0.5  # 10.8 px at 0.5 m
    columns = mask[:, 160:480].sum(axis=0)
    assert set(columns.tolist()) <= {10, 11}
    rows, cols = np.nonzero(mask)
    assert np.abs(rows - 239.5).max() <= width_px / 2
    assert cols.min() >= 139.5 - width_px / 2
    assert cols.max() <= 499.5 + width_px / 2
    u, v = np.meshgrid(np.arange(640), np.arange(480))
    along = np.clip(u, 139.5, 499.5)  # the pixel centres within the capsule around the axis
    capsule = np.hypot(u - along, v - 239.5) <= width_px / 2
    assert np.count_nonzero(mask != capsule) <= 4
    assert set(np.unique(rendering.mask).tolist()) == {0, 255}


def test_an_obstacle_between_camera_and_dlo_removes_mask_pixels(down):
    free = down.render(straight_hose())
    box = box_part("block", "block", (0.0, 0.0, 0.2), (0.04, 0.06, 0.02))
    hidden = down.render(straight_hose(parts=[box]))
    silhouette = np.zeros_like(free.mask)
    corners = DOWN.project(box.vertices_w_m)
    cv2.fillConvexPoly(silhouette, cv2.convexHull(np.rint(corners).astype(np.int32)), 255)
    pixel = np.ones((3, 3), np.uint8)
    inside, outside = cv2.erode(silhouette, pixel) > 0, cv2.dilate(silhouette, pixel) == 0
    removed = (free.mask > 0) & (hidden.mask == 0)
    assert removed.sum() > 500  # 0.04 m at 0.39 m: about 92 px of a 10 px wide hose
    assert not (removed & outside).any()
    assert not ((hidden.mask > 0) & inside).any()
    assert ((hidden.mask > 0) == (free.mask > 0))[outside].all()
    x = straight_hose().dlo_centreline_w_m[:, 0]
    assert not hidden.centreline_visible[np.abs(x) < 0.02].any()
    assert hidden.centreline_visible[np.abs(x) > 0.04].all()


def test_a_dlo_in_front_of_an_obstacle_stays_in_the_mask(down):
    box = box_part("block", "block", (0.0, 0.0, 0.03), (0.08, 0.06, 0.06))
    free = down.render(straight_hose(z_m=0.1))
    in_front = down.render(straight_hose(z_m=0.1, parts=[box]))
    assert np.array_equal(free.mask, in_front.mask)
    assert in_front.centreline_visible.all()


def test_a_dlo_crossing_itself_shows_the_strand_nearer_the_camera():
    lower = np.stack([np.linspace(-0.1, 0.1, 21), np.zeros(21), np.full(21, 0.10)], axis=1)
    upper = np.stack([np.zeros(17), np.linspace(0.06, -0.1, 17), np.full(17, 0.15)], axis=1)
    round_the_end = np.array([[0.1, 0.06, 0.15]])  # up and back, away from the crossing
    centreline = np.concatenate([lower, round_the_end, upper])
    lighting = Lighting(np.array([0.0, 0.0, 1.0]), 0.4, 0.0, 1.0, 0.0)
    tube = draw_tube(DOWN, centreline, HOSE_RADIUS_M, (100.0, 50.0, 20.0), lighting)
    assert tube is not None
    rows, cols = tube.region
    at_crossing = tube.depth_m[240 - rows.start, 320 - cols.start]  # (0, 0) of both strands
    assert at_crossing == pytest.approx(0.6 - 0.15 - HOSE_RADIUS_M, abs=2e-4)
    on_lower = tube.depth_m[240 - rows.start, 200 - cols.start]
    assert on_lower == pytest.approx(0.6 - 0.10 - HOSE_RADIUS_M, abs=2e-4)


def test_back_faces_are_culled_and_faces_shaded_by_their_normal(demo):
    box = demo_scene(0.0).parts[0]
    rendering = Renderer(demo_camera(), QUIET).render(replace(demo_scene(0.0), parts=(box,)))
    camera = demo_camera()
    top = camera.project(np.array([[0.07, 0.0, 0.07]]))[0]  # the top face's centre
    front = camera.project(np.array([[0.07, -0.045, 0.035]]))[0]  # the face towards the camera
    top_grey = float(grey(rendering.image_bgr)[int(top[1]), int(top[0])])
    front_grey = float(grey(rendering.image_bgr)[int(front[1]), int(front[0])])
    assert top_grey > front_grey + 20  # the lamp is above: the top face is lit more
    assert rendering.centreline_visible.all()


# --- realism: difference image, noise, blur, drift ---------------------------------------------


def test_difference_image_thresholded_near_its_mean_separates_the_dlo(demo):
    """The paper's segmentation: |frame - reference| binarised at a threshold near its mean.

    The DLO covers under 2 % of the image, so the mean itself sits in the noise; the threshold is
    the mean plus two standard deviations of the difference image. Measured IoU 0.90 to 0.91
    (4 instants, seeds 0 and 7); the bound 0.85 leaves room for about half of the one-pixel,
    blurred rim of the 9 px wide hose and for nothing else.
    """
    for time_s in (0.0, 0.7, 1.9, 3.1):
        rendering = demo.render(demo_scene(time_s))
        difference = cv2.absdiff(grey(rendering.image_bgr), grey(rendering.reference_bgr))
        threshold = difference.mean() + 2 * difference.std()
        mask = rendering.mask > 0
        assert iou(difference > threshold, mask) > 0.85
        near = cv2.dilate(rendering.mask, np.ones((5, 5), np.uint8)) > 0
        assert difference[~near].max() <= 15  # elsewhere only noise: measured at most 8


def test_sensor_noise_is_present_and_of_the_configured_size(demo):
    scene = demo_scene(0.0)
    first = demo.render(replace(scene, time_s=10.0)).reference_bgr.astype(float)
    second = demo.render(replace(scene, time_s=10.04)).reference_bgr.astype(float)
    noise = (second - first) / np.sqrt(2)
    config = demo.config
    expected = np.sqrt(config.read_noise**2 + config.shot_noise * first.mean())  # about 1.6
    assert noise.std() == pytest.approx(expected, rel=0.15)
    assert abs(noise.mean()) < 0.1
    quiet = Renderer(demo_camera(), QUIET)
    assert np.array_equal(
        quiet.render(replace(scene, time_s=10.0)).image_bgr,
        quiet.render(replace(scene, time_s=10.04)).image_bgr,
    )


def test_blur_is_present_and_slight():
    scene = demo_scene(0.0)
    blurred = Renderer(demo_camera(), QUIET).render(scene)
    sharp = Renderer(demo_camera(), replace(QUIET, blur_sigma_px=0.0)).render(scene)
    change = np.abs(blurred.image_bgr.astype(float) - sharp.image_bgr)
    assert change.max() > 20  # edges of the hose and the box are softened
    assert change.mean() < 1.5  # but the image as a whole hardly changes
    assert np.array_equal(blurred.mask, sharp.mask)  # ground truth is geometric
    edge = cv2.Laplacian(grey(sharp.image_bgr), cv2.CV_64F)
    soft = cv2.Laplacian(grey(blurred.image_bgr), cv2.CV_64F)
    assert 0.3 < np.abs(soft).sum() / np.abs(edge).sum() < 0.9


def test_illumination_drifts_slowly_and_within_bounds(demo):
    config = demo.config
    times = np.arange(0.0, 600.0, 0.04)
    gain, offset = np.array([demo.illumination(t) for t in times]).T
    assert np.abs(gain - 1).max() <= config.gain_drift
    assert np.abs(offset).max() <= config.offset_drift
    assert np.ptp(gain) > config.gain_drift
    assert np.ptp(offset) > config.offset_drift
    assert np.abs(np.diff(gain)).max() < 1e-3  # per 40 ms frame: a fraction of a grey level
    assert np.abs(np.diff(offset)).max() < 0.02
    scene = demo_scene(0.0)
    early = demo.render(replace(scene, time_s=0.0))
    late = demo.render(replace(scene, time_s=15.0))
    (g0, o0), (g1, o1) = demo.illumination(0.0), demo.illumination(15.0)
    signal = (early.reference_bgr.mean() - o0) / g0
    assert late.reference_bgr.mean() == pytest.approx(g1 * signal + o1, abs=0.3)
    away = cv2.dilate(late.mask, np.ones((9, 9), np.uint8)) == 0
    same_light = late.image_bgr.astype(float) - late.reference_bgr
    assert abs(same_light[away].mean()) < 0.1  # frame and reference share the illumination


def test_rendering_is_deterministic_for_a_seed_and_a_scene_time():
    scene = demo_scene(1.5)
    first = Renderer(demo_camera(), RenderConfig(seed=3)).render(scene)
    again = Renderer(demo_camera(), RenderConfig(seed=3))
    results: dict[str, Rendering] = {}
    worker = threading.Thread(target=lambda: results.update(second=again.render(scene)))
    worker.start()
    worker.join()
    second = results["second"]
    for field in ("image_bgr", "reference_bgr", "mask", "centreline_px", "centreline_visible"):
        assert np.array_equal(getattr(first, field), getattr(second, field)), field
    other_seed = Renderer(demo_camera(), RenderConfig(seed=4)).render(scene)
    assert not np.array_equal(first.reference_bgr, other_seed.reference_bgr)
    later = again.render(replace(scene, time_s=1.54))
    assert not np.array_equal(first.image_bgr, later.image_bgr)
    assert np.array_equal(first.mask, later.mask)


@pytest.mark.skipif(not REAL_IMAGES.is_dir(), reason="shared/data/real-images is not next to it")
def test_frames_segment_like_the_real_photograph(demo):
    """The photo's own segmentations (README: HSV H 90-130, S >= 90, V >= 30; Otsu on grey) work
    on a fake frame too, and background level and noise are of the same order.

    Measured: HSV rule IoU 0.93 (fake), Otsu 0.95 (photo) and 0.97 (fake); background grey 146
    and 156; high-pass noise 0.7 (the photo is a JPEG-smoothed webcam image) and 1.3.
    """
    photo = np.asarray(cv2.imread(str(REAL_IMAGES / "trackdlo-rope.png")), dtype=np.uint8)
    mask_file = str(REAL_IMAGES / "trackdlo-rope.mask.png")
    photo_mask = np.asarray(cv2.imread(mask_file, cv2.IMREAD_GRAYSCALE)) > 0
    fake = demo.render(replace(demo_scene(1.0), parts=()))
    fake_mask = fake.mask > 0
    hsv = cv2.inRange(
        cv2.cvtColor(fake.image_bgr, cv2.COLOR_BGR2HSV), (90, 90, 30), (130, 255, 255)
    )
    assert iou(hsv > 0, fake_mask) > 0.85
    for image, mask in ((photo, photo_mask), (fake.image_bgr, fake_mask)):
        g = grey(image)
        _, dark = cv2.threshold(g, 0, 255, cv2.THRESH_BINARY_INV + cv2.THRESH_OTSU)
        assert iou(dark > 0, mask) > 0.85
        background = cv2.dilate(mask.astype(np.uint8), np.ones((9, 9), np.uint8)) == 0
        assert 100 < g[background].mean() < 200
        assert g[mask].mean() < 0.5 * g[background].mean()
    photo_noise, fake_noise = (_high_pass_noise(image) for image in (photo, fake.image_bgr))
    assert photo_noise / 3 < fake_noise < 3 * photo_noise


def _high_pass_noise(image: NDArray[np.uint8]) -> float:
    g = grey(image).astype(np.float32)
    return float((g - cv2.GaussianBlur(g, (0, 0), 2))[100:140, 380:420].std())


# --- the in-process source ----------------------------------------------------------------------


def test_frames_are_paced_by_an_injected_clock(down):
    clock = ManualClock()
    scene_times = []

    def scene_source():
        scene_times.append(clock.now_s())
        return straight_hose(time_s=clock.now_s())

    with FakeCamera(scene_source, down, rate_hz=25, clock=clock) as camera:
        first = camera.wait_frame(timeout_s=5)
        assert first is not None
        assert (first.index, first.stamp_s) == (0, 0.0)
        clock.advance(0.02)
        assert camera.wait_frame(0, timeout_s=0.2) is None  # the next tick is at 0.04 s
        clock.advance(0.02)
        second = camera.wait_frame(0, timeout_s=5)
        assert second is not None
        assert second.index == 1
        assert second.stamp_s == pytest.approx(0.04)
        assert second.rendering.time_s == pytest.approx(0.04)
        clock.advance(0.2)  # five ticks at once: one frame, the rest skipped
        third = camera.wait_frame(1, timeout_s=5)
        assert third is not None
        assert third.stamp_s == pytest.approx(0.24)
        assert camera.wait_frame(2, timeout_s=0.2) is None
        assert camera.frames_skipped == 4
        assert camera.latest() is third
    assert len(scene_times) == 3


def test_frames_never_come_before_their_tick_on_the_wall_clock(down):
    camera = FakeCamera(lambda: straight_hose(), down, rate_hz=100)
    started_s = time.monotonic()
    with camera:
        frames = list(itertools.islice(camera, 4))
    assert [frame.index for frame in frames] == sorted({frame.index for frame in frames})
    for frame in frames:
        assert frame.stamp_s >= started_s + frame.index * camera.period_s
    assert camera.closed
    camera.close()  # twice is fine
    with pytest.raises(FakeCameraError):
        camera.start()


def test_a_failing_scene_source_reaches_the_consumer(down, caplog):
    def broken():
        raise RuntimeError("plant crashed")

    with FakeCamera(broken, down) as camera, pytest.raises(FakeCameraError) as error:
        camera.wait_frame(timeout_s=5)
    assert isinstance(error.value.__cause__, RuntimeError)
    assert "fake camera stopped" in caplog.text


# --- the MJPEG stream ---------------------------------------------------------------------------


@contextlib.contextmanager
def served(
    renderer: Renderer, scene: SceneSnapshot, rate_hz: float = 25.0
) -> Iterator[tuple[FakeCamera, MjpegServer]]:
    camera = FakeCamera(lambda: scene, renderer, rate_hz=rate_hz)
    with camera, MjpegServer(camera) as server:
        assert camera.wait_frame(timeout_s=5) is not None
        yield camera, server


def test_opencv_reads_the_stream_and_jpeg_loss_is_bounded(demo):
    """Measured at quality 90: mean error 1.5 grey levels, 99th percentile 6 (FFmpeg decoder)."""
    with served(demo, demo_scene(1.0)) as (camera, server):
        capture = cv2.VideoCapture(server.url)
        try:
            assert capture.isOpened()
            ok, decoded = capture.read()
        finally:
            capture.release()
        assert ok
        assert decoded.shape == (480, 640, 3)
        latest = camera.latest()
        assert latest is not None
        error = np.abs(decoded.astype(float) - latest.rendering.image_bgr)
        assert error.mean() < 2.5
        assert np.percentile(error, 99) <= 10


def test_several_clients_and_a_client_that_disconnects(down, caplog):
    caplog.set_level(logging.DEBUG, logger="fakes.camera")
    with served(down, straight_hose(), rate_hz=50) as (_, server):
        with _raw_client(server.port) as leaver:
            headers, parts = _read_stream(leaver, parts=2)
            assert b"multipart/x-mixed-replace; boundary=frame" in headers
            (index_a, jpeg_a), (index_b, _) = parts
            assert index_b > index_a
            assert decode(jpeg_a).shape == (480, 640, 3)
            leaver.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        captures = [cv2.VideoCapture(server.url) for _ in range(2)]
        try:
            for _ in range(3):
                for capture in captures:
                    ok, frame = capture.read()
                    assert ok
                    assert frame.shape == (480, 640, 3)
        finally:
            for capture in captures:
                capture.release()
        _wait_for(lambda: "left" in caplog.text)  # the handler saw the reset and ended
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]


def test_single_frame_and_unknown_paths(down):
    with served(down, straight_hose()) as (_, server):
        base = f"http://127.0.0.1:{server.port}"
        with urllib.request.urlopen(f"{base}/frame.jpg", timeout=5) as response:  # noqa: S310
            assert response.headers["Content-Type"] == "image/jpeg"
            jpeg = response.read()
        assert decode(jpeg).shape == (480, 640, 3)
        with pytest.raises(urllib.error.HTTPError) as error:
            urllib.request.urlopen(f"{base}/nothing", timeout=5)  # noqa: S310
        assert error.value.code == 404
        error.value.close()


def test_close_drops_a_stalled_client_and_releases_the_port(down):
    with served(down, straight_hose(), rate_hz=50) as (_, server):
        port = server.port
        stalled = _raw_client(port, receive_buffer=4096)
        try:
            time.sleep(0.3)  # the server fills the socket buffers and blocks in send
            started = time.monotonic()
            server.close()
            assert time.monotonic() - started < SEND_TIMEOUT_S / 2  # dropped, not timed out
            server.close()  # twice is fine
        finally:
            stalled.close()
    with pytest.raises(ConnectionRefusedError), socket.create_connection(("127.0.0.1", port), 1):
        pass


def _raw_client(port: int, receive_buffer: int | None = None) -> socket.socket:
    client = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    if receive_buffer is not None:
        client.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, receive_buffer)
    client.settimeout(5)
    client.connect(("127.0.0.1", port))
    client.sendall(b"GET /stream.mjpg HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
    return client


def _read_stream(client: socket.socket, parts: int) -> tuple[bytes, list[tuple[int, bytes]]]:
    """The response headers, then (X-Frame-Index, JPEG bytes) of the first parts."""
    data = b""
    while b"\r\n\r\n" not in data:
        data += client.recv(65536)
    headers, data = data.split(b"\r\n\r\n", 1)
    found: list[tuple[int, bytes]] = []
    while len(found) < parts:
        while data.count(b"\r\n\r\n") < 1:
            data += client.recv(65536)
        part_headers, data = data.split(b"\r\n\r\n", 1)
        fields = dict(
            line.split(": ", 1) for line in part_headers.decode().split("\r\n")[1:] if ": " in line
        )
        assert part_headers.startswith(b"--frame\r\n")
        assert fields["Content-Type"] == "image/jpeg"
        length = int(fields["Content-Length"])
        while len(data) < length + 2:
            data += client.recv(65536)
        assert data[length : length + 2] == b"\r\n"
        found.append((int(fields["X-Frame-Index"]), data[:length]))
        data = data[length + 2 :]
    return headers, found


def _wait_for(condition: Callable[[], bool], timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline
        time.sleep(0.02)
