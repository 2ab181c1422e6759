"""The force/torque signature table: Table 2's counterpart for the wrist sensor, derived from
the simulated plant.

The paper gives no such table: "similar results as in Table 2 can be expected" (3.3). This one
is what the project's plant shows, written by ``python bench/derive_ft_table.py --write`` (the
block between the markers below; do not edit it by hand, rerun the script):

- **Data**: every scenario of ``fakes.scenarios`` at its own speed, each once noise-free (the
  paper's ideal sensor, 3.3) and with four seeds of white noise of the cell's F/T board
  (``fakes.cell.PAPER_RESOLUTION``: about 0.15-0.2 N and 2e-5 N·m per component at 1 kHz).
- **Features**: the control loop's F/T path (moving average of 10 samples, tare at rest,
  |F| and |M|, a tick every 10 ms) with the detectors of
  :data:`dlod.skills.recognition.FT_DETECTION` for the scenario's DLO: slope changes
  L(a,b,c,d) on |M| (``M_abs``) and |F| (``F_abs``), oscillations P(s,w,q) on |M| (``M_abs:P``).
- **Matching**: events whose change falls in an acceleration or braking of the gripper
  (± 0.25 s) are dropped, as the recognizer is blanked there; an event belongs to a ground-truth
  transition (``fakes.scenarios.ft_replay.truth_transitions``) when its change lies between the
  transition's start and end ± 0.15 s.
- **Generalisation**, element by element over every signature seen at that transition: the sign
  if it was always the same, ``±1`` if it was non-zero with both signs, a letter (any) otherwise;
  ``—`` if the column never had an event there (an event in it then contradicts the row, see
  ``RecognitionConfig.absent_cells``).

**Limits.** Each row comes from one scenario (N→V/F, N→E/E, N→E/F from several), one material
and one speed: the V/F and ridge rows from the 1 mm spring-steel wire, the ceiling rows (E/F,
most of E/V) from the hose, none from the ruler. One or two signatures per row are no
statistics: a slower run, another DLO or friction may bend the curves otherwise (see
docs/recognition.md for the held-out numbers). Element-wise generalisation forgets correlations
(``(±1,±1,±1)`` was seen only as ``(-1,-1,1)`` and ``(1,1,-1)``). Under the cell's noise |F| is
silent (noise of about 0.05 N per component after the filter, against contact forces of at
most 0.02 N), so its column only helps a finer force sensor. N→V/F, N→E/E and N→E/F look
alike (so the paper: "the same result is obtained for N→E/E or N→E/F"): only the step's
expected state tells them apart. Transitions
the scenarios produce only while the gripper brakes or between short moves are blanked and
have no row (listed below); from their source state they are unexpected to the F/T sensor.

One row is added after the derived ones, by hand: :data:`SLIDE_OFF_TABLE` (the groove's slide
off an edge against the face below, seen in one run, not derived).
"""

from __future__ import annotations

from dlod.contact.signatures import EventKind, SignatureTable

FT_FEATURES = ("M_abs", "F_abs", "M_abs:P")
"""|M| and |F| slope changes (L), |M| oscillations (P); streams in ``recognition.FT_STREAMS``."""
FT_KINDS: dict[str, EventKind] = {"M_abs": "L", "F_abs": "L", "M_abs:P": "P"}

# BEGIN DERIVED (bench/derive_ft_table.py --write)
# 2026-12-15, commit b2b13a3, noise-free and 4 noise seeds
# Rows from (scenario runs):
#   N→V/F: body-rises-to-end, end-lies-down, end-off-face, end-onto-face, end-slides-off-side,
#       end-slides-over-front, end-slides-over-ridge
#   V/F→N: end-off-face
#   V/F→V/E→N: end-slides-off-side
#   V/F→V/E→E/E: end-slides-over-front
#   V/F→V/E→V/F: end-slides-over-ridge
#   N→E/E: arch-onto-ceiling-edge, arch-past-ridge-end-onto-face, arch-rolls-under-face,
#       body-off-ridge, body-onto-ridge, body-slides-off-ridge-end, body-slides-over-bend,
#       groove-insertion, ridge-runs-out-at-end, ridge-runs-out-onto-face
#   E/E→N: body-off-ridge
#   E/E→V/E→N: ridge-runs-out-at-end
#   E/E→V/E→V/F: ridge-runs-out-onto-face
#   E/E→E/V→N: body-slides-off-ridge-end
#   E/E→E/V→E/E: body-slides-over-bend
#   N→E/F: arch-from-face-over-ridge-end, arch-off-ceiling, arch-off-point, arch-onto-ceiling,
#       arch-over-point, arch-rolls-to-edge
#   E/F→N: arch-off-ceiling
#   E/E→E/F: arch-rolls-under-face
#   E/F→E/E: arch-rolls-to-edge
#   E/F→E/V→E/F: arch-over-point
#   E/F→E/V→N: arch-off-point
# Left out:
#   V/F→E/F: seen 10x, never detected
#   E/E→E/V→E/F: seen 5x, never detected
#   E/F→V/F: seen 5x, never detected
#   E/F→E/V→E/E: seen 5x, never detected
FT_TABLE = SignatureTable.parse(
    FT_FEATURES,
    kinds=FT_KINDS,
    text="""
N→V/F       | (0,0,1,1)    | (0,0,1,1)    | —            # 35/35 detected
N→E/E       | (0,0,1,1)    | (0,0,1,1)    | —            # 47/50 detected
N→E/F       | (0,0,1,1)    | (0,0,1,1)    | —            # 30/30 detected
V/F→N       | (0,-1,0,1)   | (0,-1,0,1)   | —            # 5/5 detected
V/F→V/E→N   | —            | —            | (-1,-1,1)    # 5/5 detected
V/F→V/E→V/F | (0,1,-1,-1)  | (-1,1,-1,-1) | —            # 5/5 detected
V/F→V/E→E/E | (0,0,-1,-1)  | (0,0,-1,-1)  | —            # 5/5 detected
E/E→N       | (0,-1,0,1)   | (0,-1,0,1)   | —            # 5/5 detected
E/E→E/F     | —            | (0,0,0,-1)   | —            # 1/5 detected
E/E→V/E→N   | —            | —            | (-1,-1,q)    # 5/5 detected
E/E→V/E→V/F | (0,0,-1,-1)  | (0,0,-1,-1)  | —            # 5/5 detected
E/E→E/V→N   | —            | —            | (±1,±1,±1)   # 5/5 detected
E/E→E/V→E/E | (0,0,-1,-1)  | —            | —            # 5/5 detected
E/F→N       | (0,-1,c,1)   | —            | —            # 5/5 detected
E/F→E/E     | (0,1,1,1)    | —            | —            # 1/5 detected
E/F→E/V→N   | (0,-1,c,1)   | —            | (s,1,q)      # 5/5 detected
E/F→E/V→E/F | (0,b,c,±1)   | (0,-1,-1,1)  | —            # 5/5 detected
""",
)
# END DERIVED


SECOND_CONTACT_TABLE = SignatureTable.parse(
    FT_FEATURES,
    kinds=FT_KINDS,
    text="""
N→V/F       | (0,b,1,1)    | (0,f,g,h)    | —
N→E/E       | (0,b,1,1)    | (0,f,g,h)    | —
N→E/F       | (0,b,1,1)    | (0,f,g,h)    | —
""",
)
"""A new contact while another is kept (``move_until``: ``E/E1`` kept, ``E/E2 | E/E3`` next).

Not derived, reasoned (the graph describes one contact; paper footnote 2: the second contact is
the trigger of the next motion): the kept contact already loads the sensor, so |M| may already
rise or fall (b any) when the new one begins; the new one stiffens the DLO against the motion,
bending |M| upwards (slope after it rising, c = d = 1), without a jump. |F| is left free (it is
noise under the cell's sensor); an oscillation is no new contact. Checked on the groove
(``groove-insertion``: E/E1 kept, E3 pressed on by lowering comes at L(0,1,1,1)) and on the
tilting groove's last contact (``groove-insertion-tilt``: E/F1 kept, the end lying down on F2
bends |M| up by 2.5 %, L(0,1,1,1) with 2 s windows). On the tilting groove E3 comes with no
change at all (README, "Running a task"): a new contact need not show."""


SLIDE_OFF_TABLE = SignatureTable.parse(
    FT_FEATURES,
    kinds=FT_KINDS,
    text="""
E/E→E/F     | —            | —            | (±1,±1,±1)
""",
)
"""Seen, not derived: the DLO pushed down off an edge onto the face below it springs against the
face and rings (an oscillation on |M|). From ``groove-insertion-tilt`` run by
``examples/tasks/hose_into_groove.json`` (the hose pressed off E1 against F1: P(1,1,1) 0.1 s
after the truth's change); the derivation leaves the groove out, its contacts being double.
One scenario, one run: a row to replace when a derivation covers double contacts."""

FT_TABLE = SignatureTable(FT_FEATURES, (*FT_TABLE.rows, *SLIDE_OFF_TABLE.rows), FT_KINDS)
