"""Camera: OpenCV capture (V4L2 device, URL, recording) in a worker thread, newest-frame driver.

``codec`` parses sources and fourcc codes, ``config`` is the ``[camera]`` section, ``source``
the capture thread, ``driver`` the asyncio stream, ``probe`` the ``dlod probe camera`` command.
"""

from dlod.drivers.camera.codec import SourceKind, SourceSpec, parse_source
from dlod.drivers.camera.config import CameraConfig
from dlod.drivers.camera.driver import Camera, CameraEvent, CameraEventKind, CameraStats
from dlod.drivers.camera.source import Frame, FrameSource, SourceState

__all__ = [
    "Camera",
    "CameraConfig",
    "CameraEvent",
    "CameraEventKind",
    "CameraStats",
    "Frame",
    "FrameSource",
    "SourceKind",
    "SourceSpec",
    "SourceState",
    "parse_source",
]
