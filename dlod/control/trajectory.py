"""Guarded moves as pure functions of time: a trapezoidal speed profile along a straight line
(or about the vertical, or a tilt about a pivot), and the controlled stop ramp that replaces its
rest.

::

    move = LinearMove(direction=(0, 0, -1), speed_mm_s=10, accel_mm_s2=50, max_travel_mm=40)
    profile = move.profile(t0_s=0.0)
    profile.travel_mm(t_s), profile.speed_mm_s(t_s), profile.phase(t_s)
    profile = profile.stopped(t_s, decel_mm_s2=100)  # from here: a ramp to standstill
    move.offset(profile, t_s)  # (x, y, z, a, b, c): mm and deg from the move's start

A profile is a short tuple of segments of constant acceleration, so evaluating it is a few
multiplications (the RSI endpoint samples it inside its packet handler). It is one distance
over time: mm along a :class:`LinearMove`'s unit direction in the robot's base frame, or
degrees of a :class:`YawMove` (about the base Z axis) or a :class:`TiltMove` (about an axis
parallel to the base Y axis through a pivot); the names say mm, for a turn read deg.
Times are the sampler's clock (the robot's cycles, see :mod:`dlod.control.sampler`).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import ClassVar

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


Offset = tuple[float, float, float, float, float, float]
"""x, y, z (mm) and a, b, c (deg, about the base Z, Y, X axes: RSI's order) from where a move
started."""
ZERO: Offset = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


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

    @property
    def length(self) -> float:
        """The whole move (mm)."""
        return self.max_travel_mm

    unit: ClassVar[str] = "mm"

    def profile(self, t0_s: float) -> Profile:
        """The move's trapezoid, starting at ``t0_s``."""
        return Profile.start(self.max_travel_mm, self.speed_mm_s, self.accel_mm_s2, t0_s)

    def offset(self, profile: Profile, t_s: float) -> Offset:
        """The TCP's displacement at ``t_s`` (no turn)."""
        s = profile.travel_mm(t_s)
        x, y, z = self.direction
        return (s * x, s * y, s * z, 0.0, 0.0, 0.0)


class _Turn(BaseModel):
    """What a turn and a tilt share: a signed angle run as one trapezoid in degrees."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    angle_deg: float
    speed_deg_s: float = Field(gt=0, le=90, description="cruise speed")
    accel_deg_s2: float = Field(gt=0, le=1000, description="acceleration and planned braking")

    unit: ClassVar[str] = "deg"

    @property
    def accel(self) -> float:
        """The profile's acceleration (deg/s²)."""
        return self.accel_deg_s2

    @property
    def length(self) -> float:
        """The whole turn (deg, unsigned)."""
        return abs(self.angle_deg)

    def profile(self, t0_s: float) -> Profile:
        """The turn's trapezoid (in degrees, unsigned), starting at ``t0_s``."""
        return Profile.start(abs(self.angle_deg), self.speed_deg_s, self.accel_deg_s2, t0_s)

    def turned_deg(self, profile: Profile, t_s: float) -> float:
        """The angle at ``t_s``, signed."""
        return math.copysign(profile.travel_mm(t_s), self.angle_deg)


class YawMove(_Turn):
    """A turn of the tool about the base Z axis (through the TCP): angle, speed, acceleration."""

    angle_deg: float = Field(
        ge=-180, le=180, description="signed: positive turns counter-clockwise"
    )

    def offset(self, profile: Profile, t_s: float) -> Offset:
        """The turn at ``t_s``, signed."""
        return (0.0, 0.0, 0.0, self.turned_deg(profile, t_s), 0.0, 0.0)


PATH_POINTS = 32


class TiltMove(_Turn):
    """A tilt of the tool about an axis parallel to the base Y axis (RSI's B) through a pivot.

    The TCP goes round the pivot on an arc, and the tool turns with it: B and the translation
    that keeps the pivot fixed together, so a tilt about a contact point turns the DLO about
    that point. ``shift_mm`` adds a straight move spread over the tilt in proportion to the
    angle (a tilt while sliding sideways). Right-handed about +Y: a positive tilt turns a DLO
    that leaves the gripper along +X down.
    """

    angle_deg: float = Field(ge=-90, le=90, description="signed, about +Y; not 0")
    pivot_mm: Vector3 = Field(description="the axis's point, from the TCP at the start, base frame")
    shift_mm: Vector3 = Field((0.0, 0.0, 0.0), description="a straight move over the whole tilt")

    @field_validator("angle_deg")
    @classmethod
    def _tilts(cls, angle_deg: float) -> float:
        if angle_deg == 0:
            raise ValueError("a tilt of 0 deg does nothing")
        return angle_deg

    def offset(self, profile: Profile, t_s: float) -> Offset:
        """The TCP's displacement and the tilt (b) at ``t_s``."""
        b_deg = self.turned_deg(profile, t_s)
        x, y, z = self.tcp_mm(b_deg)
        return (x, y, z, 0.0, b_deg, 0.0)

    def tcp_mm(self, b_deg: float) -> Vector3:
        """Where the TCP is after tilting ``b_deg`` of the move (mm from its start)."""
        b = math.radians(b_deg)
        px, _, pz = self.pivot_mm  # the axis is parallel to Y: y plays no part
        share = b_deg / self.angle_deg
        sx, sy, sz = (share * c for c in self.shift_mm)
        # p + Ry(b) (0 - p), Ry(b): x' = x cos b + z sin b, z' = -x sin b + z cos b
        x = px - (px * math.cos(b) + pz * math.sin(b))
        z = pz - (-px * math.sin(b) + pz * math.cos(b))
        return (x + sx, sy, z + sz)

    def path_mm(self) -> list[Vector3]:
        """The TCP's arc from the start, a point every degree or closer (at least
        ``PATH_POINTS``): the chord between two bulges at most 0.01 mm from the arc at a radius
        of 300 mm."""
        steps = max(PATH_POINTS, math.ceil(self.length))
        return [self.tcp_mm(self.angle_deg * k / steps) for k in range(steps + 1)]

    @property
    def radius_mm(self) -> float:
        """The TCP's distance from the axis (its arc's radius)."""
        return math.hypot(self.pivot_mm[0], self.pivot_mm[2])

    def tcp_speed_mm_s(self) -> float:
        """The TCP's speed at the cruise angular speed, at most (the arc's plus the shift's)."""
        arc = math.radians(self.speed_deg_s) * self.radius_mm
        shift = math.sqrt(sum(c * c for c in self.shift_mm)) * self.speed_deg_s / self.length
        return arc + shift


Move = LinearMove | YawMove | TiltMove
"""Any move the sampler runs; ``length`` and ``unit`` say how far, in mm or deg."""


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
