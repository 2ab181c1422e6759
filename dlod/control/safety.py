"""Limits no skill can override: speed, acceleration, travel, force and moment, device ages.

The ``[control]`` section of the cell file (:class:`ControlConfig`) holds them. Two checks:

- :meth:`SafetyMonitor.check_move` before a move starts: its speed, acceleration and travel
  within the limits, its whole path inside the workspace box, nothing NaN. A refused move
  never starts (:class:`~dlod.errors.SafetyLimitError`).
- :meth:`SafetyMonitor.check` every control tick: |F| and |M| of the newest tared wrench under
  their limits, each device's newest value younger than its maximum age. A trip is returned
  (not raised): the loop stops the robot with a ramp and ends the task with the trip's report.

The RSI endpoint clamps every reply as well (per-cycle step, total correction, workspace; see
:mod:`dlod.drivers.kuka_rsi.driver`): the limits here are the planning side of the same rule.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from pydantic import BaseModel, ConfigDict, Field, model_validator

from dlod.control.trajectory import ZERO, Move, Offset, TiltMove, YawMove
from dlod.errors import SafetyLimitError

DEVICE = "control"


class ControlConfig(BaseModel):
    """The ``[control]`` section: the loop's rate and the cell's safety limits."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    rate_hz: float = Field(100.0, gt=0, le=1000, description="the control loop (paper: 10 ms)")
    max_speed_mm_s: float = Field(50.0, gt=0, le=250, description="any move's cruise speed")
    max_accel_mm_s2: float = Field(500.0, gt=0, le=5000)
    max_yaw_speed_deg_s: float = Field(20.0, gt=0, le=90)
    max_yaw_accel_deg_s2: float = Field(100.0, gt=0, le=1000)
    max_tilt_speed_deg_s: float = Field(10.0, gt=0, le=90, description="B, about a pivot")
    max_tilt_accel_deg_s2: float = Field(100.0, gt=0, le=1000)
    max_travel_mm: float = Field(300.0, gt=0, le=2000, description="any one move")
    stop_decel_mm_s2: float = Field(500.0, gt=0, le=10_000, description="the stop ramp")
    stop_decel_deg_s2: float = Field(100.0, gt=0, le=1000)
    max_force_n: float = Field(20.0, gt=0, description="|F| of the tared wrench: stop above")
    max_moment_nm: float = Field(2.0, gt=0, description="|M| of the tared wrench: stop above")
    workspace_min_mm: tuple[float, float, float] | None = Field(
        None, description="TCP box relative to the TCP at the task's start, base frame"
    )
    workspace_max_mm: tuple[float, float, float] | None = None
    robot_max_age_s: float = Field(0.1, gt=0, description="newest <Rob> at most this old")
    ft_max_age_s: float = Field(0.05, gt=0, description="newest F/T sample at most this old")
    camera_max_age_s: float = Field(0.25, gt=0, description="when the task uses vision")

    @model_validator(mode="after")
    def _box(self) -> ControlConfig:
        low, high = self.workspace_min_mm, self.workspace_max_mm
        if (low is None) != (high is None):
            raise ValueError("give both workspace_min_mm and workspace_max_mm, or neither")
        pairs = zip(low or (), high or (), strict=True)
        if not all(a < b for a, b in pairs):
            raise ValueError("workspace_min_mm must be below workspace_max_mm on every axis")
        return self

    @property
    def period_s(self) -> float:
        """The control tick."""
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class Trip:
    """A limit broken during a move: what, by how much, when."""

    limit: str  # "max_force_n", "ft_max_age_s", ...
    value: float
    allowed: float
    t_s: float

    def __str__(self) -> str:
        return f"{self.limit}: {self.value:.4g} > {self.allowed:.4g} at t = {self.t_s:.3f} s"

    def error(self) -> SafetyLimitError:
        """The trip as the project's error."""
        return SafetyLimitError(DEVICE, self.limit, self.value, str(self))


class SafetyMonitor:
    """The cell's limits, applied to moves before they start and to every tick."""

    def __init__(self, config: ControlConfig) -> None:
        self.config = config

    def check_move(self, move: Move, start: Offset = ZERO) -> None:
        """Refuse a move that breaks a limit or leaves the workspace from ``start`` (the TCP's
        offset from the task's start). A tilt's TCP, going round its pivot, is held to the
        linear limits too.

        :raises ~dlod.errors.SafetyLimitError: naming the limit.
        """
        c = self.config
        if isinstance(move, YawMove):
            self._at_most("max_yaw_speed_deg_s", move.speed_deg_s, c.max_yaw_speed_deg_s)
            self._at_most("max_yaw_accel_deg_s2", move.accel_deg_s2, c.max_yaw_accel_deg_s2)
            return
        if isinstance(move, TiltMove):
            self._at_most("max_tilt_speed_deg_s", move.speed_deg_s, c.max_tilt_speed_deg_s)
            self._at_most("max_tilt_accel_deg_s2", move.accel_deg_s2, c.max_tilt_accel_deg_s2)
            self._at_most("max_speed_mm_s", move.tcp_speed_mm_s(), c.max_speed_mm_s)
            self._inside_box(move.path_mm(), start)
            return
        self._at_most("max_speed_mm_s", move.speed_mm_s, c.max_speed_mm_s)
        self._at_most("max_accel_mm_s2", move.accel_mm_s2, c.max_accel_mm_s2)
        self._at_most("max_travel_mm", move.max_travel_mm, c.max_travel_mm)
        end = tuple(move.max_travel_mm * c for c in move.direction)
        self._inside_box([(0.0, 0.0, 0.0), end], start)

    def check(
        self,
        t_s: float,
        wrench: Sequence[float] | None,
        ages_s: Mapping[str, float],
    ) -> Trip | None:
        """The first limit broken now, or None: |F|, |M| of ``wrench`` (the newest tared F/T
        sample, N and N·m; None when there is none) and each device's age (``"robot"``,
        ``"ft"``, ``"camera"``: only the devices given are checked)."""
        c = self.config
        for device, age in ages_s.items():
            allowed = getattr(c, f"{device}_max_age_s")
            if not age <= allowed:  # NaN and inf trip too
                return Trip(f"{device}_max_age_s", age, allowed, t_s)
        if wrench is None:
            return None
        force = math.sqrt(sum(v * v for v in wrench[:3]))
        moment = math.sqrt(sum(v * v for v in wrench[3:6]))
        if not force <= c.max_force_n:
            return Trip("max_force_n", force, c.max_force_n, t_s)
        if not moment <= c.max_moment_nm:
            return Trip("max_moment_nm", moment, c.max_moment_nm, t_s)
        return None

    def _inside_box(self, path_mm: Sequence[Sequence[float]], start: Offset) -> None:
        """Every point of ``path_mm`` (from the move's start; a straight line stays in a box if
        both its ends do) inside the workspace."""
        low, high = self.config.workspace_min_mm, self.config.workspace_max_mm
        if low is None or high is None:
            return
        for point in path_mm:
            for axis, (lo, hi) in enumerate(zip(low, high, strict=True)):
                value = start[axis] + point[axis]
                if not lo <= value <= hi:
                    name = "xyz"[axis]
                    raise SafetyLimitError(
                        DEVICE,
                        "workspace",
                        value,
                        f"the move would take {name} to {value:.1f} mm, outside "
                        f"[{lo:.1f}, {hi:.1f}] mm",
                    )

    @staticmethod
    def _at_most(limit: str, value: float, allowed: float) -> None:
        if not value <= allowed:
            raise SafetyLimitError(DEVICE, limit, value, f"{limit}: {value:g} > {allowed:g}")
