"""The RSI endpoint's motion command: the active move, sampled once per robot cycle.

::

    sampler = MotionSampler(cycle_s=0.012)
    endpoint = RsiEndpoint(config, command=sampler)  # relative mode
    sampler.start(LinearMove(...))  # from the next robot cycle on
    sampler.stop()  # a ramp to standstill from the speed it has
    sampler.phase, sampler.travel, sampler.offset  # where the move is, for the control loop

The robot's packets are the robot's clock: each call (one ``<Rob>``) advances the sampler's
time by one cycle and returns the increment from the previous target to this cycle's (relative
mode: X, Y, Z in mm, A, B, C in deg). Starting, stopping or replacing a move only swaps
the profile the next packet samples; the reply stays a few multiplications. Everything runs on
the event loop (the packet handler and the control loop both), so nothing is locked.
"""

from __future__ import annotations

import math

from dlod.control.trajectory import ZERO, Move, Offset, Phase, Profile
from dlod.drivers.kuka_rsi.codec import RobState

STOP_DECEL_FACTOR = 2.0
"""A stop ramp brakes this many times harder than the move's own acceleration by default."""


class MotionSampler:
    """The motion command of the RSI endpoint in relative mode (see the module docstring).

    :param cycle_s: the robot's interpolation cycle (4 or 12 ms).
    """

    def __init__(self, cycle_s: float) -> None:
        if not cycle_s > 0:
            raise ValueError(f"the robot's cycle must be positive, not {cycle_s}")
        self.cycle_s = cycle_s
        self._cycles = 0
        self._move: Move | None = None
        self._profile: Profile | None = None
        self._base: Offset = ZERO  # what was sent when the move started
        self._sent: Offset = ZERO  # what was sent so far, from the sampler's start

    def __call__(self, state: RobState) -> tuple[float, ...]:
        """The correction for one robot cycle: six values, relative."""
        self._cycles += 1
        if self._move is None or self._profile is None:
            return (0.0,) * 6
        target = _plus(self._base, self._move.offset(self._profile, self.now_s))
        if not all(math.isfinite(v) for v in target):
            return (0.0,) * 6  # never reached: moves are validated; the endpoint refuses NaN too
        step = tuple(t - s for t, s in zip(target, self._sent, strict=True))
        self._sent = target
        return step

    @property
    def now_s(self) -> float:
        """The robot's time: cycles answered times the cycle."""
        return self._cycles * self.cycle_s

    def start(self, move: Move) -> Profile:
        """Begin ``move`` at the next robot cycle (replacing any move, which should be done)."""
        self._move, self._base = move, self._sent
        self._profile = move.profile(self.now_s)
        return self._profile

    def stop(self, decel: float | None = None) -> None:
        """Ramp the move down to standstill from now (mm/s², or deg/s² for a turn; by default
        twice the move's acceleration)."""
        if self._move is None or self._profile is None:
            return
        decel = decel or STOP_DECEL_FACTOR * self._move.accel
        self._profile = self._profile.stopped(self.now_s, decel)

    @property
    def move(self) -> Move | None:
        """The move being run (or the last one)."""
        return self._move

    @property
    def phase(self) -> Phase:
        """Where the move is now (DONE when there is none)."""
        return Phase.DONE if self._profile is None else self._profile.phase(self.now_s)

    @property
    def travel(self) -> float:
        """How far the move has gone (mm, or deg for a turn)."""
        return 0.0 if self._profile is None else self._profile.travel_mm(self.now_s)

    @property
    def speed(self) -> float:
        """Its speed now (mm/s, or deg/s)."""
        return 0.0 if self._profile is None else self._profile.speed_mm_s(self.now_s)

    @property
    def offset(self) -> Offset:
        """Everything sent since the sampler started: x, y, z (mm), a, b, c (deg), base frame."""
        return self._sent


def _plus(a: Offset, b: Offset) -> Offset:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3], a[4] + b[4], a[5] + b[5])
