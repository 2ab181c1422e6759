"""The paper's groove task (section 2.3, Figure 3): a pneumatic hose laid onto a U-groove.

The paper's procedure for inserting the hose into the groove is the contact sequence
``N -> E/E1 -> E/E1 & (E/E2 | E/E3) -> E/F1 -> E/F1 & E/F2``: lay the hose onto edge E1, move
it down until it also touches E2 or E3 (the second contact is the trigger for the next motion),
bring it against the face F1 and move it down along F1 onto F2. The names are those of
``fakes.plant.obstacles.groove``: E1 the near wall's top edge on the channel side, E2 the same
edge of the far wall, E3 the near wall's outer top edge, F1 the near wall's inner face, F2 the
channel floor.

The plant produces the first three states, not the last two; the scenario (``EXPECTED``) is
``N -> E/E1 -> E/E1 & E/E3 -> E/E3``, with the gripper translating only. Turning the tool about
the vertical (``PlantConfig.yaw_joint``, RSI's A) does not get it further either: see "With a
turn" at the end.

**Geometry.** The hose (polyurethane, 6/4 mm, 300 mm) leaves the clamp pointing up 20 degrees
(``pitch_deg=-20``): it rises to a flat top 150 mm out and its outer half is almost level
(4 mm of fall over 150 mm). The groove is a plain U of three boxes, channel 16 mm wide (5 mm
either side of the hose), walls 12 mm high and 6 mm thick on a 10 mm base plate, 210 mm long,
turned 6 degrees about the vertical (clockwise seen from above) against the hose. In plan the
hose thus crosses the groove obliquely: coming from the gripper it passes over the near wall's
outer top edge E3, over the wall's top and over its inner top edge E1 (its centre line crosses
the two edges' lines 178 and 235 mm from the clamp) and ends over the channel, its free end
7 mm from the far wall and 12 mm above the floor. The groove's height is set from the hose at
rest so that E1, where the hose is lowest over the wall, is 2 mm under it (``gap_m``).

**Motion.** One slow straight move down, 13 mm at 1 mm/s:

- ``N -> E/E1``: after 2 mm the hose's body comes down onto E1, 243 mm from the clamp: a point
  contact, because the hose crosses the edge at 6 degrees (a straight edge along a hose that
  curves down under its weight is first touched at the hose's end or at the edge's end);
- ``E/E1 -> E/E1 & E/E3``: the clamp goes on down and the hose pivots on E1 until, 4.6 mm
  later, it also rests on E3 (171 mm out): it lies across the top of the near wall, touching
  both top edges (its slight downward curvature keeps it off the top face between them).
  Where the hose is this flat, E1's push towards the channel lies almost within the friction
  cone: the contact creeps 9 mm along the edge, but the hose pivots rather than sliding down
  into the channel;
- ``E/E1 & E/E3 -> E/E3``: the double contact is the paper's trigger, an instant of the motion
  (about 1 mm of it): pressed on, the hose pivots on E3, its free part lifts off E1 and it
  creeps outwards along E3, on which it stays for the next 10 mm. The move ends 5 mm into
  that.

**Why not E/F1 and E/F1 & E/F2.** A double contact on two top edges needs the hose to cross the
groove obliquely: a hose along the walls lies on the top face between E1 and E3, and cannot
bridge E1 and E2 in a channel wider than itself. Crossing obliquely, the first contact of a hose
that curves down is at the lowest crossing; for that to be the inner edge E1 the hose must end
over the channel (crossing both walls, it would first touch an outer edge), and the second
contact comes on the gripper's side of E1, where lowering the clamp brings the hose down (the
other side rises, pivoting on E1): that is E3, never E2. The hose's free part then lies over the
channel and points away from the near wall by the crossing angle. E/F1, the hose's body along
the inner face F1 below E1, needs that free part down in the channel and bent back towards the
wall by the same angle, and nothing does that: E1 and F1 push the hose towards the channel (an
edge the hose slides down is a ramp); a sideways move of the gripper moves the free part further
from F1 either way (outwards it pivots it about E1, inwards it carries it along); and E3, which
does push the hose outwards and swings the free part towards the near wall, does so while the
hose pivots on it, which lifts the free part off E1 and above the wall's top (at the end of this
run the free end is over the near wall). Bringing the body along the far wall's inner face
instead (the face the free part points at) needs its end pushed sideways by 2/3 of its length
times the angle's tangent before more than the end touches; moving the gripper that far slides
the hose's crossing of the near wall some 200 mm along the wall, off it. With a groove along the
hose E/F1 and E/F1 & E/F2 are easy (lower the hose into the channel, move it sideways against
F1, lower it onto the floor), but then it never touches two top edges at once, and its first
touch of E1 is with its end (V/E1). So the sequence stops at the trigger.

**With a turn.** Turning the tool about the vertical (``PlantConfig.yaw_joint``) turns the hose in
plan, but from the trigger it does not reach E/F1. Found by simulation: some 110 pressing-only
runs over a grid (pitch -14 to -17, groove at 2 to 5 degrees, walls 3 or 5 mm thick, 16 mm
high, E1 crossed 140 to 210 mm out) and some 40 with turns (about the flange, about the E1
contact, between E3 and E1; with pressing, lifting and pushing along the hose):

- E/F1 is the hose's body against F1 below the edge: the part beyond E1 must fall faster than
  it leaves the wall. Level at E1, as here, it never does: turned clockwise (towards the wall)
  the free part swings over E1 onto the wall's top face (-4 degrees about the flange: E3 lost
  at -0.9, the end on the top face at -1.9, off the wall's outside at -3).
- The free part hangs into the channel where it leaves E1 descending: E1 past the crest of the
  pitched-up hose, E3 before it (pitch -14 or -15, walls 4 to 5 mm, 2.5 to 4 degrees: its end
  hangs 10 to 12 mm below the wall's top at the trigger, its side 0.3 to 1.8 mm off F1). But an
  edge under a descending hose pushes it into the channel, away from F1 (the contact normal
  leans by atan(slope / sin(angle)), far beyond friction's 11 degrees), and only a turn towards
  the wall holds it back.
- Turning about the flange slides the hose outwards over E1: the free part shortens and rises
  (-3 degrees: its end from 11 mm below the top back over the wall). Turning about the E1
  contact keeps the free part but moves the gripper towards the wall, 3 mm a degree. Where the
  hose rises from the gripper, below the wall's top, to E3 50 to 60 mm out, it meets the wall's
  outer face and jams (the flange 3 to 5 mm off its target, 0.6 N·m twisting the wrist), then
  pivots on E3 and slides out over E1. Where E3 is touched by the gripper's own end of the hose
  (pitch -14, 2.5 degrees), the gripper may move in: the turn brings the hose's side to 0.26 mm
  off F1, where the edge's push holds it, until at -0.8 to -0.9 degrees the gripper's end slides
  off E3 onto the wall's top (E1 and the top face: the trigger lost, no F1).
- Pressing, the wall under the hose is a fulcrum: lowering the gripper lifts the free part, so
  even against F1 the hose would not go down onto F2 by lowering.

The paper's insertion thus needs the hose's first part to pass over the near wall (the gripper
above the channel), which a gripper that cannot tilt reaches only by lifting the hose off the
groove between the trigger and E/F1.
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
        Move(  # about (0.0586, -0.0001, 0.2540), 56 mm behind E1: presses E1, keeps E3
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
