"""The camera's pure parts: source specs, fourcc codes, backends, and the [camera] section."""

from __future__ import annotations

from pathlib import Path

import cv2
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dlod.config import load_section
from dlod.drivers.camera.codec import (
    SourceKind,
    SourceSpec,
    backend_id,
    fourcc_to_int,
    fourcc_to_str,
    parse_source,
)
from dlod.drivers.camera.config import CameraConfig
from dlod.errors import ConfigError

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "camera.toml"


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("0", SourceSpec(SourceKind.DEVICE, 0)),
        (" 2 ", SourceSpec(SourceKind.DEVICE, 2)),
        ("/dev/video2", SourceSpec(SourceKind.DEVICE, "/dev/video2")),
        (
            "/dev/v4l/by-id/usb-cam-video-index0",
            SourceSpec(SourceKind.DEVICE, "/dev/v4l/by-id/usb-cam-video-index0"),
        ),
        (
            "http://127.0.0.1:8081/stream.mjpg",
            SourceSpec(SourceKind.URL, "http://127.0.0.1:8081/stream.mjpg"),
        ),
        ("rtsp://cam.local/1", SourceSpec(SourceKind.URL, "rtsp://cam.local/1")),
        ("run.avi", SourceSpec(SourceKind.FILE, "run.avi")),
        ("/data/run 1.mp4", SourceSpec(SourceKind.FILE, "/data/run 1.mp4")),
        ("/dev/videox", SourceSpec(SourceKind.FILE, "/dev/videox")),
    ],
)
def test_sources_parse_by_their_shape(text, expected):
    assert parse_source(text) == expected
    assert str(parse_source(text)) == text.strip()


@pytest.mark.parametrize(
    ("text", "message"), [("", "empty"), ("   ", "empty"), ("-1", "0 or more")]
)
def test_bad_sources_are_refused(text, message):
    with pytest.raises(ValueError, match=message):
        parse_source(text)


def test_fourcc_both_ways():
    assert fourcc_to_int("MJPG") == 0x47504A4D == cv2.VideoWriter.fourcc(*"MJPG")
    assert fourcc_to_str(1196444237.0) == "MJPG"  # as CAP_PROP_FOURCC reports it, a float
    assert fourcc_to_str(fourcc_to_int("YUYV")) == "YUYV"
    assert fourcc_to_str(0) == ""  # the source does not say
    assert fourcc_to_str(-1.0) == ""
    assert fourcc_to_str(float(1 << 32)) == ""
    assert fourcc_to_str(0x00000001) == "0x00000001"


@pytest.mark.parametrize("code", ["MJP", "MJPGX", "MJ\x00G", "ÄBCD", ""])
def test_bad_fourcc_is_refused(code):
    with pytest.raises(ValueError, match="four printable ASCII"):
        fourcc_to_int(code)


@given(
    st.text(alphabet=st.characters(min_codepoint=0x20, max_codepoint=0x7E), min_size=4, max_size=4)
)
def test_every_printable_fourcc_round_trips(code):
    assert fourcc_to_str(fourcc_to_int(code)) == code


@pytest.mark.parametrize(
    ("name", "kind", "expected"),
    [
        ("auto", SourceKind.DEVICE, cv2.CAP_V4L2),
        ("auto", SourceKind.URL, cv2.CAP_FFMPEG),
        ("auto", SourceKind.FILE, cv2.CAP_FFMPEG),
        ("v4l2", SourceKind.DEVICE, cv2.CAP_V4L2),
        ("ffmpeg", SourceKind.DEVICE, cv2.CAP_FFMPEG),
    ],
)
def test_backends(name, kind, expected):
    assert backend_id(name, kind) == expected


def test_the_example_cell_file_loads():
    config = load_section(EXAMPLE, "camera", CameraConfig)
    assert config.spec == SourceSpec(SourceKind.DEVICE, "/dev/video0")
    assert config.fourcc == "MJPG"
    assert config.max_frame_age_s == 0.25


def test_a_bare_integer_source_is_a_device_index(tmp_path):
    cell = tmp_path / "cell.toml"
    cell.write_text("[camera]\nsource = 1\n")
    assert load_section(cell, "camera", CameraConfig).spec == SourceSpec(SourceKind.DEVICE, 1)


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ('source = ""', r"camera.source: .*empty"),
        ('source = "0"\nfourcc = "MJPEG"', r"camera.fourcc: .*four printable"),
        ('source = "0"\nmax_frame_age_s = 0', r"camera.max_frame_age_s: .*greater than 0"),
        ('source = "0"\nbackend = "gstreamer"', r"camera.backend: "),
        ('source = "0"\nwidth = 640', r"camera.width: Extra inputs"),
        ('source = "0"\nreconnect_initial_s = 2\nreconnect_max_s = 1', r"camera: .*below"),
        ("fps_hz = 25", r"camera.source: Field required"),
    ],
)
def test_bad_sections_name_the_key(tmp_path, body, match):
    cell = tmp_path / "cell.toml"
    cell.write_text(f"[camera]\n{body}\n")
    with pytest.raises(ConfigError, match=match):
        load_section(cell, "camera", CameraConfig)
