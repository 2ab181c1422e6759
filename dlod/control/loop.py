"""The 100 Hz control loop: newest features -> detectors -> the running skill -> the motion.

::

    loop = ControlLoop(WallClock(0.01), cell, stream, SafetyMonitor(config))
    outcome = await loop.run(skill)  # until the skill is done, a limit trips or it is cancelled
    loop.stats()  # cycle time p50/p99/max, overruns

Each tick: :meth:`FeatureStream.tick <dlod.features.stream.FeatureStream.tick>` takes the
newest F/T values and steps the attached detectors; the safety monitor checks the newest tared
wrench and every device's age; the skill decides (go on, stop the move, done); listeners see
the tick (the recorder, live progress). A tripped limit or a cancelled run (Ctrl-C, SIGTERM)
stops the robot with a ramp and waits for standstill before returning or re-raising: the loop
never leaves a move running.

The cell (:class:`CellIO`) is the drivers in a real cell, or the simulation (``fakes``) in
simulated time; the loop is the same.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

from dlod.control.clock import Clock, ClockStats, Tick
from dlod.control.safety import SafetyMonitor, Trip
from dlod.control.sampler import MotionSampler
from dlod.control.trajectory import Phase, TiltMove, YawMove
from dlod.drivers.stats import LatencyStats, Percentiles
from dlod.features.stream import FeatureEvent, FeatureStream

STANDSTILL_TIMEOUT_S = 10.0
"""A stop ramp longer than this means the robot does not follow: the loop gives up waiting."""


class CellIO(Protocol):
    """What the control loop needs of a cell."""

    @property
    def sampler(self) -> MotionSampler:
        """The robot's motion command (the RSI endpoint samples it every robot cycle)."""
        ...

    def wrench(self) -> Sequence[float] | None:
        """The newest tared wrench (N, N·m, sensor frame), for the force limits."""
        ...

    def ages_s(self, now_s: float) -> Mapping[str, float]:
        """How old each device's newest value is (``"robot"``, ``"ft"``, ``"camera"``)."""
        ...


@dataclass
class TickContext:
    """What a skill sees at one tick."""

    tick: Tick
    events: list[FeatureEvent]
    sampler: MotionSampler
    stream: FeatureStream

    @property
    def now_s(self) -> float:
        """The tick's time (the clock's)."""
        return self.tick.now_s


@dataclass(frozen=True)
class Outcome:
    """How a skill (or the loop, for it) ended."""

    ok: bool
    reason: str
    trip: Trip | None = None
    details: Mapping[str, object] = field(default_factory=dict)


class Skill(Protocol):
    """A sensori-motor primitive run by the loop, one tick at a time."""

    name: str

    def begin(self, context: TickContext) -> None:
        """Start: the first tick (start the move, attach or reset detectors)."""
        ...

    def step(self, context: TickContext) -> Outcome | None:
        """One tick: None to go on, an outcome when done (the robot at standstill)."""
        ...


TickListener = Callable[[TickContext], None]


@dataclass(frozen=True)
class LoopStats:
    """How the loop kept its rate."""

    cycle: Percentiles  # the work of one tick
    clock: ClockStats


class ControlLoop:
    """Runs skills at the clock's rate; see the module docstring.

    :param on_tick: called after every tick with its context (keep it short).
    """

    def __init__(
        self,
        clock: Clock,
        cell: CellIO,
        stream: FeatureStream,
        safety: SafetyMonitor,
        *,
        on_tick: TickListener | None = None,
        devices: Sequence[str] = ("robot", "ft"),
    ) -> None:
        self.clock = clock
        self.cell = cell
        self.stream = stream
        self.safety = safety
        self.devices = tuple(devices)
        self._listeners = [on_tick] if on_tick is not None else []
        self._cycle = LatencyStats(capacity=100_000)
        self._started = 0.0

    def add_listener(self, listener: TickListener) -> None:
        """Call ``listener(context)`` after every tick."""
        self._listeners.append(listener)

    async def run(self, skill: Skill) -> Outcome:
        """Run ``skill`` to its end; a trip stops the robot and ends it (not ok)."""
        context = await self._next(skill_begins=skill)
        began_s = context.now_s
        try:
            while True:
                trip = self._safety(context)
                if trip is not None:
                    await self.stop_robot()
                    details = {"duration_s": context.now_s - began_s}  # as a skill's own end
                    return Outcome(False, f"safety stop: {trip}", trip=trip, details=details)
                outcome = skill.step(context)
                self._finish(context)
                if outcome is not None:
                    return outcome
                context = await self._next()
        except BaseException:  # cancelled (Ctrl-C, SIGTERM) or a bug: never leave it moving
            await asyncio.shield(self.stop_robot())
            raise

    async def idle_tick(self) -> Trip | None:
        """One tick without a skill (the robot holds still); a tripped limit is returned."""
        context = await self._next()
        trip = self._safety(context)
        self._finish(context)
        return trip

    async def stop_robot(self) -> None:
        """Ramp the move down and tick on until the robot stands still."""
        self.cell.sampler.stop(self._stop_decel())
        deadline_s = self.clock.now_s() + STANDSTILL_TIMEOUT_S
        while self.cell.sampler.phase not in (Phase.DONE, Phase.WAITING):
            if self.clock.now_s() > deadline_s:
                return
            self._finish(await self._next())

    def stats(self) -> LoopStats:
        """Cycle time and the clock's overruns so far."""
        return LoopStats(self._cycle.summary(), self.clock.stats())

    async def _next(self, skill_begins: Skill | None = None) -> TickContext:
        tick = await self.clock.tick()
        self._started = time.perf_counter()
        events = self.stream.tick(tick.now_s)
        context = TickContext(tick, events, self.cell.sampler, self.stream)
        if skill_begins is not None:
            skill_begins.begin(context)
        return context

    def _safety(self, context: TickContext) -> Trip | None:
        ages = self.cell.ages_s(context.now_s)
        watched = {device: ages[device] for device in self.devices if device in ages}
        return self.safety.check(context.now_s, self.cell.wrench(), watched)

    def _finish(self, context: TickContext) -> None:
        for listener in self._listeners:
            listener(context)
        self._cycle.add(time.perf_counter() - self._started)

    def _stop_decel(self) -> float:
        config = self.safety.config
        if isinstance(self.cell.sampler.move, YawMove | TiltMove):
            return config.stop_decel_deg_s2
        return config.stop_decel_mm_s2
