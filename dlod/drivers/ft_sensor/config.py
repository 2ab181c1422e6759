"""The ``[ft]`` section of the cell file: bus, sensor, timing, tare, gravity and filter.

::

    [ft]
    base_id = 0x20
    poll_rate_hz = 500
    [ft.bus]
    interface = "socketcand"
    channel = "can0"
    host = "127.0.0.1"
    port = 29536

Load it with ``dlod.config.load_section(path, "ft", FtConfig)``.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

BusOption = str | int | float | bool


class BusConfig(BaseModel):
    """A python-can bus: ``can.Bus(interface=..., channel=..., **options)``.

    ``host``, ``port`` and ``tcp_tune`` are socketcand's (``tcp_tune`` must stay on: 0.7 ms
    round trip instead of 45 ms); ``bitrate`` is passed to interfaces that set it (slcan, PCAN,
    Kvaser; socketcan takes it from the system). ``options`` holds any other keyword argument
    of the interface (``sleep_after_open = 0`` for slcan in tests).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    interface: str = Field("socketcand", min_length=1)
    channel: str = Field("can0", min_length=1)
    host: str | None = None
    port: int | None = Field(None, ge=1, le=65535)
    tcp_tune: bool = True
    bitrate: int | None = Field(None, gt=0, le=1_000_000)
    receive_own_messages: bool = False
    options: dict[str, BusOption] = Field(default_factory=dict)

    def kwargs(self) -> dict[str, Any]:
        """The keyword arguments of ``can.Bus``."""
        kwargs: dict[str, Any] = {"interface": self.interface, "channel": self.channel}
        if self.interface == "socketcand":
            kwargs["host"] = self.host or "127.0.0.1"
            kwargs["port"] = self.port or 29536
            kwargs["tcp_tune"] = self.tcp_tune
        if self.bitrate is not None:
            kwargs["bitrate"] = self.bitrate
        if self.receive_own_messages:
            kwargs["receive_own_messages"] = True
        kwargs.update(self.options)
        return kwargs


class GravityConfig(BaseModel):
    """Static gravity compensation of the tool behind the sensor, in the sensor frame S.

    The tool's weight ``m·g`` acts at its centre of mass ``c``: ``F = m·g_S``, ``T = c × F``.
    ``gravity_s_m_s2`` is gravity expressed in S; it is constant while the robot only
    translates, and :meth:`FtDriver.set_gravity` changes it after a rotation. Sign convention:
    the wrench the tool exerts on the sensor, as the sensor reads it.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    tool_mass_kg: float = Field(ge=0.0, le=100.0)
    centre_of_mass_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gravity_s_m_s2: tuple[float, float, float] = (0.0, 0.0, -9.81)


class FilterConfig(BaseModel):
    """Smoothing of the tared wrench: none, a moving average, or a first-order low pass."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["none", "moving_average", "low_pass"] = "none"
    window_samples: int = Field(8, ge=1, le=10_000)
    cutoff_hz: float = Field(20.0, gt=0.0, le=10_000.0)


class FtConfig(BaseModel):
    """The F/T sensor of the cell: where it is, how it is read and what is done to its samples.

    Times carry their unit in the name. ``mode = "poll"`` (ATI's way) asks for a reading at
    ``poll_rate_hz``; ``mode = "stream"`` uses the project's non-ATI extension (opcode 0xA)
    with ``stream_period_s`` (the sensor takes whole milliseconds, 1..65535).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    bus: BusConfig = Field(default_factory=BusConfig)
    base_id: int = Field(0x20, ge=0, le=0x7F)
    calibration_slot: int = Field(0, ge=0, le=15)
    mode: Literal["poll", "stream"] = "poll"
    poll_rate_hz: float = Field(500.0, gt=0.0, le=4000.0)
    stream_period_s: float = Field(0.002, ge=0.001, le=65.535)
    reply_timeout_s: float = Field(0.1, gt=0.0, le=10.0)
    start_up_retries: int = Field(2, ge=0, le=100)
    tare_samples: int = Field(100, ge=1, le=100_000)
    tare_on_start: bool = False
    gravity: GravityConfig | None = None
    filter: FilterConfig = Field(default_factory=FilterConfig)
    gauge_jump_counts: int | None = Field(None, ge=1, le=65535)
    """Report a gauge that moves more than this between two readings (a knock, a slipped
    mounting); ATI calls unloaded jumps above 80 counts abnormal. None: not watched."""
    stale_max_age_s: float = Field(0.05, gt=0.0, le=60.0)
    link_lost_s: float = Field(0.5, gt=0.0, le=60.0)
    reconnect_interval_s: float = Field(0.5, gt=0.0, le=60.0)

    @field_validator("stream_period_s")
    @classmethod
    def _whole_milliseconds(cls, period_s: float) -> float:
        if abs(period_s * 1000.0 - round(period_s * 1000.0)) > 1e-6:
            raise ValueError("must be whole milliseconds: the sensor's stream period is in ms")
        return period_s

    @model_validator(mode="after")
    def _link_lost_after_a_timeout(self) -> FtConfig:
        if self.link_lost_s < self.reply_timeout_s:
            raise ValueError("link_lost_s must be at least reply_timeout_s")
        return self

    @property
    def stream_wire_ms(self) -> int:
        """``stream_period_s`` as the sensor takes it: whole milliseconds."""
        return round(self.stream_period_s * 1000.0)

    @property
    def sample_period_s(self) -> float:
        """The period samples are expected at."""
        if self.mode == "stream":
            return self.stream_period_s
        return 1.0 / self.poll_rate_hz
