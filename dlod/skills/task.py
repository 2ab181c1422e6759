"""The task file's model: a cell, a workpiece, named obstacles, an initial state and steps.

A task is the paper's sequence of contact states (section 2.3) written as sensori-motor
primitives (section 4.1): each step takes the workpiece from its initial state A (the previous
step's final state, or the task's ``initial_state``) to its final state E, given as a
contact-set expression (``dlod.contact.parse_contact_expression``)::

    {
        "version": 1,
        "cell": {"name": "groove-cell", "config": "../cell.toml"},
        "workpiece": {"material": "hose", "length_mm": 300, "diameter_mm": 6},
        "obstacles": [
            {"name": "groove", "kind": "groove", "primitives": [{"name": "E1", "type": "E"}]}
        ],
        "initial_state": "N",
        "steps": [
            {
                "skill": "establish_contact",
                "direction": [0, 0, -1],
                "speed_mm_s": 2,
                "max_travel_mm": 20,
                "detect": {"features": ["ft.M_abs"], "preset": "hose"},
                "expect": "E/E1",
            }
        ],
    }

``steps`` is a union discriminated on ``skill``; every model forbids unknown keys and is
frozen. Files are validated strictly (no "2" for 2, no 1 for true), Python callers laxly (a
list for a direction). Units are in the field names (mm, mm/s, deg, s, N, N·m); directions are
in the robot's base frame. Field constraints are absolute sanity bounds; the cell's own limits
and the task's ``limits`` are applied by :mod:`dlod.skills.check`, which also checks the
sequence against the transition graph. A TaskFile that validates is well formed; only a
checked one may run.
"""

from __future__ import annotations

import difflib
import itertools
import math
from typing import Annotated, Any, ClassVar, Literal, Self

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    PlainSerializer,
    PlainValidator,
    ValidationInfo,
    WithJsonSchema,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from dlod.contact import ContactExpression, NoContact, parse_contact_expression
from dlod.control.trajectory import LinearMove, TiltMove
from dlod.detect.config import DetectorConfig, load_detector_config
from dlod.detect.params import MAX_WINDOW, OscillationParams, SlopeChangeParams
from dlod.errors import ConfigError, ContactExpressionError
from dlod.features.names import FEATURES

TASK_FILE_VERSION = 1

MAX_SPEED_MM_S = 250.0
"""At 250 mm/s a move covers 2.5 mm per 10 ms control tick: a transition found k + eps_search
ticks late would be centimetres late. Guarded moves on DLOs run at a few mm/s."""
MAX_ACCEL_MM_S2 = 2000.0
MAX_TRAVEL_MM = 1000.0
"""Longer than any single guarded move in a cell the size of a KUKA KR 15's reach."""
MAX_ANGLE_DEG = 180.0
MAX_TILT_DEG = 90.0
MAX_PIVOT_MM = 2000.0
"""A pivot farther than 2 m from the TCP is outside the cell: a straight move, not a tilt."""
MAX_SPEED_DEG_S = 90.0
MAX_ACCEL_DEG_S2 = 1000.0
MAX_STEP_S = 600.0
"""A step that takes ten minutes is a mistake, not a slow move."""
MAX_FORCE_N = 500.0
"""Far above what a hose or a ruler pushes; the F/T sensor's range is the real bound."""
MAX_MOMENT_NM = 50.0
MAX_STEPS = 1000
MAX_EXPRESSION_CHARS = 200
"""The paper's longest state, ``E/E1 & (E/E2 | E/E3)``, is 20 characters."""
MAX_EXPRESSION_DEPTH = 8
"""Bounds the expression parser's recursion (it is recursive descent)."""
MAX_FEATURES = 8
DEFAULT_ACCEL_MM_S2 = 50.0
"""At 2 mm/s the move reaches its speed after 0.04 s and 0.04 mm."""
DEFAULT_ACCEL_DEG_S2 = 20.0

_NAME = r"^[A-Za-z_][A-Za-z0-9_-]*$"  # a body name of a contact expression (groove.E1)
_PRIMITIVE = r"^[VEF][0-9]+$"  # a named primitive: its kind, then its number (E1, F2)


class _Model(BaseModel):
    model_config = ConfigDict(
        extra="forbid",
        frozen=True,
        allow_inf_nan=False,
        use_attribute_docstrings=True,
    )


def _expression(value: object) -> ContactExpression:
    if isinstance(value, ContactExpression):
        return value
    if not isinstance(value, str):
        raise PydanticCustomError("contact_expression_type", "a contact expression is a string")
    if len(value) > MAX_EXPRESSION_CHARS:
        raise PydanticCustomError(
            "contact_expression_size",
            "a contact expression of more than {size} characters is not a state to wait for",
            {"size": MAX_EXPRESSION_CHARS},
        )
    depth = max(itertools.accumulate(+(c == "(") - (c == ")") for c in value), default=0)
    if depth > MAX_EXPRESSION_DEPTH:
        raise PydanticCustomError(
            "contact_expression_size",
            "parentheses nested deeper than {depth} in a contact expression",
            {"depth": MAX_EXPRESSION_DEPTH},
        )
    try:
        return parse_contact_expression(value)
    except ContactExpressionError as error:
        message = str(error).partition(" at column ")[0]
        raise PydanticCustomError(
            "contact_expression",
            "{message} at column {column} of {text}",
            {"message": message, "column": error.column + 1, "text": repr(value)},
        ) from None


ContactExpr = Annotated[
    ContactExpression,
    PlainValidator(_expression),
    PlainSerializer(str, return_type=str),
    WithJsonSchema(
        {
            "type": "string",
            "description": "a contact-set expression: N, contacts such as E/E1 or "
            "V/groove.F2, & (and, binds tighter), | (or), parentheses",
            "examples": ["N", "E/E1", "E/E1 & (E/E2 | E/E3)"],
        }
    ),
]
"""A contact-set expression, parsed on validation and written back as its text."""


def _known_feature(name: str) -> str:
    if name not in FEATURES:
        close = difflib.get_close_matches(name, FEATURES, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else f"; known: {', '.join(FEATURES)}"
        raise PydanticCustomError(
            "unknown_feature",
            "unknown feature {name}{hint}",
            {
                "name": repr(name),
                "hint": hint,
            },
        )
    return name


FeatureName = Annotated[
    str,
    AfterValidator(_known_feature),
    WithJsonSchema({"type": "string", "enum": list(FEATURES)}),
]
"""A feature of the registry ``dlod.features.names`` (``ft.M_abs``, ``vision.g``, ...)."""


def _unit_vector(direction: tuple[float, float, float]) -> tuple[float, float, float]:
    norm = math.sqrt(sum(c * c for c in direction))
    if not norm > 1e-9:
        raise PydanticCustomError(
            "zero_direction", "a direction needs a length, not {value}", {"value": list(direction)}
        )
    x, y, z = (c / norm for c in direction)
    return (x, y, z)


Direction = Annotated[tuple[float, float, float], AfterValidator(_unit_vector)]
"""[x, y, z] in the robot's base frame; normalised on validation (any length but zero)."""


def _not_zero(angle_deg: float) -> float:
    if angle_deg == 0:
        raise ValueError("angle_deg is 0: the step would do nothing")
    return angle_deg


TurnDeg = Annotated[float, AfterValidator(_not_zero)]
"""deg of a turn or tilt: signed, not 0."""
SpeedMmS = Annotated[float, Field(gt=0, le=MAX_SPEED_MM_S)]
PivotMm = Annotated[float, Field(ge=-MAX_PIVOT_MM, le=MAX_PIVOT_MM)]
AccelMmS2 = Annotated[float, Field(gt=0, le=MAX_ACCEL_MM_S2)]
TravelMm = Annotated[float, Field(gt=0, le=MAX_TRAVEL_MM)]
Seconds = Annotated[float, Field(gt=0, le=MAX_STEP_S)]
StepName = Annotated[str, Field(min_length=1, max_length=80, pattern=r"^[^\x00-\x1f]*$")]


class Detect(_Model):
    """Which features to watch during a move and how to detect a transition in them."""

    features: list[FeatureName] = Field(min_length=1, max_length=MAX_FEATURES)
    """Feature names (``dlod.features.names``), e.g. ``ft.M_abs``, ``vision.g``; each gets its
    own detectors, with the same parameters."""
    combine: Literal["either", "both"] = "either"
    """``either``: the first detection on any feature is the transition; ``both``: every
    feature must detect one, all within ``window_s`` of each other."""
    window_s: float = Field(0.5, gt=0, le=10)
    """s: with ``combine = both``, the longest time between the first and the last feature's
    detection of one transition."""
    start_after_mm: float = Field(0.0, ge=0, le=MAX_TRAVEL_MM)
    """mm of travel along the move before detection starts (paper 5.2: detection only where the
    transition is expected, never while starting or stopping). Detection also waits for the
    move to reach its cruise speed."""
    start_after_deg: float = Field(0.0, ge=0, le=MAX_TILT_DEG)
    """deg of a tilt before detection starts: ``start_after_mm`` for a step that tilts."""
    preset: Literal["derived", "hose", "ruler"] | None = None
    """``derived``: the F/T detectors the F/T signature table was derived with, for the
    workpiece's material (``dlod.skills.recognition.FT_DETECTION``; on ``ft.M_abs`` and
    ``ft.F_abs``): what state recognition from the wrist sensor expects; with ``slope`` or
    ``oscillation`` as well, those serve the other features (``vision.*``, in their units).
    ``hose``, ``ruler``: the paper's Figure 12 slope-change parameters (on |M| in N·m at 10 ms).
    Or ``slope``."""
    slope: SlopeChangeParams | None = None
    """Explicit slope-change (L) parameters, in the unit of the features; instead of ``preset``."""
    oscillation: OscillationParams | None = None
    """Oscillation (P) parameters; without them there is no oscillation detector."""
    smoothing: int = Field(1, ge=1, le=MAX_WINDOW)
    """Samples of a moving average over each feature before detection; 1 = none."""

    @model_validator(mode="after")
    def _detectors(self) -> Detect:
        if self.preset in ("hose", "ruler") and self.slope is not None:
            raise ValueError("give preset or slope, not both")
        if self.preset is None and self.slope is None and self.oscillation is None:
            raise ValueError("no detector: give preset, slope or oscillation")
        if len(set(self.features)) != len(self.features):
            raise ValueError("a feature is listed twice")
        if self.preset == "derived" and self.slope is None and self.oscillation is None:
            return self  # by material, at run time (and in the static check)
        try:
            self.detector_config()
        except ConfigError as error:
            raise ValueError(str(error)) from None
        return self

    def detector_config(self) -> DetectorConfig:
        """The detectors' parameters for each feature (preset or explicit, and the smoothing);
        for the ``derived`` preset see ``dlod.skills.recognition.step_detectors``."""
        slope = self.slope
        if slope is None and (self.preset == "hose" or self.preset == "ruler"):
            slope = load_detector_config(None, preset=self.preset, smoothing=self.smoothing).slope
        return DetectorConfig(slope, self.oscillation, self.smoothing)


class Tilt(_Model):
    """A tilt of the tool about an axis parallel to the base Y axis (RSI's B) through a pivot,
    as a step's motion instead of a straight line: the TCP goes round the pivot and the tool
    turns with it, so the DLO turns about the pivot (a contact, to tilt about it)."""

    angle_deg: TurnDeg = Field(ge=-MAX_TILT_DEG, le=MAX_TILT_DEG)
    """deg about +Y, right-handed: positive turns a DLO that leaves the gripper along +X down.
    Not 0. The most a guarded step tilts (it ends at its transition), a fixed step's whole
    tilt."""
    pivot_mm: tuple[PivotMm, PivotMm, PivotMm]
    """mm: a point of the axis, from the TCP where the step starts, base frame."""
    shift_mm: tuple[PivotMm, PivotMm, PivotMm] = (0.0, 0.0, 0.0)
    """mm: a straight move of the TCP over the whole tilt, in proportion to the angle, base
    frame (a tilt while sliding sideways)."""
    speed_deg_s: float = Field(gt=0, le=MAX_SPEED_DEG_S)
    """deg/s: cruise angular speed."""
    accel_deg_s2: float = Field(DEFAULT_ACCEL_DEG_S2, gt=0, le=MAX_ACCEL_DEG_S2)
    """deg/s²: angular acceleration and planned braking."""

    def tilt_move(self) -> TiltMove:
        """The move the sampler runs."""
        return TiltMove(
            angle_deg=self.angle_deg,
            pivot_mm=self.pivot_mm,
            shift_mm=self.shift_mm,
            speed_deg_s=self.speed_deg_s,
            accel_deg_s2=self.accel_deg_s2,
        )


class _Motion(_Model):
    """A step that moves along a straight line, or tilts (``tilt``): one or the other."""

    model_config = ConfigDict(json_schema_extra=lambda schema: _one_motion_schema(schema))

    name: StepName | None = None
    """For reports and the log; unique within the task."""
    direction: Direction | None = None
    """Unit vector, base frame (a straight move; not with ``tilt``)."""
    speed_mm_s: SpeedMmS | None = None
    """mm/s: cruise speed along ``direction``."""
    accel_mm_s2: AccelMmS2 = DEFAULT_ACCEL_MM_S2
    """mm/s²: acceleration at the start and braking at the planned end."""
    tilt: Tilt | None = None
    """Tilt about a pivot instead of moving straight (then no ``direction``, speeds or
    distances in mm)."""
    timeout_s: Seconds | None = None
    """s: the step fails after this; None: the runner bounds it by the move's duration."""

    _STRAIGHT: ClassVar[tuple[str, ...]] = ("direction", "speed_mm_s")

    @model_validator(mode="after")
    def _one_motion(self) -> Self:
        if self.tilt is not None:
            given = [key for key in self._STRAIGHT if getattr(self, key) is not None]
            if self.accel_mm_s2 != DEFAULT_ACCEL_MM_S2:
                given.append("accel_mm_s2")
            if given:
                raise ValueError(f"a step with tilt moves by it: no {', '.join(given)}")
        else:
            missing = [key for key in self._STRAIGHT if getattr(self, key) is None]
            if missing:
                raise ValueError(f"a straight move needs {', '.join(missing)} (or give tilt)")
        detect = getattr(self, "detect", None)
        if isinstance(detect, Detect):
            if self.tilt is not None and detect.start_after_mm:
                raise ValueError("a tilt's detection starts after start_after_deg, not _mm")
            if self.tilt is None and detect.start_after_deg:
                raise ValueError(
                    "a straight move's detection starts after start_after_mm, not _deg"
                )
        return self

    @property
    def unit(self) -> str:
        """The unit of the step's travel: mm, or deg for a tilt."""
        return "deg" if self.tilt is not None else "mm"

    def _straight(self, travel_mm: float | None) -> LinearMove:
        if self.direction is None or self.speed_mm_s is None or travel_mm is None:
            raise ValueError("not a straight move")  # the validator has made sure it is one
        return LinearMove(
            direction=self.direction,
            speed_mm_s=self.speed_mm_s,
            accel_mm_s2=self.accel_mm_s2,
            max_travel_mm=travel_mm,
        )


def _one_motion_schema(schema: dict[str, Any]) -> None:
    """The JSON Schema of a step: a straight move's keys, or ``tilt``."""
    properties = schema.get("properties", {})
    straight = [key for key in ("direction", "speed_mm_s") if key in properties]
    travel = "distance_mm" if "distance_mm" in properties else "max_travel_mm"
    schema["oneOf"] = [
        {"required": [*straight, travel], "not": {"required": ["tilt"]}},
        {"required": ["tilt"]},
    ]


class _GuardedMove(_Motion):
    """The fields of a guarded move until a transition to E (establish_contact, move_until)."""

    max_travel_mm: TravelMm | None = None
    """mm along ``direction``: the move ends here at the latest (a failed step if E is not
    reached by then); a tilt's is its ``angle_deg``."""
    detect: Detect
    expect: ContactExpr
    """The final state E, e.g. ``E/E1`` or ``E/E1 & (E/E2 | E/E3)``."""

    _STRAIGHT: ClassVar[tuple[str, ...]] = ("direction", "speed_mm_s", "max_travel_mm")

    def motion(self) -> LinearMove | TiltMove:
        """The guarded move: straight (direction, speed, acceleration, travel) or a tilt."""
        return (
            self.tilt.tilt_move() if self.tilt is not None else self._straight(self.max_travel_mm)
        )

    @property
    def travel(self) -> float:
        """How far the move may go (mm, or deg for a tilt)."""
        if self.tilt is not None:
            return abs(self.tilt.angle_deg)
        return self.max_travel_mm or 0.0


class EstablishContact(_GuardedMove):
    """A guarded move (straight, or a tilt) from N or any stable state until one new contact: E."""

    skill: Literal["establish_contact"]


class MoveUntil(_GuardedMove):
    """A guarded move (straight, or a tilt) that keeps a contact set until a transition to E."""

    skill: Literal["move_until"]
    keep: ContactExpr
    """Must hold throughout the move (and in A and E), e.g. ``E/E1``; losing it fails the step."""


class Rotate(_Model):
    """A reorientation: turn the gripper about its vertical tool axis z through the TCP (the TCP
    stays where it is), without detection."""

    skill: Literal["rotate"]
    name: StepName | None = None
    """For reports and the log; unique within the task."""
    angle_deg: TurnDeg = Field(ge=-MAX_ANGLE_DEG, le=MAX_ANGLE_DEG)
    """deg about tool z (vertical), right-handed: seen from above, positive turns
    counter-clockwise if tool z points up, clockwise if it points down. Not 0."""
    speed_deg_s: float = Field(gt=0, le=MAX_SPEED_DEG_S)
    """deg/s: cruise angular speed."""
    accel_deg_s2: float = Field(DEFAULT_ACCEL_DEG_S2, gt=0, le=MAX_ACCEL_DEG_S2)
    """deg/s²: angular acceleration and braking."""
    expect: ContactExpr | None = None
    """The state after the turn; None: unchanged (E = A)."""
    timeout_s: Seconds | None = None
    """s: the step fails after this; None: the runner bounds it by the turn's duration."""


class _FixedMove(_Motion):
    """The fields of a move of a fixed distance or tilt (retreat, move_keeping)."""

    distance_mm: TravelMm | None = None
    """mm along ``direction``: the whole move (it is not ended by the transition it is for); a
    tilt's is its ``angle_deg``."""

    _STRAIGHT: ClassVar[tuple[str, ...]] = ("direction", "speed_mm_s", "distance_mm")

    def motion(self) -> LinearMove | TiltMove:
        """The move (straight, ``max_travel_mm`` its ``distance_mm``; or the tilt)."""
        if self.tilt is not None:
            return self.tilt.tilt_move()
        return self._straight(self.distance_mm)

    @property
    def travel(self) -> float:
        """The whole move (mm, or deg for a tilt)."""
        if self.tilt is not None:
            return abs(self.tilt.angle_deg)
        return self.distance_mm or 0.0


class Retreat(_FixedMove):
    """Move a fixed distance, usually away from every obstacle, back to N (or to ``expect``)."""

    skill: Literal["retreat"]
    detect: Detect | None = None
    """Optional: detections are reported (the contacts leaving), they do not stop the move."""
    expect: ContactExpr = Field(NoContact(), json_schema_extra={"default": "N"})
    """The state after the retreat; N unless given."""


class MoveKeeping(_FixedMove):
    """A guarded move of a fixed distance that keeps the state it starts in (E = A).

    After ``establish_contact``: press on by ``distance_mm`` (or tilt by ``tilt``) while the
    contact holds; in N: a transfer move that must touch nothing. Any transition its detectors
    see stops it, and the step fails (the state changed, or the evidence fits nothing).
    """

    skill: Literal["move_keeping"]
    detect: Detect | None = None
    """The detectors that watch for a change of state (there is no target state); without them
    nothing watches it: the state is taken as kept (a press on whose bending of |M| no
    signature describes; ``dlod check`` warns), the safety limits still apply."""

    @property
    def expect(self) -> None:
        """E = A: the state the step starts in (a move_keeping has no ``expect`` key)."""
        return None


class WaitStable(_Model):
    """Hold still until the features settle (after a spontaneous transition, an oscillation)."""

    skill: Literal["wait_stable"]
    name: StepName | None = None
    """For reports and the log; unique within the task."""
    max_peak_to_peak: dict[FeatureName, Annotated[float, Field(gt=0)]] = Field(
        min_length=1, max_length=MAX_FEATURES
    )
    """Per feature, in its unit (``dlod.features.names``): stable once its peak-to-peak over the
    last ``settle_s`` is at most this, for every feature listed."""
    settle_s: float = Field(gt=0, le=60)
    """s: the window over which the features must stay within their band."""
    timeout_s: Seconds
    """s: the step fails if the features have not settled by then (longer than settle_s)."""
    expect: ContactExpr | None = None
    """The state after the wait; None: unchanged (E = A). Nothing moves, so E must hold in A."""


AnyStep = EstablishContact | MoveUntil | Rotate | Retreat | MoveKeeping | WaitStable
Step = Annotated[AnyStep, Field(discriminator="skill")]
"""One sensori-motor primitive of a task, chosen by its ``skill``."""

SKILLS = ("establish_contact", "move_until", "rotate", "retreat", "move_keeping", "wait_stable")


class Cell(_Model):
    """The cell the task is written for."""

    name: str = Field(min_length=1, max_length=80, pattern=_NAME)
    """The cell's name, for reports and the log."""
    config: str | None = Field(None, min_length=1)
    """Path of the cell file (TOML), relative to the task file; ``dlod check --config``
    overrides it."""
    simulation: str | None = Field(None, min_length=1, max_length=80, pattern=_NAME)
    """The simulated cell that stands in for it with ``dlod run --sim`` (a scenario of
    ``python -m fakes.scenarios list``: its DLO and obstacles; its scripted moves are not
    played)."""


_Width = Annotated[float, Field(gt=0, le=500)]
_Thickness = Annotated[float, Field(gt=0, le=100)]


class Workpiece(_Model):
    """The DLO: its material and size (the paper's section 5.2 materials)."""

    material: Literal["hose", "wire", "ruler"]
    """``hose`` (pneumatic, polyurethane), ``wire`` (spring steel) or ``ruler`` (spring-steel
    strip)."""
    length_mm: float = Field(gt=0, le=5000)
    """mm: free length from the gripper to the free end."""
    diameter_mm: float | None = Field(None, gt=0, le=100)
    """mm: outer diameter of a hose or wire."""
    inner_diameter_mm: float | None = Field(None, gt=0, le=100)
    """mm: inner diameter of a hose (optional)."""
    section_mm: tuple[_Width, _Thickness] | None = None
    """mm: [width, thickness] of a ruler's rectangular cross section, e.g. [18, 0.5]."""

    @model_validator(mode="after")
    def _size(self) -> Workpiece:
        if self.material == "ruler":
            if self.section_mm is None or self.diameter_mm is not None:
                raise ValueError("a ruler has a section_mm [width, thickness], not a diameter_mm")
        elif self.diameter_mm is None or self.section_mm is not None:
            raise ValueError(f"a {self.material} has a diameter_mm, not a section_mm")
        if self.inner_diameter_mm is not None:
            if self.material != "hose":
                raise ValueError(f"only a hose has an inner_diameter_mm, not a {self.material}")
            if self.diameter_mm is not None and self.inner_diameter_mm >= self.diameter_mm:
                raise ValueError("inner_diameter_mm must be less than diameter_mm")
        return self


_PRIMITIVE_KINDS = {"V": "a vertex (V)", "E": "an edge (E)", "F": "a face (F)"}


class Primitive(_Model):
    """A named primitive of an obstacle, as contact expressions name it (``E1`` in ``E/E1``)."""

    name: str = Field(pattern=_PRIMITIVE)
    """Its kind letter, then its number: ``E1``, ``F2``, ``V3``."""
    type: Literal["V", "E", "F"]
    """Vertex, edge or face; the name's first letter."""

    @field_validator("type")
    @classmethod
    def _name_says_type(cls, value: str, info: ValidationInfo) -> str:
        name = info.data.get("name")
        if isinstance(name, str) and name[:1] != value:
            raise ValueError(f"{name} names {_PRIMITIVE_KINDS[name[0]]}, but its type is {value}")
        return value


class Obstacle(_Model):
    """A rigid obstacle (convex parts) and the primitives the task names."""

    name: str = Field(min_length=1, max_length=80, pattern=_NAME)
    """The body name, as in ``E/groove.E1`` and in the recognised contacts."""
    kind: Literal["groove", "box", "wedge", "pyramid", "hull"]
    """Its shape: the paper's U-groove, or one convex box, wedge, pyramid or hull."""
    primitives: list[Primitive] = Field(min_length=1)
    """The primitives the steps may name."""


class Limits(_Model):
    """The task's own limits, each at most the cell's (checked by ``dlod check``)."""

    max_speed_mm_s: SpeedMmS | None = None
    """mm/s: the fastest any step may move the TCP."""
    max_force_n: float | None = Field(None, gt=0, le=MAX_FORCE_N)
    """N: |F| (tared) that stops the robot whatever the step does."""
    max_moment_nm: float | None = Field(None, gt=0, le=MAX_MOMENT_NM)
    """N·m: |M| (tared) that stops the robot whatever the step does."""
    max_travel_mm: TravelMm | None = None
    """mm: the longest travel of any one move (max_travel_mm, distance_mm)."""


class TaskFile(_Model):
    """A task: the workpiece taken from ``initial_state`` through ``steps``, one after another."""

    model_config = ConfigDict(
        json_schema_extra={"$schema": "https://json-schema.org/draft/2020-12/schema"},
        title="dlod task file",
    )

    schema_uri: str | None = Field(None, alias="$schema")
    """Ignored: lets an editor find the schema (``dlod schema --output task.schema.json``)."""
    version: Literal[1]
    """The task file format's version: 1."""
    description: str | None = Field(None, max_length=2000)
    """Free text for the operator."""
    cell: Cell
    workpiece: Workpiece
    obstacles: list[Obstacle] = Field(min_length=1)
    """Every obstacle the steps name, with its named primitives."""
    initial_state: ContactExpr
    """The state before the first step, usually ``N``."""
    limits: Limits | None = None
    """Optional limits below the cell's."""
    steps: list[Step] = Field(min_length=1, max_length=MAX_STEPS)
    """The primitives, in order; step k starts in step k - 1's final state."""


def step_label(index: int, step: AnyStep) -> str:
    """``step 3 'lower onto E1'`` (1-based), for reports."""
    return f"step {index + 1}" + (f" {step.name!r}" if step.name else "")
