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

import numpy as np

from fakes.plant.materials import HOSE, WIRE
from fakes.plant.motion import Move
from fakes.plant.obstacles import Obstacle, bent_ridge, box, hip_roof, pyramid, upside_down, wedge
from fakes.scenarios.scenario import Rest, Scenario, Unproducible, rest

DOWN_DEG = 25.0
"""A DLO that leaves the clamp pointing down this much meets a face with its free end first and
keeps it there when pressed; clamped level, a stiff DLO bends and lies down (E/F)."""

UP_DEG = -16.0
"""The hose leaves the clamp pointing up this much: it rises to an apex 100 mm out and falls to
its end, an arch whose top can touch an obstacle above in one point of its body."""

SLOW = 0.001  # m/s: the hose's arch rebounds from an obstacle approached faster
BIG = 0.05  # m, half-size of a box that reaches past everything it should not end at
RIDGE_END_M = 0.005  # m, where a ridge that ends stops, to the DLO's side (+y)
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


def ridge_over_arch() -> Obstacle:
    """An upside-down hip roof over the arch's top: a ridge pointing down across the hose, its
    faces rising at 3 degrees, which stops 5 mm to the hose's side (+y), where an end face
    rises at 15 degrees. (With steeper long faces the end face starts too narrow for the
    contact to move onto it at once; with a steeper end face it touches the hose only near
    the vertex.)"""
    x, top = _apex(_arch())
    height = 0.004
    half_x = height / np.tan(np.radians(3.0))
    half_y = RIDGE_END_M + height / np.tan(np.radians(15.0))
    roof = hip_roof("roof", (x, 0.0, top - height), (half_x, half_y, height / 2), RIDGE_END_M)
    return upside_down(roof, top)


def point_over_arch(ahead_m: float, apex_offset_x_m: float = 0.0) -> Obstacle:
    """An upside-down square pyramid with 5-degree faces whose point is 2 mm over the arch,
    ``ahead_m`` ahead of its top; ``apex_offset_x_m`` moves the point towards +x in its base."""
    at = _arch()
    x, _ = _apex(at)
    half = 0.100
    height = (half + abs(apex_offset_x_m)) * np.tan(np.radians(5.0))
    point_x = x + ahead_m
    point_z = at.above(point_x, GAP)
    base = (point_x - apex_offset_x_m, 0.0, point_z - height)
    tip_up = pyramid("point", base, half, height, (apex_offset_x_m, 0.0))
    return upside_down(tip_up, point_z)


def scenarios() -> dict[str, Scenario]:
    """Every scenario by name."""
    found = _end_first_scenarios() + _lying_scenarios() + _ridge_scenarios() + _arch_scenarios()
    return {s.name: s for s in found}


def _end_first_scenarios() -> list[Scenario]:
    def make(
        name: str, row: str, obstacle: Obstacle, moves: tuple[Move, ...], note: str
    ) -> Scenario:
        states = tuple(row.split("->"))
        expected = states if states[0] == "N" else ("N", *states)
        return Scenario(name, row, WIRE, (obstacle,), moves, expected, DOWN_DEG, note)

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
    def make(
        name: str, row: str, obstacle: Obstacle, moves: tuple[Move, ...], note: str
    ) -> Scenario:
        states = tuple(row.split("->"))
        expected = states if states[0] == "N" else ("N", *states)
        return Scenario(name, row, WIRE, (obstacle,), moves, expected, 0.0, note)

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

    def make(
        name: str, row: str, obstacle: Obstacle, moves: tuple[Move, ...], note: str
    ) -> Scenario:
        states = tuple(row.split("->"))
        expected = states if states[0] == "N" else ("N", *states)
        return Scenario(name, row, HOSE, (obstacle,), moves, expected, UP_DEG, note)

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
            (raise_, _slide((0, RIDGE_END_M + 0.0035, 0), SLOW)),
            "moved sideways under a ridge, the contact runs over its end vertex onto the face",
        ),
        make(
            "arch-from-face-over-ridge-end",
            "E/F->E/V->E/E",
            ridge_over_arch(),
            (_slide((0, RIDGE_END_M + 0.0035, 0)), raise_, _slide((0, -0.010, 0), SLOW)),
            "the reverse: from the end face over the vertex onto the ridge",
        ),
        make(
            "arch-over-point",
            "E/F->E/V->E/F",
            point_over_arch(0.065),
            (_lift(0.003, SLOW), _slide((0.130, 0, 0), 0.008)),
            "moved forward under a flat pyramid, the contact rolls over its point",
        ),
        make(
            "arch-off-point",
            "E/F->E/V->N",
            point_over_arch(0.065, 0.080),
            (_lift(0.003, SLOW), _slide((0.130, 0, 0), 0.008)),
            "moved forward under a pyramid whose point is near its front, the contact leaves "
            "over the point",
        ),
    ]


UNPRODUCIBLE: tuple[Unproducible, ...] = ()
