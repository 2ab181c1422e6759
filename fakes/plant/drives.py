"""A robot's drives on the plant: each interpolation cycle's targets, and the plant stepped."""

from __future__ import annotations

import numpy as np

from fakes.plant.motion import FineInterpolation
from fakes.plant.plant import Plant
from fakes.scene import Points


class Drives:
    """The flange and the tool's turn and tilt going to each robot cycle's targets.

    With ``fine`` interpolation the servos move to a cycle's target along a straight line over
    the cycle (:class:`~fakes.plant.motion.FineInterpolation`), as a robot's drives do; without
    it they are set to the target at once, a step each cycle. Time is the plant's, counted from
    when the drives were made.
    """

    def __init__(self, plant: Plant, cycle_s: float, *, fine: bool = True) -> None:
        self.plant = plant
        self._zero_s = plant.time_s
        self._fine = fine
        self._turns = plant.config.yaw_joint
        self._tilts = plant.config.tilt_joint
        self._target_w_m = plant.flange_target_w_m()
        self._angles_rad = np.array([plant.yaw_target_rad(), plant.tilt_target_rad()])
        self._position = FineInterpolation(self._target_w_m, cycle_s)
        self._angles = FineInterpolation(self._angles_rad, cycle_s)  # yaw, tilt

    def now_s(self) -> float:
        """Seconds of plant time since the drives were made."""
        return self.plant.time_s - self._zero_s

    def new_cycle(
        self, target_w_m: Points, yaw_rad: float, tilt_rad: float, start_s: float | None = None
    ) -> None:
        """A robot cycle with these targets (yaw or tilt ignored without a joint) begins at
        ``start_s`` (drives' time; None: now)."""
        start = self.now_s() if start_s is None else start_s
        self._target_w_m = np.array(target_w_m, dtype=np.float64)
        self._angles_rad = np.array([yaw_rad, tilt_rad])
        self._position.new_cycle(start, self._target_w_m)
        self._angles.new_cycle(start, self._angles_rad)

    def step(self) -> None:
        """One physics step with the servos' targets at its start."""
        now = self.now_s()
        target = self._position.at(now) if self._fine else self._target_w_m
        yaw, tilt = (self._angles.at(now) if self._fine else self._angles_rad).tolist()
        self.plant.command_flange(
            target, yaw if self._turns else None, tilt if self._tilts else None
        )
        self.plant.step()
