"""The ``[robot]`` section of the cell file: where the RSI endpoint listens and what it may send.

Units are in the names: mm and deg for Cartesian corrections (base frame, RSI's X Y Z A B C),
deg for axis corrections, ms and s for times. Every limit is enforced by the endpoint *before*
a reply leaves (dlod/drivers/kuka_rsi/driver.py); keep them inside the controller's own
AXISCORR/POSCORR and monitor limits, so the controller never has to stop RSI.

::

    [robot]
    listen_host = "0.0.0.0"
    listen_port = 49152
    robot_host = "192.168.1.10"  # accept packets from this address only
    cycle_ms = 4.0  # #IPO_FAST
    mode = "relative"
"""

from __future__ import annotations

import ipaddress
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from dlod.drivers.kuka_rsi.codec import AXES, CARTESIAN, SenFormat

Triple = tuple[float, float, float]


class RsiConfig(BaseModel):
    """The RSI endpoint's settings (the ``[robot]`` section)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    listen_host: str = Field("0.0.0.0", description="address to bind (the ETHERNET IP_NUMBER)")  # noqa: S104
    listen_port: int = Field(49152, ge=0, le=65535, description="0 picks a free port (tests)")
    robot_host: str | None = Field(
        None, description="accept only this sender; None: lock onto the first until link lost"
    )
    cycle_ms: float = Field(12.0, gt=0, le=1000, description="the robot's cycle: 4 or 12 ms")
    sen_type: str = Field("ImFree", pattern=r"^[A-Za-z0-9_\-]{1,32}$", description="SENTYPE")
    mode: Literal["relative", "absolute"] = Field("relative", description="RSI_ON(#RELATIVE|...)")
    absolute_reference: Literal["setpoint", "actual"] = Field(
        "setpoint",
        description="absolute mode: ASPos/RSol (setpoint) or AIPos/RIst (actual) of the first "
        "full packet",
    )
    correction: Literal["cartesian", "axes"] = Field(
        "cartesian", description="RKorr X..C (mm, deg) or AKorr/AK A1..A6 (deg)"
    )
    correction_tag: str = Field("RKorr", pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")
    stop_tag: str | None = Field("Stop", pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")
    text_tag: str | None = Field("EStr", pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")
    text: str = Field("dlod", pattern=r"^[ -~]{0,80}$", description="EStr on the pendant")
    decimals: int = Field(6, ge=1, le=6)
    max_step_mm: float = Field(0.5, gt=0, le=50, description="per cycle, each of X Y Z")
    max_step_deg: float = Field(0.05, gt=0, le=5, description="per cycle, each of A B C or axis")
    max_total_mm: float = Field(100.0, gt=0, le=5000, description="from the start pose, each")
    max_total_deg: float = Field(5.0, gt=0, le=360, description="from the start pose, each")
    workspace_min_mm: Triple | None = Field(
        None,
        description="TCP box in base frame, X Y Z (Cartesian correction only). Checked against "
        "the start TCP + the correction sent, which assumes the KRL program holds still while "
        "RSI corrects (RSI_MOVECORR); if the <Rob> carries RIst, RIst + this cycle's step is "
        "checked too. A step toward the box is always allowed",
    )
    workspace_max_mm: Triple | None = Field(None, description="the box's other corner, X Y Z")
    link_lost_s: float = Field(
        0.5,
        gt=0,
        le=60,
        description="silence that declares the link lost; a new RSI run (new reference, totals "
        "from zero) starts only after it, so keep it below the controller's restart time "
        "(about 1 s from RSITimeout to the next RSI_ON)",
    )
    reply_warn_ms: float = Field(2.0, gt=0, description="replies slower than this are counted")
    send_stop_on_close: bool = Field(True, description="answer Stop=1 while closing")

    @field_validator("listen_host", "robot_host")
    @classmethod
    def _ip_address(cls, value: str | None) -> str | None:
        """Numeric addresses only: a name would need a DNS lookup in the packet path."""
        if value is not None:
            ipaddress.ip_address(value)
        return value

    @model_validator(mode="after")
    def _workspace(self) -> RsiConfig:
        """Both corners or neither, the lower below the upper."""
        low, high = self.workspace_min_mm, self.workspace_max_mm
        if (low is None) != (high is None):
            raise ValueError("give both workspace_min_mm and workspace_max_mm, or neither")
        if low is None or high is None:
            return self
        if not all(a < b for a, b in zip(low, high, strict=True)):
            raise ValueError("workspace_min_mm must be below workspace_max_mm on every axis")
        return self

    @property
    def names(self) -> tuple[str, ...]:
        """Attribute names of the correction element."""
        return CARTESIAN if self.correction == "cartesian" else AXES

    @property
    def max_step(self) -> tuple[float, ...]:
        """Per-cycle limit of each correction component (mm or deg)."""
        if self.correction == "axes":
            return (self.max_step_deg,) * 6
        return (self.max_step_mm,) * 3 + (self.max_step_deg,) * 3

    @property
    def max_total(self) -> tuple[float, ...]:
        """Limit of each component's total correction from the start pose (mm or deg)."""
        if self.correction == "axes":
            return (self.max_total_deg,) * 6
        return (self.max_total_mm,) * 3 + (self.max_total_deg,) * 3

    def sen_format(self) -> SenFormat:
        """The ``<Sen>`` writer these settings describe."""
        return SenFormat(
            sen_type=self.sen_type,
            correction_tag=self.correction_tag,
            correction_names=self.names,
            stop_tag=self.stop_tag,
            text_tag=self.text_tag,
            text=self.text,
            decimals=self.decimals,
        )
