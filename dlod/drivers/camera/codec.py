"""Pure conversions for the camera: source specs, V4L2 fourcc codes, backend names.

No I/O here: text and numbers in, typed values out (and back), tested with tables. Frames are
decoded by OpenCV's FFmpeg or V4L2 backend inside the capture; the one JPEG step of ours is
:func:`encode_jpeg`, for recordings.
"""

from __future__ import annotations

import enum
import re
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

_DEVICE_PATH = re.compile(r"/dev/video\d+|/dev/v4l/.+")
_URL = re.compile(r"[a-zA-Z][a-zA-Z0-9+.-]*://.+")


class SourceKind(enum.Enum):
    """Where frames come from."""

    DEVICE = "device"  # a V4L2 device: an index (0 = /dev/video0) or a /dev path
    URL = "url"  # anything FFmpeg opens by URL: HTTP MJPEG, RTSP, ...
    FILE = "file"  # a recording


@dataclass(frozen=True)
class SourceSpec:
    """A parsed source: its kind and what OpenCV is given (an int index or a string)."""

    kind: SourceKind
    target: int | str

    def __str__(self) -> str:
        return str(self.target)


def parse_source(text: str) -> SourceSpec:
    """``"0"`` and ``"/dev/video2"`` are devices, ``"scheme://..."`` a URL, anything else a file.

    :raises ValueError: the text is empty or a negative index.
    """
    text = text.strip()
    if not text:
        raise ValueError("the camera source is empty")
    if text.lstrip("-").isdigit():
        index = int(text)
        if index < 0:
            raise ValueError(f"a device index is 0 or more, not {index}")
        return SourceSpec(SourceKind.DEVICE, index)
    if _DEVICE_PATH.fullmatch(text):
        return SourceSpec(SourceKind.DEVICE, text)
    if _URL.fullmatch(text):
        return SourceSpec(SourceKind.URL, text)
    return SourceSpec(SourceKind.FILE, text)


def fourcc_to_int(code: str) -> int:
    """The V4L2 pixel format ``"MJPG"`` as the integer OpenCV's CAP_PROP_FOURCC takes.

    :raises ValueError: not four printable ASCII characters.
    """
    if len(code) != 4 or not all(" " <= c <= "~" for c in code):
        raise ValueError(f"a fourcc is four printable ASCII characters, not {code!r}")
    return int.from_bytes(code.encode("ascii"), "little")


def fourcc_to_str(value: float) -> str:
    """CAP_PROP_FOURCC's value (a float in OpenCV's API) as text; ``""`` when unknown (0)."""
    number = int(value)
    if number <= 0 or number >= 1 << 32:
        return ""
    text = number.to_bytes(4, "little").decode("latin-1")
    return text if all(" " <= c <= "~" for c in text) else f"0x{number:08x}"


BACKENDS = {"auto": cv2.CAP_ANY, "v4l2": cv2.CAP_V4L2, "ffmpeg": cv2.CAP_FFMPEG}
"""Config names of OpenCV's capture backends; ``auto`` means V4L2 for devices, FFmpeg else."""


def backend_id(name: str, kind: SourceKind) -> int:
    """The cv2.CAP_* constant for a backend name and a source kind."""
    if name == "auto":
        return cv2.CAP_V4L2 if kind is SourceKind.DEVICE else cv2.CAP_FFMPEG
    return BACKENDS[name]


def encode_jpeg(image: NDArray[np.uint8], quality: int) -> bytes | None:
    """A BGR or grey image as JPEG of ``quality`` (1-100); None if OpenCV cannot encode it."""
    try:
        ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    except cv2.error:
        return None
    return data.tobytes() if ok else None
