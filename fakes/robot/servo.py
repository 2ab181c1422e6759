"""The drives: the actual TCP follows the commanded one through a limited second-order lag."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from fakes.robot.config import ServoConfig

SUBSTEP_S = 0.001
"""Integration step; ω·dt stays below 0.1 for time constants down to 10 ms."""


BRAKING_SHARE = 0.8
"""Braking on the speed cap's curve uses this share of the acceleration limit (margin)."""


class ServoLag:
    """Position loop over a velocity loop: critically damped, ``time constant = 1/ω``.

    In the linear range ``x'' = ω² (target - x) - 2 ω x'``, so a ramp is followed ``2/ω``
    behind. The speed demand is capped at the limit and at a braking curve (stop within the
    error at 80 % of the acceleration limit), so a long step is approached at full speed and
    without overshoot.
    """

    def __init__(self, config: ServoConfig, start: NDArray[np.float64], cycle_s: float) -> None:
        omega = 1.0 / config.time_constant_s
        self._position_gain = omega / 2.0  # 1/s
        self._velocity_time_s = 1.0 / (2.0 * omega)
        self._substeps = max(1, math.ceil(cycle_s / SUBSTEP_S))
        self._dt_s = cycle_s / self._substeps
        self._max_speed = np.array([config.max_speed_mm_s] * 3 + [config.max_speed_deg_s] * 3)
        self._max_accel = np.array([config.max_accel_mm_s2] * 3 + [config.max_accel_deg_s2] * 3)
        self._braking_accel = BRAKING_SHARE * self._max_accel
        self.position = np.array(start, dtype=np.float64)
        self.velocity = np.zeros_like(self.position)

    def step(self, target: NDArray[np.float64]) -> NDArray[np.float64]:
        """Follow ``target`` for one cycle; the new position."""
        dt_s = self._dt_s
        for _ in range(self._substeps):
            error = target - self.position
            cap = np.minimum(self._max_speed, self._braking_speed(np.abs(error)))
            demand = np.clip(self._position_gain * error, -cap, cap)
            accel = (demand - self.velocity) / self._velocity_time_s
            np.clip(accel, -self._max_accel, self._max_accel, out=accel)
            self.velocity += accel * dt_s
            self.position += self.velocity * dt_s
        return self.position

    def _braking_speed(self, distance: NDArray[np.float64]) -> NDArray[np.float64]:
        """The speed v that stops within ``distance``: v τ_v + v² / (2 a) = distance."""
        a, tau = self._braking_accel, self._velocity_time_s
        return a * (np.sqrt(tau * tau + 2.0 * distance / a) - tau)

    def halt(self) -> None:
        """The brakes are applied: no more motion."""
        self.velocity[:] = 0.0
