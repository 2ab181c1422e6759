"""The recording's channels: topics, their JSON schemas and how full queues treat them.

Every channel has schema encoding ``jsonschema`` and message encoding ``json``, which Foxglove
decodes as they are; frames and log lines use Foxglove's own ``foxglove.CompressedImage`` and
``foxglove.Log`` so its Image and Log panels show them.

=========================  ===========================  ========  ==============================
topic                      schema                       tier      one message per
=========================  ===========================  ========  ==============================
``/robot/pose``            ``dlod.RobotPose``           data      robot cycle or control tick
``/ft/wrench``             ``dlod.Wrench``              data      F/T sample or control tick
``/features/<name>``       ``dlod.FeatureSample``       data      sample of feature ``<name>``
``/detect/<name>``         ``dlod.DetectorInternals``   data      control tick, per feature
``/events``                ``dlod.TransitionEvent``     critical  detected transition event
``/state``                 ``dlod.CellState``           critical  change of contact or motion state
``/truth``                 ``dlod.GroundTruth``         data      simulated step (or change)
``/camera/jpeg``           ``foxglove.CompressedImage`` frame     camera frame
``/log``                   ``foxglove.Log``             critical  log line (limit trips, faults)
=========================  ===========================  ========  ==============================

``<name>`` is a feature's name (``ft.M_abs``, see :mod:`dlod.features.names`); its unit and
meaning are the channel's metadata.

**Time.** ``stamp_s`` is the sample's own stamp on the control loop's clock (monotonic seconds,
or simulated seconds in a simulation); the ``dlod.*`` messages carry it as ``stamp_s``. The MCAP
``log_time``, which Foxglove plots against, is that stamp in wall-clock nanoseconds: the stamp
plus a fixed offset, wall time minus loop clock, taken once when the recording starts (the
``dlod.recording`` metadata records it as ``clock_offset_ns``). A fixed offset keeps the
spacing of the samples exactly as the loop saw it (a wall-clock step during a run does not
bend it), and Foxglove still shows the time of day. ``publish_time`` is when the control process
handed the message to the recorder, on the same scale; ``foxglove.*`` messages carry the
sample's time as their ``timestamp``.

**Tiers.** The recorder never blocks the control loop: when its queue fills it drops, frames
first (``frame``), then per-tick data (``data``); ``critical`` messages are kept unless the
writer is stuck altogether (see :mod:`dlod.record.writer`).
"""

from __future__ import annotations

import enum
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

POSE = "/robot/pose"
WRENCH = "/ft/wrench"
FEATURES = "/features/"
DETECT = "/detect/"
EVENTS = "/events"
STATE = "/state"
TRUTH = "/truth"
CAMERA = "/camera/jpeg"
LOG = "/log"

DETECTORS_METADATA = "dlod.detectors"
"""MCAP metadata: per feature name, the JSON of its detectors' parameters
(``{"slope": {...} | null, "oscillation": {...} | null}``); ``dlod replay`` uses them."""


class Tier(enum.Enum):
    """What happens to a channel's messages when the recorder's queue is full."""

    FRAME = "frame"  # dropped first: a frame is large, and the next one comes 40 ms later
    DATA = "data"  # dropped when the queue is full: per-tick values
    CRITICAL = "critical"  # kept: events, states, log lines (rare, and what a run is about)


class Stamp(enum.Enum):
    """Where the sample's time goes in the JSON message."""

    STAMP_S = "stamp_s"  # dlod.* schemas: "stamp_s", seconds on the loop's clock
    TIMESTAMP = "timestamp"  # foxglove.* schemas: "timestamp": {"sec", "nsec"}, wall clock


class LogLevel(enum.IntEnum):
    """foxglove.LogLevel; the journald priorities <7>, <6>, <4>, <3>, <2> in that order."""

    DEBUG = 1
    INFO = 2
    WARNING = 3
    ERROR = 4
    FATAL = 5


@dataclass(frozen=True)
class Channel:
    """One channel of a recording: topic, schema and how a full queue treats it."""

    topic: str
    schema_name: str
    schema: Mapping[str, Any]
    tier: Tier
    stamp: Stamp = Stamp.STAMP_S
    metadata: Mapping[str, str] = field(default_factory=dict)

    @property
    def schema_data(self) -> bytes:
        """The JSON schema as MCAP stores it."""
        return json.dumps(self.schema, separators=(",", ":")).encode()


def _object(
    title: str, description: str, properties: Mapping[str, Any], required: tuple[str, ...] = ()
) -> dict[str, Any]:
    schema: dict[str, Any] = {
        "title": title,
        "description": description,
        "type": "object",
        "properties": dict(properties),
    }
    if required:
        schema["required"] = list(required)
    return schema


def _number(description: str, nullable: bool = False) -> dict[str, Any]:
    return {"type": ["number", "null"] if nullable else "number", "description": description}


def _nullable(schema: Mapping[str, Any]) -> dict[str, Any]:
    return {"anyOf": [dict(schema), {"type": "null"}]}


_STAMP_S = _number("the sample's stamp on the control loop's clock, s (monotonic or simulated)")
_TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
    },
}

_POSE6 = _object(
    "dlod.Pose6",
    "a KUKA Cartesian pose or correction: X Y Z in mm, A B C in degrees (Z-Y-X Euler)",
    {
        name: _number(unit)
        for name, unit in (
            ("x_mm", "mm"),
            ("y_mm", "mm"),
            ("z_mm", "mm"),
            ("a_deg", "degrees, about z"),
            ("b_deg", "degrees, about y"),
            ("c_deg", "degrees, about x"),
        )
    },
)
POSE_FIELDS = ("x_mm", "y_mm", "z_mm", "a_deg", "b_deg", "c_deg")

_WRENCH6 = _object(
    "dlod.Wrench6",
    "a wrench in the sensor frame S, as the tool loads the sensor",
    {
        name: _number(unit)
        for name, unit in (
            ("fx_n", "N"),
            ("fy_n", "N"),
            ("fz_n", "N"),
            ("mx_nm", "N·m"),
            ("my_nm", "N·m"),
            ("mz_nm", "N·m"),
        )
    },
)
WRENCH_FIELDS = ("fx_n", "fy_n", "fz_n", "mx_nm", "my_nm", "mz_nm")

POSE_SCHEMA = _object(
    "dlod.RobotPose",
    "the robot's TCP in its base frame (RSI RIst / RSol) and the correction sent",
    {
        "stamp_s": _STAMP_S,
        "frame_id": {"type": "string", "description": "the base frame"},
        "actual": _nullable(_POSE6),
        "commanded": _nullable(_POSE6),
        "correction": _nullable(_POSE6),
    },
    ("stamp_s",),
)

WRENCH_SCHEMA = _object(
    "dlod.Wrench",
    "one F/T reading: raw (gauge offsets in it) and tared (bias and tool gravity removed)",
    {
        "stamp_s": _STAMP_S,
        "frame_id": {"type": "string", "description": "the sensor frame, S"},
        "sequence": {"type": ["integer", "null"], "description": "the driver's sample count"},
        "usable": {"type": "boolean", "description": "no critical status bit, no saturation"},
        "raw": _WRENCH6,
        "tared": _WRENCH6,
        "filtered": _nullable(_WRENCH6),
    },
    ("stamp_s", "raw", "tared"),
)

FEATURE_SCHEMA = _object(
    "dlod.FeatureSample",
    "one sample of a named feature; the channel's metadata gives its unit",
    {
        "stamp_s": _STAMP_S,
        "name": {"type": "string", "description": "the feature, e.g. ft.M_abs"},
        "value": _number("in the feature's unit; null when there is none", nullable=True),
        "valid": {"type": "boolean", "description": "detectors restart after an invalid one"},
        "reason": {"type": "string", "description": "why the sample is invalid"},
    },
    ("stamp_s", "name", "value", "valid"),
)

_SLOPE_INTERNALS = _object(
    "dlod.SlopeInternals",
    "the slope-change detector after the newest sample (dlod.detect.SlopeInternals)",
    {
        "samples": {"type": "integer", "description": "fed since the detector's last reset"},
        "slope": _number("m_i, MSL slope of the newest window, per sample", nullable=True),
        "slope_before": _number("m_(i-k), per sample", nullable=True),
        "dm": _number("Δm_i = m_i - m_(i-k)", nullable=True),
        "dm_ratio": _number("Δm_i / max(|m_(i-k)|, Δm_min)", nullable=True),
        "sigma": _number("RMS deviation of the newest window from its MSL", nullable=True),
        "unexplained_step": _number("|step| between the MSLs no kink explains", nullable=True),
        "last_change": {"type": ["integer", "null"], "description": "latest change_index"},
    },
)

_OSCILLATION_INTERNALS = _object(
    "dlod.OscillationInternals",
    "the oscillation detector's extremum search (dlod.detect.OscillationInternals)",
    {
        "samples": {"type": "integer", "description": "fed since the detector's last reset"},
        "pending_max": _number("running maximum", nullable=True),
        "pending_min": _number("running minimum", nullable=True),
        "chain": {"type": "integer", "description": "extrema in the current chain"},
        "swing_time": {"type": "integer", "description": "samples of the latest swing"},
        "reported": {"type": "boolean", "description": "this episode has had its event"},
    },
)

DETECT_SCHEMA = _object(
    "dlod.DetectorInternals",
    "what the detectors of one feature computed at a control tick",
    {
        "stamp_s": _STAMP_S,
        "feature": {"type": "string"},
        "feature_t_s": _number("stamp of the newest sample the detectors saw", nullable=True),
        "slope": _nullable(_SLOPE_INTERNALS),
        "oscillation": _nullable(_OSCILLATION_INTERNALS),
    },
    ("stamp_s", "feature"),
)

EVENT_SCHEMA = _object(
    "dlod.TransitionEvent",
    "a characteristic change of one feature (paper Table 1): L(a,b,c,d) or P(a,b,c)",
    {
        "stamp_s": _STAMP_S,
        "feature": {"type": "string"},
        "t_s": _number("stamp of the sample whose update reported the event"),
        "change_t_s": _number("stamp of the sample at change_index", nullable=True),
        "kind": {"type": "string", "enum": ["L", "P"]},
        "index": {"type": "integer", "description": "samples since the detector's reset"},
        "change_index": {"type": "integer", "description": "the change, same count"},
        "signature": {"type": "array", "items": {"type": "integer", "minimum": -1, "maximum": 1}},
        "slope_before": _number("L: per sample"),
        "slope_after": _number("L: per sample"),
        "dm_ratio": _number("L"),
        "jump": _number("L: line after minus line before at the change"),
        "level_before": _number("P"),
        "level_after": _number("P: the centre it settles to"),
        "amplitude": _number("P: signed like the first swing"),
        "damping": _number("P: per sample"),
        "period": _number("P: samples"),
        "extrema": {"type": "integer", "description": "P: extrema counted"},
    },
    ("stamp_s", "feature", "kind", "index", "change_index", "signature"),
)

STATE_SCHEMA = _object(
    "dlod.CellState",
    "a change of the recognised contact state or of the motion (a stop and why)",
    {
        "stamp_s": _STAMP_S,
        "contact_state": {"type": ["string", "null"], "description": "N, E/F, ... or null"},
        "previous": {"type": ["string", "null"], "description": "the contact state before"},
        "motion": {"type": ["string", "null"], "description": "moving, stopping, stopped, ..."},
        "task_step": {"type": ["string", "null"], "description": "the task's step, if any"},
        "detail": {"type": "string", "description": "why: the event, the fault, the limit"},
    },
    ("stamp_s",),
)

TRUTH_SCHEMA = _object(
    "dlod.GroundTruth",
    "the simulated plant's contacts and the contact state they amount to",
    {
        "stamp_s": _STAMP_S,
        "state": {"type": "string", "description": "N, V/F, ..., or double"},
        "contacts": {"type": "array", "items": {"type": "string"}, "description": "V/box.F6"},
    },
    ("stamp_s", "state", "contacts"),
)

COMPRESSED_IMAGE_SCHEMA = _object(
    "foxglove.CompressedImage",
    "A compressed image",
    {
        "timestamp": {**_TIME, "description": "Timestamp of image"},
        "frame_id": {"type": "string", "description": "Frame of reference for the image"},
        "data": {
            "type": "string",
            "contentEncoding": "base64",
            "description": "Compressed image data",
        },
        "format": {"type": "string", "description": "Image format"},
    },
)

LOG_SCHEMA = _object(
    "foxglove.Log",
    "A log message",
    {
        "timestamp": {**_TIME, "description": "Timestamp of log message"},
        "level": {
            "title": "foxglove.LogLevel",
            "description": "Log level",
            "oneOf": [{"title": "UNKNOWN", "const": 0}]
            + [{"title": level.name, "const": level.value} for level in LogLevel],
        },
        "message": {"type": "string", "description": "Log message"},
        "name": {"type": "string", "description": "Process or node name"},
        "file": {"type": "string", "description": "Filename"},
        "line": {"type": "integer", "minimum": 0, "description": "Line number in the file"},
    },
)

_FIXED = {
    POSE: (POSE_SCHEMA, Tier.DATA, Stamp.STAMP_S),
    WRENCH: (WRENCH_SCHEMA, Tier.DATA, Stamp.STAMP_S),
    EVENTS: (EVENT_SCHEMA, Tier.CRITICAL, Stamp.STAMP_S),
    STATE: (STATE_SCHEMA, Tier.CRITICAL, Stamp.STAMP_S),
    TRUTH: (TRUTH_SCHEMA, Tier.DATA, Stamp.STAMP_S),
    CAMERA: (COMPRESSED_IMAGE_SCHEMA, Tier.FRAME, Stamp.TIMESTAMP),
    LOG: (LOG_SCHEMA, Tier.CRITICAL, Stamp.TIMESTAMP),
}
_FAMILIES = {
    FEATURES: (FEATURE_SCHEMA, Tier.DATA, Stamp.STAMP_S),
    DETECT: (DETECT_SCHEMA, Tier.DATA, Stamp.STAMP_S),
}
TOPICS = (*_FIXED, *(f"{prefix}<name>" for prefix in _FAMILIES))
"""Every topic; ``<name>`` is a feature's name."""


def feature_topic(name: str) -> str:
    """``/features/<name>``.

    :raises ~dlod.errors.UnknownFeatureError: no feature has that name.
    """
    _feature_metadata(name)
    return FEATURES + name


def detect_topic(name: str) -> str:
    """``/detect/<name>``.

    :raises ~dlod.errors.UnknownFeatureError: no feature has that name.
    """
    _feature_metadata(name)
    return DETECT + name


def channel(topic: str) -> Channel:
    """The channel of ``topic``.

    :raises ValueError: not a topic of :data:`TOPICS`.
    :raises ~dlod.errors.UnknownFeatureError: a feature family's topic names no feature.
    """
    if topic in _FIXED:
        schema, tier, stamp = _FIXED[topic]
        return Channel(topic, schema["title"], schema, tier, stamp)
    for prefix, (schema, tier, stamp) in _FAMILIES.items():
        if topic.startswith(prefix):
            metadata = _feature_metadata(topic[len(prefix) :])
            return Channel(topic, schema["title"], schema, tier, stamp, metadata)
    raise ValueError(f"unknown topic {topic!r}; topics: {', '.join(TOPICS)}")


def _feature_metadata(name: str) -> dict[str, str]:
    from dlod.features.names import feature_spec  # the registry imports numpy; parent only

    spec = feature_spec(name)
    return {"feature": spec.name, "unit": spec.unit, "description": spec.description}
