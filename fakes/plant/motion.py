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
    about the vertical through the flange (counter-clockwise seen from above), then a pause.

    Translation and turn follow one trapezoidal profile: the slower of the two at its own speed
    and acceleration sets the time and the other is scaled to it, so the flange moves on a
    straight line and the tool turns in proportion to the distance travelled.
    """

    offset_m: tuple[float, float, float]
    speed_m_s: float = 0.005
    acceleration_m_s2: float = 0.02
    pause_s: float = 0.5
    yaw_deg: float = 0.0
    yaw_speed_deg_s: float = 5.0
    yaw_acceleration_deg_s2: float = 20.0

    def duration_s(self) -> float:
        """Time the move takes, pause included."""
        return max(self._translation_s(), self._turn_s()) + self.pause_s

    def position_m(self, t_s: float) -> float:
        """Distance travelled after t_s (trapezoid, or triangle for short moves)."""
        distance = float(np.linalg.norm(self.offset_m))
        if self._turn_leads():
            return distance * self._turned(t_s)
        return _travelled(distance, self.speed_m_s, self.acceleration_m_s2, t_s)

    def yaw_at_deg(self, t_s: float) -> float:
        """The turn so far after t_s (deg), in proportion to the distance travelled."""
        if self.yaw_deg == 0.0:
            return 0.0
        if self._turn_leads():
            return self.yaw_deg * self._turned(t_s)
        distance = float(np.linalg.norm(self.offset_m))
        return self.yaw_deg * self.position_m(t_s) / distance

    def _translation_s(self) -> float:
        distance = float(np.linalg.norm(self.offset_m))
        return _profile_time(distance, self.speed_m_s, self.acceleration_m_s2)

    def _turn_s(self) -> float:
        return _profile_time(abs(self.yaw_deg), self.yaw_speed_deg_s, self.yaw_acceleration_deg_s2)

    def _turn_leads(self) -> bool:
        return self.yaw_deg != 0.0 and self._turn_s() > self._translation_s()

    def _turned(self, t_s: float) -> float:
        """The share of the turn done after t_s, on the turn's own profile."""
        angle = abs(self.yaw_deg)
        done = _travelled(angle, self.yaw_speed_deg_s, self.yaw_acceleration_deg_s2, t_s)
        return done / angle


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
    here = np.asarray(start_w_m, dtype=float)
    yaw = start_yaw_rad
    for move in moves:
        direction = np.asarray(move.offset_m, dtype=float)
        distance = float(np.linalg.norm(direction))
        unit = direction / distance if distance > 0 else direction
        steps = max(1, round(move.duration_s() / period_s))
        for k in range(1, steps + 1):
            t_s = k * period_s
            yield here + unit * move.position_m(t_s), yaw + math.radians(move.yaw_at_deg(t_s))
        here = here + direction
        yaw += math.radians(move.yaw_deg)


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
