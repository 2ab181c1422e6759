"""The fake camera: frames rendered from the plant's geometry, served like an IP camera.

Frames are BGR uint8 (as ``cv2.VideoCapture`` delivers them), rendered by :class:`Renderer`
through a :class:`PinholeCamera` with their ground truth (:class:`Rendering`: mask, centre
line, reference frame). :class:`FakeCamera` renders a scene source at 25 Hz on a clock, in
process; :class:`MjpegServer` serves it as an MJPEG stream over HTTP on 127.0.0.1::

    renderer = Renderer(PinholeCamera().looking_at((0, -0.5, 0.36), (0, 0, 0.08)))
    with FakeCamera(plant.scene, renderer) as camera, MjpegServer(camera) as server:
        capture = cv2.VideoCapture(server.url)
"""

from fakes.camera.model import PinholeCamera
from fakes.camera.render import RenderConfig, Renderer, Rendering
from fakes.camera.source import (
    Clock,
    FakeCamera,
    FakeCameraError,
    Frame,
    ManualClock,
    MonotonicClock,
)
from fakes.camera.stream import MjpegServer

__all__ = [
    "Clock",
    "FakeCamera",
    "FakeCameraError",
    "Frame",
    "ManualClock",
    "MjpegServer",
    "MonotonicClock",
    "PinholeCamera",
    "RenderConfig",
    "Renderer",
    "Rendering",
]
