"""Guarded moves as pure functions of time: a trapezoidal speed profile along a straight line
(or about the vertical), and the controlled stop ramp that replaces its rest.

::

    move = LinearMove(direction=(0, 0, -1), speed_mm_s=10, accel_mm_s2=50, max_travel_mm=40)
    profile = move.profile(t0_s=0.0)
    profile.travel_mm(t_s), profile.speed_mm_s(t_s), profile.phase(t_s)
    profile = profile.stopped(t_s, decel_mm_s2=100)  # from here: a ramp to standstill
    move.offset(profile, t_s)  # (x, y, z, a): mm, mm, mm, deg from the move's start

A profile is a short tuple of segments of constant acceleration, so evaluating it is a few
multiplications (the RSI endpoint samples it inside its packet handler). It is one distance
over time: mm along a :class:`LinearMove`'s unit direction in the robot's base frame, or
degrees about the base Z axis for a :class:`YawMove` (the names say mm; for a yaw read deg).
Times are the sampler's clock (the robot's cycles, see :mod:`dlod.control.sampler`).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from pydantic import BaseModel, ConfigDict, Field, field_validator

Vector3 = tuple[float, float, float]


class Phase(enum.Enum):
    """Where a profile is at a time."""

    WAITING = "waiting"  # before its start
    ACCELERATING = "accelerating"
    CRUISING = "cruising"  # at constant speed: where detection is active (paper 5.2)
    DECELERATING = "decelerating"  # the planned end of the move
    STOPPING = "stopping"  # a stop ramp (a transition, a limit, an abort)
    DONE = "done"  # at rest


Offset = tuple[float, float, float, float]
"""x, y, z (mm) and a (deg, about the base Z axis) from where a move started."""


class LinearMove(BaseModel):
    """A straight-line move of the TCP: direction, cruise speed, acceleration, maximum travel."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    direction: Vector3 = Field(description="unit vector in the base frame (normalised if not)")
    speed_mm_s: float = Field(gt=0, le=1000, description="cruise speed")
    accel_mm_s2: float = Field(gt=0, le=10_000, description="acceleration and planned braking")
    max_travel_mm: float = Field(gt=0, le=5000, description="the move ends here at the latest")

    @field_validator("direction")
    @classmethod
    def _unit(cls, direction: Vector3) -> Vector3:
        norm = math.sqrt(sum(c * c for c in direction))
        if not (math.isfinite(norm) and norm > 1e-9):
            raise ValueError(f"direction {direction} has no length")
        x, y, z = (c / norm for c in direction)
        return (x, y, z)

    @property
    def accel(self) -> float:
        """The profile's acceleration (mm/s²)."""
        return self.accel_mm_s2

    def profile(self, t0_s: float) -> Profile:
        """The move's trapezoid, starting at ``t0_s``."""
        return Profile.start(self.max_travel_mm, self.speed_mm_s, self.accel_mm_s2, t0_s)

    def offset(self, profile: Profile, t_s: float) -> Offset:
        """The TCP's displacement at ``t_s`` (no turn)."""
        s = profile.travel_mm(t_s)
        x, y, z = self.direction
        return (s * x, s * y, s * z, 0.0)


class YawMove(BaseModel):
    """A turn of the tool about the base Z axis (through the TCP): angle, speed, acceleration."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    angle_deg: float = Field(
        ge=-180, le=180, description="signed: positive turns counter-clockwise"
    )
    speed_deg_s: float = Field(gt=0, le=90, description="cruise speed")
    accel_deg_s2: float = Field(gt=0, le=1000, description="acceleration and planned braking")

    @property
    def accel(self) -> float:
        """The profile's acceleration (deg/s²)."""
        return self.accel_deg_s2

    def profile(self, t0_s: float) -> Profile:
        """The turn's trapezoid (in degrees, unsigned), starting at ``t0_s``."""
        return Profile.start(abs(self.angle_deg), self.speed_deg_s, self.accel_deg_s2, t0_s)

    def offset(self, profile: Profile, t_s: float) -> Offset:
        """The turn at ``t_s``, signed."""
        return (0.0, 0.0, 0.0, math.copysign(profile.travel_mm(t_s), self.angle_deg))


Move = LinearMove | YawMove


@dataclass(frozen=True)
class Segment:
    """Constant acceleration from ``t0_s`` to ``t1_s``, starting at ``s0_mm`` with ``v0_mm_s``."""

    t0_s: float
    t1_s: float
    s0_mm: float
    v0_mm_s: float
    a_mm_s2: float
    phase: Phase

    def travel_mm(self, t_s: float) -> float:
        dt = t_s - self.t0_s
        return self.s0_mm + self.v0_mm_s * dt + 0.5 * self.a_mm_s2 * dt * dt

    def speed_mm_s(self, t_s: float) -> float:
        return self.v0_mm_s + self.a_mm_s2 * (t_s - self.t0_s)


@dataclass(frozen=True)
class Profile:
    """The distance travelled over time: segments end to end, then rest."""

    segments: tuple[Segment, ...]

    @classmethod
    def start(cls, length: float, speed: float, accel: float, t0_s: float) -> Profile:
        """Accelerate, cruise, brake to stop exactly at ``length`` (a triangle if it is too
        short to reach the cruise ``speed``)."""
        if not (length > 0 and speed > 0 and accel > 0):
            return cls((Segment(t0_s, t0_s, 0.0, 0.0, 0.0, Phase.DONE),))
        a = accel
        v = min(speed, math.sqrt(a * length))  # the peak speed
        ramp_s, ramp_mm = v / a, v * v / (2 * a)
        cruise_s = (length - 2 * ramp_mm) / v
        t1, t2 = t0_s + ramp_s, t0_s + ramp_s + cruise_s
        segments = (
            Segment(t0_s, t1, 0.0, 0.0, a, Phase.ACCELERATING),
            Segment(t1, t2, ramp_mm, v, 0.0, Phase.CRUISING),
            Segment(t2, t2 + ramp_s, length - ramp_mm, v, -a, Phase.DECELERATING),
        )
        return cls(tuple(s for s in segments if s.t1_s > s.t0_s))

    @property
    def t0_s(self) -> float:
        """When the move starts."""
        return self.segments[0].t0_s

    @property
    def end_s(self) -> float:
        """When it is at rest."""
        return self.segments[-1].t1_s

    @property
    def final_travel_mm(self) -> float:
        """Where it comes to rest."""
        last = self.segments[-1]
        return last.travel_mm(last.t1_s)

    def travel_mm(self, t_s: float) -> float:
        """Distance along the direction at ``t_s``."""
        segment = self._at(t_s)
        if segment is None:
            return 0.0 if t_s < self.t0_s else self.final_travel_mm
        return segment.travel_mm(t_s)

    def speed_mm_s(self, t_s: float) -> float:
        """Speed along the direction at ``t_s``."""
        segment = self._at(t_s)
        return 0.0 if segment is None else max(0.0, segment.speed_mm_s(t_s))

    def phase(self, t_s: float) -> Phase:
        """What the profile does at ``t_s``."""
        segment = self._at(t_s)
        if segment is not None:
            return segment.phase
        return Phase.WAITING if t_s < self.t0_s else Phase.DONE

    def stopped(self, t_s: float, decel_mm_s2: float) -> Profile:
        """This profile until ``t_s``, then a ramp to standstill at ``decel_mm_s2`` (never a
        jump in speed); a move that has not started yet does not start. Unchanged when at
        rest, already stopping, or when its planned braking ends sooner."""
        if not decel_mm_s2 > 0:
            raise ValueError(f"a stop ramp needs a positive deceleration, not {decel_mm_s2}")
        v = self.speed_mm_s(t_s)
        if self.phase(t_s) in (Phase.STOPPING, Phase.DONE):
            return self
        if v > 0.0 and t_s + v / decel_mm_s2 >= self.end_s:
            return self  # the planned braking is as quick already
        kept = tuple(
            Segment(s.t0_s, min(s.t1_s, t_s), s.s0_mm, s.v0_mm_s, s.a_mm_s2, s.phase)
            for s in self.segments
            if s.t0_s < t_s
        )
        here = self.travel_mm(t_s)
        if v <= 0.0:  # not moving yet (or at its very start): it stays where it is
            return Profile((*kept, Segment(t_s, t_s, here, 0.0, 0.0, Phase.DONE)))
        ramp = Segment(t_s, t_s + v / decel_mm_s2, here, v, -decel_mm_s2, Phase.STOPPING)
        return Profile((*kept, ramp))

    def stop_distance_mm(self, t_s: float, decel_mm_s2: float) -> float:
        """How far a stop ramp begun at ``t_s`` still travels (v² / 2a)."""
        v = self.speed_mm_s(t_s)
        return v * v / (2 * decel_mm_s2)

    def _at(self, t_s: float) -> Segment | None:
        for segment in self.segments:
            if segment.t0_s <= t_s < segment.t1_s:
                return segment
        return None
