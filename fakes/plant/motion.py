"""Smooth flange motions for scenarios: trapezoidal speed profiles between waypoints."""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from fakes.scene import Points


@dataclass(frozen=True)
class Move:
    """A straight flange move by ``offset_m`` (world frame) while the tool turns by ``yaw_deg``
    about the vertical through the flange (counter-clockwise seen from above) and tilts by
    ``tilt_deg`` about the plant's tilt axis (``PlantConfig.tilt_axis``), then a pause.

    Translation, turn and tilt follow one trapezoidal profile: the slowest of them at its own
    speed and acceleration sets the time and the others are scaled to it, so the flange moves on
    a straight line and the tool turns and tilts in proportion to the distance travelled.
    """

    offset_m: tuple[float, float, float]
    speed_m_s: float = 0.005
    acceleration_m_s2: float = 0.02
    pause_s: float = 0.5
    yaw_deg: float = 0.0
    yaw_speed_deg_s: float = 5.0
    yaw_acceleration_deg_s2: float = 20.0
    tilt_deg: float = 0.0
    tilt_speed_deg_s: float = 5.0
    tilt_acceleration_deg_s2: float = 20.0

    def duration_s(self) -> float:
        """Time the move takes, pause included."""
        return max(self._translation_s(), self._turn_s(), self._tilt_s()) + self.pause_s

    def position_m(self, t_s: float) -> float:
        """Distance travelled after t_s (trapezoid, or triangle for short moves)."""
        distance = float(np.linalg.norm(self.offset_m))
        lead = self._leader()
        if lead == "translation":
            return _travelled(distance, self.speed_m_s, self.acceleration_m_s2, t_s)
        return distance * self._share(lead, t_s)

    def yaw_at_deg(self, t_s: float) -> float:
        """The turn so far after t_s (deg), in proportion to the distance travelled."""
        return self._angle_at(self.yaw_deg, t_s)

    def tilt_at_deg(self, t_s: float) -> float:
        """The tilt so far after t_s (deg), in proportion to the distance travelled."""
        return self._angle_at(self.tilt_deg, t_s)

    def _angle_at(self, angle_deg: float, t_s: float) -> float:
        if angle_deg == 0.0:
            return 0.0
        lead = self._leader()
        if lead != "translation":
            return angle_deg * self._share(lead, t_s)
        distance = float(np.linalg.norm(self.offset_m))
        return angle_deg * self.position_m(t_s) / distance

    def _translation_s(self) -> float:
        distance = float(np.linalg.norm(self.offset_m))
        return _profile_time(distance, self.speed_m_s, self.acceleration_m_s2)

    def _turn_s(self) -> float:
        return _profile_time(abs(self.yaw_deg), self.yaw_speed_deg_s, self.yaw_acceleration_deg_s2)

    def _tilt_s(self) -> float:
        return _profile_time(
            abs(self.tilt_deg), self.tilt_speed_deg_s, self.tilt_acceleration_deg_s2
        )

    def _leader(self) -> str:
        """Which of translation, turn and tilt sets the time (the translation on a tie)."""
        lead, longest = "translation", self._translation_s()
        if self.yaw_deg != 0.0 and self._turn_s() > longest:
            lead, longest = "yaw", self._turn_s()
        if self.tilt_deg != 0.0 and self._tilt_s() > longest:
            lead = "tilt"
        return lead

    def _share(self, lead: str, t_s: float) -> float:
        """The share of the leading turn or tilt done after t_s, on its own profile."""
        if lead == "yaw":
            angle, speed, acceleration = (
                abs(self.yaw_deg),
                self.yaw_speed_deg_s,
                self.yaw_acceleration_deg_s2,
            )
        else:
            angle, speed, acceleration = (
                abs(self.tilt_deg),
                self.tilt_speed_deg_s,
                self.tilt_acceleration_deg_s2,
            )
        return _travelled(angle, speed, acceleration, t_s) / angle


def _travelled(distance: float, speed: float, acceleration: float, t_s: float) -> float:
    """How far a trapezoidal profile over ``distance`` has gone after ``t_s``."""
    v, a = speed, acceleration
    ramp = min(v / a, math.sqrt(distance / a))
    peak = a * ramp
    cruise = max(0.0, (distance - a * ramp * ramp) / peak) if peak > 0 else 0.0
    if t_s <= ramp:
        return 0.5 * a * t_s * t_s
    if t_s <= ramp + cruise:
        return 0.5 * a * ramp * ramp + peak * (t_s - ramp)
    t_down = min(t_s - ramp - cruise, ramp)
    return min(
        distance, 0.5 * a * ramp * ramp + peak * cruise + peak * t_down - 0.5 * a * t_down**2
    )


def _profile_time(distance: float, speed: float, acceleration: float) -> float:
    ramp = min(speed / acceleration, math.sqrt(distance / acceleration))
    peak = acceleration * ramp
    cruise = max(0.0, (distance - acceleration * ramp * ramp) / peak) if peak > 0 else 0.0
    return 2 * ramp + cruise


def poses(
    start_w_m: Points, moves: Sequence[Move], period_s: float, start_yaw_rad: float = 0.0
) -> Iterator[tuple[Points, float]]:
    """Flange targets and yaw targets (rad) every ``period_s`` through all moves and pauses."""
    for position, yaw, _ in tool_poses(start_w_m, moves, period_s, start_yaw_rad):
        yield position, yaw


def tool_poses(
    start_w_m: Points,
    moves: Sequence[Move],
    period_s: float,
    start_yaw_rad: float = 0.0,
    start_tilt_rad: float = 0.0,
) -> Iterator[tuple[Points, float, float]]:
    """Flange targets, yaw and tilt targets (rad) every ``period_s`` through all moves."""
    here = np.asarray(start_w_m, dtype=float)
    yaw, tilt = start_yaw_rad, start_tilt_rad
    for move in moves:
        direction = np.asarray(move.offset_m, dtype=float)
        distance = float(np.linalg.norm(direction))
        unit = direction / distance if distance > 0 else direction
        steps = max(1, round(move.duration_s() / period_s))
        for k in range(1, steps + 1):
            t_s = k * period_s
            yield (
                here + unit * move.position_m(t_s),
                yaw + math.radians(move.yaw_at_deg(t_s)),
                tilt + math.radians(move.tilt_at_deg(t_s)),
            )
        here = here + direction
        yaw += math.radians(move.yaw_deg)
        tilt += math.radians(move.tilt_deg)


def targets(start_w_m: Points, moves: Sequence[Move], period_s: float) -> Iterator[Points]:
    """Flange targets every ``period_s`` through all moves and their pauses."""
    for position, _ in poses(start_w_m, moves, period_s):
        yield position


class FineInterpolation:
    """A robot's targets, one per interpolation cycle, handed to the plant's servos along a
    straight line over the cycle, as a robot controller's fine interpolation does between its
    interpolation cycles, rather than as steps: 12 ms steps (0.12 mm at 10 mm/s) shake a DLO
    pressed on an obstacle with a ripple in |M| at the 83 Hz cycle rate that a real cell's
    drives do not make (``docs/skills.md``)."""

    def __init__(self, start_w_m: Points, cycle_s: float) -> None:
        self.cycle_s = cycle_s
        self._from_w_m = np.array(start_w_m, dtype=np.float64)
        self._to_w_m = self._from_w_m.copy()
        self._start_s = -math.inf

    def new_cycle(self, t_s: float, target_w_m: Points) -> None:
        """A cycle begins at ``t_s`` with its target: go there from where the line is now."""
        self._from_w_m = self.at(t_s)
        self._to_w_m = np.array(target_w_m, dtype=np.float64)
        self._start_s = t_s

    def at(self, t_s: float) -> Points:
        """The servos' target at ``t_s``."""
        share = min(1.0, max(0.0, (t_s - self._start_s) / self.cycle_s))
        return self._from_w_m + share * (self._to_w_m - self._from_w_m)
