"""The paper's groove task (section 2.3, Figure 3): a pneumatic hose laid onto a U-groove.

The paper's procedure for inserting the hose into the groove is the contact sequence
``N -> E/E1 -> E/E1 & (E/E2 | E/E3) -> E/F1 -> E/F1 & E/F2``: lay the hose onto edge E1, move
it down until it also touches E2 or E3 (the second contact is the trigger for the next motion),
bring it against the face F1 and move it down along F1 onto F2. The names are those of
``fakes.plant.obstacles.groove``: E1 the near wall's top edge on the channel side, E2 the same
edge of the far wall, E3 the near wall's outer top edge, F1 the near wall's inner face, F2 the
channel floor.

``groove_task`` (scenario ``groove-insertion-tilt``) produces the whole sequence in the ground
truth, with a tool that tilts (``PlantConfig.tilt_joint``, a hinge about the horizontal y axis
through the flange: the robot's B). ``trigger_task`` (``groove-insertion``, the demo's cell) is
the earlier translating one: ``N -> E/E1 -> E/E1 & E/E3 -> E/E3``.

**Geometry (``TILT_LAYOUT``).** The hose (polyurethane, 6/4 mm, 300 mm, clamp pitched up 20
degrees: it rises to a crest 157 mm out) comes over the channel and crosses the near wall
*outwards*: the groove is turned 6 degrees counter-clockwise (seen from above) against it, so
that, from the gripper, the hose is over the channel (it enters the groove over its open end,
x = 70 mm), crosses E1 120 mm out, the near wall's top and E3 (57 mm further), and its free
part lies outside. The walls are thin (3 mm, sheet-metal-like) and high (26 mm, the floor deep
below the hose), the channel 16 mm wide, and the groove is inclined: its axis falls 4 degrees
away from the gripper (``GrooveGeometry.inclination_deg``), so that the near wall is higher
where the hose comes from the channel. At rest the near wall is 1.1 mm under the hose (where it
is nearest, by ``clearance``).

**Motion (``tilt_moves``), in scenario time** (the flange's offsets are of its servo target; a
tilt is nose down about the flange's y; a move's straight offset and tilt together are a turn
about a parallel axis, the pivot):

1. Down 6 mm at 1 mm/s. ``N -> E/E1`` at 2.0 s (2 mm down): the hose's body comes down onto E1,
   which it crosses from the channel side while still rising. Pressed on, it stays on E1 alone:
   E1 pushes it towards the channel (the edge under a rising hose is a ramp) and the contact
   creeps out along the hose.
2. Tilt 7.0 degrees at 0.25 deg/s about the E1 contact (pivot (114.6, -0.6, 254.2) mm; the
   flange moves (0.83, 0, 1.95) mm per degree). ``E/E1 -> E/E1 & E/E3`` at 33.1 s, after 6.75
   degrees: the free part beyond E1 turns down onto E3 while E1 keeps its load. A pure press
   cannot do it: with E1 between the gripper and E3, lowering the gripper lifts the free part
   (E1 is a fulcrum), and the E1-first order means the free hose is above E3.
3. Tilt 12 degrees at 0.25 deg/s about a point 60 mm behind E1 (pivot (58.6, -0.1, 254.0) mm,
   flange (12.21, 0, 9.86) mm): E1 is pressed (the hose's height there falls) and E3 kept (the
   free part turns down faster than the lever lifts it: a pivot less than 2/3 of the clamp-E1
   distance behind E1). No transition; the contact on E1 creeps towards the hose's end.
4. Down 4.5 mm at 0.5 mm/s. ``-> E/F1`` at 91.1 s, after 4.25 mm: the contact's creep reaches
   the end, the hose slides off E1 into the channel and its side, bent in plan by E1's push,
   springs back against F1 (E/F1, below the edge); the end falls onto the floor with it (V/F2:
   the settled set is ``E/F1, V/F2``). E3 holds until then (on a level groove it goes seconds
   before: see the earlier findings).
5. Tilt 10.8 degrees at 0.5 deg/s with the flange 1.44 mm towards the near wall (world -y).
   ``E/F1 -> E/F1 & E/F2`` at 112.9 s, after 10.4 degrees: the end's slope flattens (a tilt
   with the end propped) and the body lies down on the floor; the sideways part keeps it on F1
   (without it the body leaves F1 for V/F1).
6. Down 1 mm at 0.5 mm/s: E/F1 & E/F2 stays.

The sequence of settled contact sets is exactly N, {E/E1}, {E/E1, E/E3}, {E/F1, V/F2},
{E/F1, E/F2}. These scripted moves are narrow: the trigger tilt works from 6.9 to 7.0 degrees
(at 7.1 E1 is lost for 2 s during move 3; at 6.85, with a floor 8 mm deeper, or with a pause
after a stop right at E3, E3 goes 0.4 s before F1: the set {E/E1} alone, not the paper's).

**Driven as the controller drives it** (``bench/groove_stopgo.py``: guarded steps stopped a
detection delay after the transition, then a gap; tilts on the exact arc about the pivot, where
a ``Move`` takes the chord) the stops are not what is narrow: down to E1 and 4 mm on, the trigger
tilt about the E1 contact until E3, 12 degrees about the point behind E1, down until F1, the last
tilt until F2 give the paper's sequence for detection delays of 0.05 to 1.2 s and gaps of 0.02 to
1 s (the tilt stopping 0.01 to 0.3 degrees past E3, E3 at 6.8 degrees on the arc), press-ons of
3 to 5 mm. The second tilt is narrow (10 or 11 degrees lets E3 go before F1; 14 loses E1 for
5 s during it), and so is the trigger's pivot (10 mm nearer the gripper or further out breaks
it, E1 or E3 lost for a while; tried with a 3.5 mm press-on and 0.5 mm/s to F1). The
thin margin is the slide off E1 itself: on the way to F1 the hose passes through {E/E1} (E3
gone first) and N (in the air) for up to 49 ms each, just under the 50 ms a set must last to
count (``MIN_DWELL_S``); a 35 ms dwell would see them in every run.

**Earlier findings (translation and yaw, ~150 runs, ``trigger_task``).** With the hose crossing
from the near wall's top into the channel (the gripper outside, E3 between it and E1) the
trigger comes by lowering alone, but the free part beyond E1 then points away from F1 by the
crossing angle, and nothing brings it back: E1 and F1 push it into the channel, a sideways move
of the gripper moves it further from F1 either way, turning about the vertical
(``PlantConfig.yaw_joint``) swings it over E1 onto the wall's top or slides the hose out over
E1 (turning about the flange, about E1, between E3 and E1, with pressing, lifting and pushing),
and the wall is a fulcrum: lowering lifts the free part, so not onto F2 either. A hose along the
groove reaches F1 and F2 easily but never touches two top edges at once. Tilts alone in that
layout lift the free part (a nose-down tilt with the hose on E3 pivots it up there) or lift it
off E3. Crossing outwards from the channel, the way this scenario does, fixes F1 (the hose's
channel side is bent in plan parallel to F1 by E1's push) and costs the trigger: E3 then lies
beyond E1, reached only by a tilt about E1, and unloaded by any further press on a level
groove (``{E/E1}`` alone for 0.4 to 20 s before F1 in some 30 runs); the incline is what keeps it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fakes.plant.materials import HOSE
from fakes.plant.motion import Move
from fakes.plant.obstacles import GrooveGeometry, Obstacle, Part, groove
from fakes.scenarios.scenario import Rest, Scenario, rest
from fakes.scene import Points

PAPER_SEQUENCE = ("N", "E/E1", "E/E1 & (E/E2 | E/E3)", "E/F1", "E/F1 & E/F2")
"""The paper's sequence for the task (section 2.3)."""

EXPECTED = PAPER_SEQUENCE
"""What the tilting plant does (``groove_task``): the whole of the paper's sequence."""

TRIGGER_EXPECTED = ("N", "E/E1", "E/E1 & (E/E2 | E/E3)", "E/E3")
"""What the translating plant does (``trigger_task``): the paper's first three states, then the
hose pivots onto E3 alone."""


@dataclass(frozen=True)
class GrooveLayout:
    """The groove's geometry relative to the hose at rest (the defaults: ``trigger_task``'s)."""

    pitch_deg: float = -20.0  # the hose leaves the clamp pointing up: its outer half is level
    yaw_deg: float = -6.0  # the groove's axis against the hose (world x), seen from above;
    # < 0: the hose passes from the near wall over E1 to the channel, > 0 from the channel to it
    crossing_x_m: float = 0.235  # the hose's centre line at rest crosses the line of E1 here
    width_m: float = 0.016
    wall_height_m: float = 0.012
    wall_thickness_m: float = 0.006
    base_thickness_m: float = 0.010
    start_x_m: float = 0.15  # the groove's ends, world x
    end_x_m: float = 0.36
    gap_m: float = 0.002  # the near wall under the hose at rest
    inclination_deg: float = 0.0  # the groove's axis falls by this much away from the gripper
    press_m: float = 0.013  # trigger_task's move down
    press_speed_m_s: float = 0.001


TILT_LAYOUT = GrooveLayout(
    yaw_deg=6.0,
    crossing_x_m=0.12,
    wall_height_m=0.026,
    wall_thickness_m=0.003,
    start_x_m=0.07,
    end_x_m=0.30,
    gap_m=0.0011,
    inclination_deg=4.0,
)
"""``groove_task``'s groove: the hose comes over the channel and crosses the near wall outwards."""


def groove_geometry(layout: GrooveLayout | None = None) -> GrooveGeometry:
    """The groove placed under the hose at rest: turned, crossed at ``crossing_x_m``, its
    near wall ``gap_m`` under the hose."""
    lay = layout or GrooveLayout()
    at = rest(HOSE, lay.pitch_deg)
    turn = math.radians(-lay.yaw_deg)  # > 0: the hose passes from the near wall to the channel
    if turn == 0:
        raise ValueError("the groove must be turned against the hose (yaw_deg != 0)")
    # the hose (world y = 0) crosses E1's line at crossing_x_m and the channel's centre line
    # w/2 / sin(turn) further on (before it for turn < 0); the groove's centre slides along its
    # axis to span start_x_m..end_x_m
    on_axis = lay.crossing_x_m + lay.width_m / 2 / math.sin(turn)
    along = ((lay.start_x_m + lay.end_x_m) / 2 - on_axis) / math.cos(turn)
    cx, cy = on_axis + along * math.cos(turn), -along * math.sin(turn)
    length = (lay.end_x_m - lay.start_x_m) / math.cos(turn)

    def at_floor(floor_z: float) -> GrooveGeometry:
        return GrooveGeometry(
            centre_w_m=(cx, cy, floor_z),
            length_m=length,
            width_m=lay.width_m,
            wall_height_m=lay.wall_height_m,
            wall_thickness_m=lay.wall_thickness_m,
            base_thickness_m=lay.base_thickness_m,
            yaw_deg=lay.yaw_deg,
            inclination_deg=lay.inclination_deg,
        )

    floor = at.height_at(lay.crossing_x_m) - lay.wall_height_m
    for _ in range(8):  # the clearance is linear in the height; a few steps for the curvature
        floor -= lay.gap_m - clearance(_part(groove("groove", at_floor(floor)), "near_wall"), at)
    return at_floor(floor)


def groove_task() -> Scenario:
    """The paper's groove task, its whole sequence, with a tool that tilts (module docstring)."""
    obstacle = groove("groove", groove_geometry(TILT_LAYOUT))
    return Scenario(
        name="groove-insertion-tilt",
        row="task",
        material=HOSE,
        obstacles=(obstacle,),
        moves=tilt_moves(),
        expected=EXPECTED,
        pitch_deg=TILT_LAYOUT.pitch_deg,
        tilt_joint=True,
        note=(
            "the paper's whole groove task: the hose comes over the channel of an inclined "
            "U-groove and crosses its near wall outwards; lowered onto E1, tilted down about E1 "
            "onto E3 (the trigger), tilted about a point behind E1 until, pressed down, it slides "
            "off E1 against F1; tilted on, it lies down on the floor F2"
        ),
    )


FLANGE_START_W_M = (0.0, 0.0, 0.30)  # PlantConfig.flange_start_w_m
TRIGGER_TILT_DEG = 7.0
"""The tilt about the E1 contact that brings the hose onto E3 (at 6.75 degrees), and a little."""


def tilt_moves() -> tuple[Move, ...]:
    """``groove_task``'s motion (the module docstring says what each move does and when).

    The tilts are position-servoed turns of the tool about a horizontal axis through the flange
    (world y: nose down is positive); a move's straight flange offset and tilt together are a
    turn about another axis parallel to it, the pivot (to first order: the flange moves on the
    chord of the arc), given for each.
    """
    per_degree = np.array([0.8311e-3, 0.0, 1.9452e-3])  # the flange, tilting about E1 (m/deg)
    trigger = per_degree * TRIGGER_TILT_DEG
    return (
        Move((0.0, 0.0, -0.006), speed_m_s=0.001, pause_s=0.0),  # onto E1 (at 2.1 mm) and on
        Move(  # about the E1 contact (0.1146, -0.0006, 0.2542): the free part down onto E3
            (float(trigger[0]), 0.0, float(trigger[2])),
            tilt_deg=TRIGGER_TILT_DEG,
            tilt_speed_deg_s=0.25,
            pause_s=0.0,
        ),
        Move(  # about (0.0586, -0.0001, 0.2540), 60 mm behind E1: presses E1, keeps E3
            (0.01221, 0.0, 0.00986), tilt_deg=12.0, tilt_speed_deg_s=0.25, pause_s=0.5
        ),
        Move((0.0, 0.0, -0.0045), speed_m_s=0.0005, pause_s=0.5),  # down: off E1 onto F1
        Move(  # tilt on with the flange 1.44 mm towards the near wall: the end lies on F2
            (0.0, -0.00144, 0.0), tilt_deg=10.8, tilt_speed_deg_s=0.5, pause_s=0.5
        ),
        Move((0.0, 0.0, -0.001), speed_m_s=0.0005, pause_s=1.0),  # pressed on: it stays
    )


def trigger_task(layout: GrooveLayout | None = None) -> Scenario:
    """The paper's groove task as far as translation takes it (the module docstring)."""
    lay = layout or GrooveLayout()
    obstacle = groove("groove", groove_geometry(lay))
    press = Move((0.0, 0.0, -lay.press_m), speed_m_s=lay.press_speed_m_s, pause_s=1.0)
    return Scenario(
        name="groove-insertion",
        row="task",
        material=HOSE,
        obstacles=(obstacle,),
        moves=(press,),
        expected=TRIGGER_EXPECTED,
        pitch_deg=lay.pitch_deg,
        note=(
            "the hose, crossing the U-groove at 6 degrees, is lowered onto the near wall's inner "
            "top edge E1, pivots onto its outer top edge E3 (the paper's double-contact trigger) "
            "and, pressed on, leaves E1; without a tilt of the tool it does not reach F1"
        ),
    )


def clearance(part: Part, at: Rest) -> float:
    """The gap between the DLO at rest and a box part (-radius where they overlap)."""
    points = _dense(at.points_w_m)
    vertices = part.vertices_w_m
    origin = vertices[0]
    edges = np.array([vertices[4] - origin, vertices[2] - origin, vertices[1] - origin])
    lengths = np.linalg.norm(edges, axis=1)
    axes = edges / lengths[:, None]
    local = np.clip((points - origin) @ axes.T, 0.0, lengths)
    nearest = origin + local @ axes
    return float(np.linalg.norm(points - nearest, axis=1).min()) - at.radius_m


def _part(obstacle: Obstacle, name: str) -> Part:
    return next(part for part in obstacle.parts if part.name == name)


def _dense(points: Points, step_m: float = 0.0005) -> Points:
    """The polyline resampled every ``step_m``."""
    lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
    along = np.concatenate([[0.0], np.cumsum(lengths)])
    samples = np.linspace(0.0, along[-1], max(2, int(along[-1] / step_m) + 1))
    dense: Points = np.column_stack([np.interp(samples, along, points[:, k]) for k in range(3)])
    return dense
