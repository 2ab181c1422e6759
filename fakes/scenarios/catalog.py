"""The scenarios: one per Table 2 row, and the paper's groove task.

Obstacles are placed relative to where the DLO rests after sagging (``rest``), so each scenario
says what it does in words the paper would use: "a face 2 mm under the free end". Four families:

- **floor, end first**: the wire leaves the clamp pitched down (``DOWN_DEG``), so its free end
  meets a face first and stays on it when pressed: V/F and what follows from it;
- **floor, lying down**: clamped level, a stiff wire pressed on a face bends and lies down on
  it up to its end: E/F;
- **ridges**: a wedge's ridge across the level wire, under its body: E/E; where the ridge
  ends, a vertex: E/V;
- **ceilings**: the hose leaves the clamp pitched up (``UP_DEG``) and arches; raised against
  an obstacle above, the arch touches it at one point, which rolls over faces, edges and
  vertices as the gripper moves. Under gravity a DLO is curved downwards everywhere, so this is
  the only way a face touches it in one point of its body: on a floor a body contact is a line
  reaching to the end or to an edge.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from fakes.plant.materials import HOSE, WIRE, Material
from fakes.plant.motion import Move
from fakes.plant.obstacles import Obstacle, bent_ridge, box, convex, wedge
from fakes.scenarios.groove import groove_task, trigger_task
from fakes.scenarios.scenario import Rest, Scenario, Unproducible, rest

DOWN_DEG = 25.0
"""A DLO that leaves the clamp pointing down this much meets a face with its free end first and
keeps it there when pressed; clamped level, a stiff DLO bends and lies down (E/F)."""

UP_DEG = -16.0
"""The hose leaves the clamp pointing up this much: it rises to an apex 100 mm out and falls to
its end, an arch whose top can touch an obstacle above in one point of its body."""

SLOW = 0.001  # m/s: the hose's arch rebounds from an obstacle approached faster
BIG = 0.05  # m, half-size of a box that reaches past everything it should not end at
GAP = 0.002  # m, clearance between the DLO at rest and an obstacle it is moved onto


def _press(depth_m: float, speed_m_s: float = 0.004) -> Move:
    return Move((0.0, 0.0, -depth_m), speed_m_s=speed_m_s, pause_s=1.0)


def _lift(height_m: float, speed_m_s: float = 0.004) -> Move:
    return Move((0.0, 0.0, height_m), speed_m_s=speed_m_s, pause_s=1.0)


def _slide(offset_m: tuple[float, float, float], speed_m_s: float = 0.01) -> Move:
    return Move(offset_m, speed_m_s=speed_m_s, pause_s=1.5)


def _box_below(
    name: str, top_z_m: float, x_m: tuple[float, float], y_m: tuple[float, float] = (-BIG, BIG)
) -> Obstacle:
    """A box with its top face at ``top_z_m`` spanning x and y (world)."""
    (x0, x1), (y0, y1) = x_m, y_m
    centre = ((x0 + x1) / 2, (y0 + y1) / 2, top_z_m - BIG)
    return box(name, centre, ((x1 - x0) / 2, (y1 - y0) / 2, BIG))


def _box_above(
    name: str, bottom_z_m: float, x_m: tuple[float, float], y_m: tuple[float, float] = (-BIG, BIG)
) -> Obstacle:
    """A box with its bottom face at ``bottom_z_m`` spanning x and y (world)."""
    (x0, x1), (y0, y1) = x_m, y_m
    centre = ((x0 + x1) / 2, (y0 + y1) / 2, bottom_z_m + BIG)
    return box(name, centre, ((x1 - x0) / 2, (y1 - y0) / 2, BIG))


def _wedge_under(
    name: str,
    at: Rest,
    ridge_x_m: float,
    slope_deg: float,
    ridge_offset: float = 0.0,
    half_y_m: float = BIG,
) -> Obstacle:
    """A wedge whose ridge (along y) is ``GAP`` under the DLO at ``ridge_x_m``; its faces slope
    down at ``slope_deg``; ``ridge_offset`` -1 makes the back face vertical."""
    height = 0.010
    half_x = height / np.tan(np.radians(slope_deg)) / (1 + abs(ridge_offset))
    ridge_z = at.below(ridge_x_m, GAP)
    centre = (ridge_x_m - ridge_offset * half_x, 0.0, ridge_z - height)
    return wedge(name, centre, (half_x, half_y_m, height / 2), ridge_offset * half_x)


def _apex(at: Rest) -> tuple[float, float]:
    """x of the arch's top and the height ``GAP`` over it."""
    top = int(np.argmax(at.points_w_m[:, 2]))
    x = float(at.points_w_m[top, 0])
    return x, at.above(x, GAP)


# -- floor, end first ---------------------------------------------------------------------------


def _end_first() -> Rest:
    return rest(WIRE, DOWN_DEG)


def end_on_face() -> Obstacle:
    """A face 2 mm under the pitched-down free end, reaching 10 mm behind it and far ahead."""
    at = _end_first()
    x = at.tip_w_m[0]
    return _box_below("box", at.below(x, GAP), (x - 0.010, x + 0.090))


def side_ledge() -> Obstacle:
    """A face under the pitched-down free end whose edge runs along x 10 mm to its side (+y)."""
    at = _end_first()
    x = at.tip_w_m[0]
    return _box_below("box", at.below(x, GAP), (x - BIG, x + BIG), (-2 * BIG, 0.010))


def front_ledge() -> Obstacle:
    """A face under the pitched-down free end whose front edge is 10 mm ahead of it (+x)."""
    at = _end_first()
    x = at.tip_w_m[0]
    return _box_below("box", at.below(x, GAP), (x - BIG, x + 0.010))


def ridge_ahead() -> Obstacle:
    """A wedge with 10-degree faces whose ridge is 10 mm ahead of the pitched-down free end,
    the end 2 mm over its back face."""
    at = _end_first()
    x = at.tip_w_m[0]
    slope = np.tan(np.radians(10.0))
    ridge_z = at.below(x, GAP) + 0.010 * slope
    height = 0.010
    half_x = height / slope
    return wedge("wedge", (x + 0.010, 0.0, ridge_z - height), (half_x, BIG, height / 2))


# -- floor, lying down --------------------------------------------------------------------------


def _level() -> Rest:
    return rest(WIRE)


def long_face() -> Obstacle:
    """A face 2 mm under the level wire's end, reaching 150 mm back under its body."""
    at = _level()
    x = at.tip_w_m[0]
    return _box_below("box", at.below(x, GAP), (x - 0.150, x + 0.050))


# -- ridges -------------------------------------------------------------------------------------


def ridge_under_body(
    behind_m: float = 0.100,
    slope_deg: float = 45.0,
    ridge_offset: float = 0.0,
    half_y_m: float = BIG,
) -> Obstacle:
    """A wedge whose ridge crosses under the level wire ``behind_m`` behind its end."""
    at = _level()
    return _wedge_under("wedge", at, at.tip_w_m[0] - behind_m, slope_deg, ridge_offset, half_y_m)


def bent_ridge_under_body() -> Obstacle:
    """A wedge under the level wire, 100 mm behind its end, whose ridge bends down 5 mm to the
    wire's side (+y) and falls at 20 degrees from there: a vertex, then a descending edge."""
    at = _level()
    x = at.tip_w_m[0] - 0.100
    height = 0.010
    top = at.below(x, GAP)
    run = 0.025
    drop = run * np.tan(np.radians(20.0))
    return bent_ridge(
        "ridge", (x, 0.0, top - height), (0.020, 0.005 + run, height / 2), 0.005, drop
    )


# -- ceilings -----------------------------------------------------------------------------------


def _arch() -> Rest:
    return rest(HOSE, UP_DEG)


def ceiling(x_m: tuple[float, float]) -> Obstacle:
    """A face 2 mm over the arch's top, spanning ``x_m`` (world), far to both sides."""
    _, bottom = _apex(_arch())
    return _box_above("block", bottom, x_m)


def ceiling_edge(ahead_m: float = 0.010) -> Obstacle:
    """A block over the arch whose back lower edge is ``ahead_m`` ahead of the top, 2 mm over
    the hose; so close to the top that the arch, pushed up against the edge, passes under it
    when moved forward."""
    at = _arch()
    x, _ = _apex(at)
    edge = x + ahead_m
    return _box_above("block", at.above(edge, GAP), (edge, edge + 0.300))


PRESS = 0.0018
"""m, how far the arch is pushed up past touching a ridge or point above it before it rolls."""

PRESSED_TOP_M = 0.020
"""Pushed up ``PRESS`` against a face that is flat along x, the arch touches it this far behind
its top (towards the clamp, where the pressed arch is now highest; arch-onto-ceiling). A ridge
or point whose contact must stay at one point of the hose while it passes onto a face that is
flat along x goes there: elsewhere the contact would jump along the hose to that place."""

FACE_RISE_M = 0.002
"""m, how far up a sloping face (over the ridge or point) the contact starts or ends: well past
the 0.5 mm within which it counts as on the face's edges too (PLANE_TOLERANCE_M)."""

ROLL_SPEED = 0.003  # m/s, sideways under a ridge or point and along its faces
ROOF_END_M = 0.0025  # m, where the ridge over the arch stops, to the hose's side (+y)
ROOF_LONG_DEG = 2.0  # the ridge's faces, rising along x
ROOF_END_DEG = 20.0  # the face beyond the ridge's end, rising along y
POINT_X_DEG = 2.0  # the point's faces towards and away from the clamp
POINT_Y_DEG = 20.0  # the point's faces to the hose's sides
CEILING_DEPTH_M = 0.004  # m, how far a ridge or point reaches down from its top face
CEILING_HALF_X_M = 0.050  # m, how far along the hose it reaches either way (clear of the clamp)


def _flank(slope_deg: float) -> tuple[float, float]:
    """Where a face rising sideways at ``slope_deg`` touches the hose: how far to the side of
    the hose's top, and how much lower than the top."""
    radius, slope = HOSE.outer_radius_m, np.radians(slope_deg)
    return radius * float(np.sin(slope)), radius * float(1 - np.cos(slope))


def ridge_over_arch(
    end_m: float = ROOF_END_M,
    long_deg: float = ROOF_LONG_DEG,
    end_deg: float = ROOF_END_DEG,
    gap_m: float = GAP,
) -> Obstacle:
    """An upside-down hip roof over the arch: a ridge pointing down across the hose (along y),
    ``gap_m`` over it ``PRESSED_TOP_M`` behind the arch's top, its long faces rising at
    ``long_deg`` along x; it stops ``end_m`` to the hose's side (+y), where an end face rises
    at ``end_deg`` along y; cut off by vertical faces ``CEILING_HALF_X_M`` either way along x.

    Why: the end face is flat along x, so the contact on it is where the pressed arch is
    highest, ``PRESSED_TOP_M`` behind its top; the ridge crosses there, so the contact stays at
    one point of the hose from ridge over vertex onto the face (elsewhere it jumps along the
    hose onto a hip edge). Its long faces are just steeper than the arch there (it stays on
    the ridge); the end face is steep enough to be crossed quickly where it lies within 0.5 mm
    of the long faces' planes, on both sides of its hip edges."""
    at = _arch()
    x = _apex(at)[0] - PRESSED_TOP_M
    z = at.above(x, gap_m)
    depth, half_x = CEILING_DEPTH_M, CEILING_HALF_X_M
    rise = half_x * np.tan(np.radians(long_deg))  # of the long faces, at the cut
    run = 1.0 / np.tan(np.radians(end_deg))  # along y per m of the end face's rise
    back = end_m + depth * run  # the ridge reaches as far to the other side (-y)
    vertices = [(x, -back, z), (x, end_m, z)]
    for cut in (x - half_x, x + half_x):
        vertices += [
            (cut, -back, z + rise),
            (cut, end_m + rise * run, z + rise),
            (cut, end_m + depth * run, z + depth),
            (cut, -back, z + depth),
        ]
    return convex("roof", np.array(vertices), "roof")


def point_over_arch(
    x_deg: float = POINT_X_DEG, y_deg: float = POINT_Y_DEG, gap_m: float = GAP
) -> Obstacle:
    """An upside-down pyramid with a rectangular base: its point ``gap_m`` over the arch,
    ``PRESSED_TOP_M`` behind the arch's top, its faces rising at ``x_deg`` along x and at
    ``y_deg`` to the hose's sides (y); cut off by vertical faces ``CEILING_HALF_X_M`` either way
    along x.

    Why: the arch's slope along x is far less than a hose's cross-section's, so moved sideways
    (y) under the point, the contact crosses from a side face over the point onto the other
    side face within millimetres; the faces along x are just steeper than the arch there (it
    never touches them); the side faces are flat along x, so the contact on them is where the
    pressed arch is highest, ``PRESSED_TOP_M`` behind its top: the point is there, so the
    contact stays at one point of the hose and passes face, point, face without touching the
    edges between the side faces and the faces along x."""
    at = _arch()
    x = _apex(at)[0] - PRESSED_TOP_M
    z = at.above(x, gap_m)
    depth, half_x = CEILING_DEPTH_M, CEILING_HALF_X_M
    rise = half_x * np.tan(np.radians(x_deg))  # of the faces along x, at the cut
    run = 1.0 / np.tan(np.radians(y_deg))  # along y per m of the side faces' rise
    vertices = [(x, 0.0, z)]
    for cut in (x - half_x, x + half_x):
        for side in (-1.0, 1.0):
            vertices += [(cut, side * rise * run, z + rise), (cut, side * depth * run, z + depth)]
    return convex("point", np.array(vertices), "pyramid")


def _roll(side_m: float, rise_m: float = 0.0, pause_s: float = 0.2) -> Move:
    """Sideways (y) by ``side_m``, rising ``rise_m`` meanwhile: along a face, or so that a vertex
    moves between the hose's top and its flank; either way the hose stays pressed as much."""
    return Move((0.0, side_m, rise_m), ROLL_SPEED, pause_s=pause_s)


def _past_ridge_end(end_m: float = ROOF_END_M, end_deg: float = ROOF_END_DEG) -> tuple[Move, ...]:
    """Pressed against the ridge, sideways (+y) along it until its end vertex is over the
    hose's top, on until the vertex is on the hose's flank where the end face touches it, then
    up the end face until the contact is ``FACE_RISE_M`` up it."""
    flank, lower = _flank(end_deg)
    up = FACE_RISE_M / np.tan(np.radians(end_deg))
    return (
        _lift(GAP + PRESS, SLOW),
        _roll(end_m),
        _roll(flank, lower),
        _roll(up, FACE_RISE_M, pause_s=1.5),
    )


def _from_face_over_ridge_end(
    end_m: float = ROOF_END_M, end_deg: float = ROOF_END_DEG, beyond_m: float = 0.0015
) -> tuple[Move, ...]:
    """Sideways (+y) and up, under the end face and as far from it as the ridge was, raised
    against it ``FACE_RISE_M`` up from the vertex, down the face until the vertex is on the
    hose's flank, on until it is over the hose's top, then along the ridge (-y) to
    ``beyond_m`` past where the hose started."""
    flank, lower = _flank(end_deg)
    up = FACE_RISE_M / np.tan(np.radians(end_deg))
    return (
        Move((0.0, end_m + flank + up, FACE_RISE_M), 0.01, pause_s=0.5),
        _lift(GAP + lower + PRESS, SLOW),
        _roll(-up, -FACE_RISE_M),
        _roll(-flank, -lower),
        _roll(-(end_m + beyond_m), pause_s=1.5),
    )


def _onto_point(y_deg: float = POINT_Y_DEG) -> tuple[Move, ...]:
    """To the side (-y) along a side face's slope, ``GAP`` under it where it touches the hose
    ``FACE_RISE_M`` up from the point; raised against it, pressed ``PRESS``; then back along
    the face's slope until the hose's top is under the point (the hose rolls under the point
    from its flank to its top, ``PRESS`` less 0.2 mm on the way)."""
    flank, lower = _flank(y_deg)
    slope = float(np.tan(np.radians(y_deg)))
    run = flank + FACE_RISE_M / slope
    return (
        Move((0.0, -run, slope * run), 0.01, pause_s=0.5),
        _lift(GAP + lower - slope * flank + PRESS, SLOW),
        _roll(run, -slope * run),
    )


def _over_point(y_deg: float = POINT_Y_DEG) -> tuple[Move, ...]:
    """From one side face onto the point, then along the other side face's slope until the
    contact is ``FACE_RISE_M`` up it."""
    *start, down = _onto_point(y_deg)
    _, run, fall = down.offset_m
    return (*start, down, _roll(run, -fall, pause_s=1.5))


def _off_point(y_deg: float = POINT_Y_DEG) -> tuple[Move, ...]:
    """From a side face onto the point, then lowered back to where the hose started."""
    flank, lower = _flank(y_deg)
    slope = float(np.tan(np.radians(y_deg)))
    return (*_onto_point(y_deg), _press(GAP + lower - slope * flank + PRESS))


def scenarios() -> dict[str, Scenario]:
    """Every scenario by name."""
    found = _end_first_scenarios() + _lying_scenarios() + _ridge_scenarios() + _arch_scenarios()
    return {s.name: s for s in [*found, trigger_task(), groove_task()]}


_Make = Callable[[str, str, Obstacle, tuple[Move, ...], str], Scenario]


def _family(material: Material, pitch_deg: float) -> _Make:
    """Scenarios of one family (name, row, obstacle, moves, note): the expected sequence is the
    row, from N."""

    def make(
        name: str, row: str, obstacle: Obstacle, moves: tuple[Move, ...], note: str
    ) -> Scenario:
        states = tuple(row.split("->"))
        expected = states if states[0] == "N" else ("N", *states)
        return Scenario(name, row, material, (obstacle,), moves, expected, pitch_deg, note)

    return make


def _end_first_scenarios() -> list[Scenario]:
    make = _family(WIRE, DOWN_DEG)

    press = _press(0.008)
    return [
        make(
            "end-onto-face",
            "N->V/F",
            end_on_face(),
            (press,),
            "the pitched-down wire is lowered until its end presses on a face",
        ),
        make(
            "end-off-face",
            "V/F->N",
            end_on_face(),
            (press, _lift(0.012)),
            "the pressed end is lifted off the face again",
        ),
        make(
            "end-slides-off-side",
            "V/F->V/E->N",
            side_ledge(),
            (press, _slide((0, 0.03, 0))),
            "the pressed end slides sideways over the face's edge and drops (Figure 10)",
        ),
        make(
            "end-slides-over-front",
            "V/F->V/E->E/E",
            front_ledge(),
            (press, _slide((0.015, 0, 0))),
            "the pressed end slides forward over the front edge; the body rests on it",
        ),
        make(
            "end-slides-over-ridge",
            "V/F->V/E->V/F",
            ridge_ahead(),
            (press, _slide((0.025, 0, 0))),
            "the end pressed on a wedge's back face slides over the ridge onto its front face",
        ),
    ]


def _lying_scenarios() -> list[Scenario]:
    def make(
        name: str, row: str, moves: tuple[Move, ...], note: str, tail: tuple[str, ...] = ()
    ) -> Scenario:
        return Scenario(
            name, row, WIRE, (long_face(),), moves, ("N", "V/F", "E/F", *tail), 0.0, note
        )

    return [
        make(
            "end-lies-down",
            "V/F->E/F",
            (_press(0.007),),
            "pressed, the level wire bends and lies down on the face up to its end",
        ),
        make(
            "body-rises-to-end",
            "E/F->V/F",
            (_press(0.007), _lift(0.003)),
            "lifted a little, the lying wire leaves the face except at its end",
            ("V/F",),
        ),
    ]


def _ridge_scenarios() -> list[Scenario]:
    make = _family(WIRE, 0.0)

    press = _press(0.004)
    return [
        make(
            "body-onto-ridge",
            "N->E/E",
            ridge_under_body(),
            (press,),
            "the level wire is lowered onto a wedge's ridge under its body",
        ),
        make(
            "body-off-ridge",
            "E/E->N",
            ridge_under_body(),
            (press, _lift(0.006)),
            "the wire lying across the ridge is lifted off",
        ),
        make(
            "ridge-runs-out-at-end",
            "E/E->V/E->N",
            ridge_under_body(0.030, ridge_offset=-1.0),
            (press, _slide((-0.045, 0, 0))),
            "pulled back, the ridge under the body runs out to the end, which drops past the "
            "wedge's vertical back face",
        ),
        make(
            "ridge-runs-out-onto-face",
            "E/E->V/E->V/F",
            ridge_under_body(0.030, slope_deg=15.0),
            (press, _slide((-0.036, 0, 0))),
            "pulled back over a flat wedge, the end leaves the ridge and lands on the back face",
        ),
        make(
            "body-slides-off-ridge-end",
            "E/E->E/V->N",
            ridge_under_body(half_y_m=0.010),
            (press, _slide((0, 0.025, 0), 0.004)),
            "moved sideways, the wire slides off the end of the ridge over its last vertex",
        ),
        make(
            "body-slides-over-bend",
            "E/E->E/V->E/E",
            bent_ridge_under_body(),
            (press, _slide((0, 0.009, 0), 0.004)),
            "moved sideways past the bend of a ridge, the wire comes to rest on its falling part",
        ),
    ]


def _arch_scenarios() -> list[Scenario]:
    x, _ = _apex(_arch())

    make = _family(HOSE, UP_DEG)

    raise_ = _lift(0.004, SLOW)
    return [
        make(
            "arch-onto-ceiling",
            "N->E/F",
            ceiling((x - 0.070, x + 0.300)),
            (raise_,),
            "the hose's arch is raised against a face above it",
        ),
        make(
            "arch-off-ceiling",
            "E/F->N",
            ceiling((x - 0.070, x + 0.300)),
            (raise_, _press(0.006)),
            "the arch pressed against the face above is lowered away",
        ),
        make(
            "arch-onto-ceiling-edge",
            "N->E/E",
            ceiling_edge(0.030),
            (_lift(0.003, SLOW),),
            "the arch is raised against the lower edge of a block ahead of its top",
        ),
        make(
            "arch-rolls-under-face",
            "E/E->E/F",
            ceiling_edge(),
            (_lift(0.0025, SLOW), _slide((0.030, 0, 0), 0.004)),
            "moved forward, the arch's contact rolls off the block's edge onto its face",
        ),
        make(
            "arch-rolls-to-edge",
            "E/F->E/E",
            ceiling_edge(-0.010),
            (_lift(0.0025, SLOW), _slide((-0.030, 0, 0), 0.004)),
            "moved back, the arch's contact rolls from the face to the block's edge",
        ),
        make(
            "arch-past-ridge-end-onto-face",
            "E/E->E/V->E/F",
            ridge_over_arch(),
            _past_ridge_end(),
            "moved sideways under a ridge, the contact runs over its end vertex onto the end "
            "face, which the gripper then follows up",
        ),
        make(
            "arch-from-face-over-ridge-end",
            "E/F->E/V->E/E",
            ridge_over_arch(),
            _from_face_over_ridge_end(),
            "the reverse: raised against the end face, the gripper follows it down over the "
            "vertex onto the ridge",
        ),
        make(
            "arch-over-point",
            "E/F->E/V->E/F",
            point_over_arch(),
            _over_point(),
            "moved sideways under a pyramid, following its faces, the contact rolls from one "
            "side face over the point onto the other",
        ),
        make(
            "arch-off-point",
            "E/F->E/V->N",
            point_over_arch(),
            _off_point(),
            "from a side face of the pyramid the contact rolls onto the point; lowered there, "
            "the arch leaves it",
        ),
    ]


UNPRODUCIBLE: tuple[Unproducible, ...] = ()
