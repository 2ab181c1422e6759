"""The ``[camera]`` section of the cell file: where frames come from and how the link is watched.

::

    [camera]
    source = "/dev/video0"  # or 0, "http://host:8081/stream.mjpg", "recording.mp4"
    fourcc = "MJPG"
    width_px = 640
    height_px = 480
    fps_hz = 25
    max_frame_age_s = 0.25
"""

from __future__ import annotations

from typing import Literal, Self

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from dlod.drivers.camera.codec import SourceSpec, fourcc_to_int, parse_source


class CameraConfig(BaseModel):
    """A camera: the source, the format asked of it, and the link supervision's timing."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    source: str = Field(description='device index ("0"), /dev path, URL or recording file')
    backend: Literal["auto", "v4l2", "ffmpeg"] = Field(
        "auto", description="OpenCV backend; auto is V4L2 for devices and FFmpeg otherwise"
    )
    width_px: int | None = Field(None, gt=0, le=16384, description="width asked of the device")
    height_px: int | None = Field(None, gt=0, le=16384, description="height asked of the device")
    fps_hz: float | None = Field(None, gt=0, le=1000, description="frame rate asked of the device")
    fourcc: str | None = Field(None, description='pixel format asked of the device, e.g. "MJPG"')
    max_frame_age_s: float = Field(
        0.5, gt=0, le=60, description="a newest frame older than this means the camera is stale"
    )
    open_timeout_s: float = Field(
        5.0, gt=0, le=300, description="the first frame must arrive within this, or open fails"
    )
    read_timeout_s: float = Field(
        2.0, gt=0, le=60, description="a read blocked this long counts as a failed link"
    )
    reconnect_initial_s: float = Field(
        0.1, gt=0, le=60, description="first wait before reopening a failed source"
    )
    reconnect_max_s: float = Field(
        5.0, gt=0, le=600, description="the wait doubles after each failed open up to this"
    )
    loop_file: bool = Field(False, description="replay a recording from the start at its end")

    @field_validator("source", mode="before")
    @classmethod
    def _source_as_text(cls, value: object) -> object:
        """A bare TOML integer (``source = 0``) is a device index."""
        return str(value) if isinstance(value, int) and not isinstance(value, bool) else value

    @field_validator("source")
    @classmethod
    def _source_parses(cls, value: str) -> str:
        """The source must parse (see codec.parse_source)."""
        parse_source(value)
        return value

    @field_validator("fourcc")
    @classmethod
    def _fourcc_is_four_chars(cls, value: str | None) -> str | None:
        """A fourcc is four printable ASCII characters."""
        if value is not None:
            fourcc_to_int(value)
        return value

    @model_validator(mode="after")
    def _backoff_grows(self) -> Self:
        """The back-off's ceiling is at least its start."""
        if self.reconnect_max_s < self.reconnect_initial_s:
            raise ValueError(
                f"reconnect_max_s ({self.reconnect_max_s}) is below "
                f"reconnect_initial_s ({self.reconnect_initial_s})"
            )
        return self

    @property
    def spec(self) -> SourceSpec:
        """The parsed source."""
        return parse_source(self.source)
