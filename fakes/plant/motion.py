"""Smooth linear flange motions for scenarios: trapezoidal speed profiles between waypoints."""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from fakes.scene import Points


@dataclass(frozen=True)
class Move:
    """A straight flange move by ``offset_m`` (world frame), then a pause."""

    offset_m: tuple[float, float, float]
    speed_m_s: float = 0.005
    acceleration_m_s2: float = 0.02
    pause_s: float = 0.5

    def duration_s(self) -> float:
        """Time the move takes, pause included."""
        distance = float(np.linalg.norm(self.offset_m))
        return _profile_time(distance, self.speed_m_s, self.acceleration_m_s2) + self.pause_s

    def position_m(self, t_s: float) -> float:
        """Distance travelled after t_s (trapezoid, or triangle for short moves)."""
        distance = float(np.linalg.norm(self.offset_m))
        v, a = self.speed_m_s, self.acceleration_m_s2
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


def targets(start_w_m: Points, moves: Sequence[Move], period_s: float) -> Iterator[Points]:
    """Flange targets every ``period_s`` through all moves and their pauses."""
    here = np.asarray(start_w_m, dtype=float)
    for move in moves:
        direction = np.asarray(move.offset_m, dtype=float)
        distance = float(np.linalg.norm(direction))
        unit = direction / distance if distance > 0 else direction
        steps = max(1, round(move.duration_s() / period_s))
        for k in range(1, steps + 1):
            yield here + unit * move.position_m(k * period_s)
        here = here + direction
