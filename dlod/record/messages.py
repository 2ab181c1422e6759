"""Message builders for the channels of :mod:`dlod.record.schema`: plain dicts, cheap to build.

Each returns a new dict that the recorder sends as it is; the recorder adds the stamp
(``stamp_s`` or ``timestamp``), so none takes one except where the message reports other
times. Do not change a dict after handing it to :meth:`Recorder.record
<dlod.record.writer.Recorder.record>`: it is serialised later, in the recorder's sender thread.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from dlod.detect import OscillationDetector, SlopeChangeDetector
from dlod.record.schema import POSE_FIELDS, WRENCH_FIELDS, LogLevel


class WrenchLike(Protocol):
    """A wrench as the F/T driver gives it (``dlod.drivers.ft_sensor.codec.Wrench``)."""

    @property
    def force_n(self) -> Sequence[float]: ...

    @property
    def moment_nm(self) -> Sequence[float]: ...


class FeatureSampleLike(Protocol):
    """A feature sample (``dlod.features.FeatureSample``)."""

    @property
    def t_s(self) -> float: ...

    @property
    def value(self) -> float: ...

    @property
    def valid(self) -> bool: ...

    @property
    def reason(self) -> str: ...


class FeatureEventLike(Protocol):
    """A detector's event on a feature (``dlod.features.FeatureEvent``)."""

    @property
    def feature(self) -> str: ...

    @property
    def t_s(self) -> float: ...

    @property
    def change_t_s(self) -> float: ...

    @property
    def event(self) -> _EventLike: ...


class _EventLike(Protocol):
    def to_dict(self) -> dict[str, object]: ...


def pose_message(
    actual: Sequence[float] | None,
    commanded: Sequence[float] | None = None,
    correction: Sequence[float] | None = None,
    frame_id: str = "base",
) -> dict[str, object]:
    """``/robot/pose``: X Y Z (mm) A B C (degrees) of the actual and commanded TCP (RSI
    ``RIst``, ``RSol``) and the correction sent, each None when not known."""
    return {
        "frame_id": frame_id,
        "actual": _named(POSE_FIELDS, actual),
        "commanded": _named(POSE_FIELDS, commanded),
        "correction": _named(POSE_FIELDS, correction),
    }


def wrench_message(
    raw: WrenchLike | Sequence[float] | NDArray[np.float64],
    tared: WrenchLike | Sequence[float] | NDArray[np.float64],
    filtered: WrenchLike | Sequence[float] | NDArray[np.float64] | None = None,
    *,
    usable: bool = True,
    sequence: int | None = None,
) -> dict[str, object]:
    """``/ft/wrench``: Fx Fy Fz (N) Mx My Mz (N·m) in frame S, raw and tared; each a
    driver ``Wrench`` or six numbers (a sequence or an array)."""
    return {
        "frame_id": "S",
        "sequence": sequence,
        "usable": usable,
        "raw": _named(WRENCH_FIELDS, _six(raw)),
        "tared": _named(WRENCH_FIELDS, _six(tared)),
        "filtered": _named(WRENCH_FIELDS, _six(filtered) if filtered is not None else None),
    }


def feature_message(name: str, sample: FeatureSampleLike) -> dict[str, object]:
    """``/features/<name>``: one sample (record it with ``stamp_s=sample.t_s``)."""
    return {
        "name": name,
        "value": sample.value if math.isfinite(sample.value) else None,
        "valid": sample.valid,
        "reason": sample.reason,
    }


def detector_message(
    feature: str, feature_t_s: float | None, detectors: Iterable[object]
) -> dict[str, object]:
    """``/detect/<feature>``: the internals of the feature's detectors after a tick.

    ``feature_t_s`` is the stamp of the newest sample they have seen (the feature's latest
    sample once the tick has stepped them); replay uses it with each detector's sample count
    to find where the detectors restarted. A detector is filed under ``slope`` or
    ``oscillation`` by its class; others are left out.
    """
    message: dict[str, object] = {
        "feature": feature,
        "feature_t_s": feature_t_s,
        "slope": None,
        "oscillation": None,
    }
    for detector in detectors:
        if isinstance(detector, SlopeChangeDetector):
            message["slope"] = detector.internals().to_dict()
        elif isinstance(detector, OscillationDetector):
            message["oscillation"] = detector.internals().to_dict()
    return message


def detectors_metadata(detectors: Mapping[str, Iterable[object]]) -> dict[str, str]:
    """The :data:`~dlod.record.schema.DETECTORS_METADATA` record: for each feature, the
    parameters of its detectors as JSON (``{name: stream.detectors(name)}``)."""
    found = {}
    for feature, attached in detectors.items():
        params: dict[str, object] = {"slope": None, "oscillation": None}
        for detector in attached:
            if isinstance(detector, SlopeChangeDetector):
                params["slope"] = dataclasses.asdict(detector.params)
            elif isinstance(detector, OscillationDetector):
                params["oscillation"] = dataclasses.asdict(detector.params)
        found[feature] = json.dumps(params)
    return found


def event_message(found: FeatureEventLike) -> dict[str, object]:
    """``/events``: a feature's event with both its stamps (record it at ``found.t_s``)."""
    change_t_s = found.change_t_s
    return {
        "feature": found.feature,
        "t_s": found.t_s,
        "change_t_s": change_t_s if math.isfinite(change_t_s) else None,
        **found.event.to_dict(),
    }


def state_message(
    contact_state: str | None = None,
    previous: str | None = None,
    *,
    motion: str | None = None,
    task_step: str | None = None,
    detail: str = "",
) -> dict[str, object]:
    """``/state``: the recognised contact state (``"E/F"``) and the one before, the motion
    (``"moving"``, ``"stopping"``, ``"stopped"``, ``"fault"``), and why."""
    return {
        "contact_state": contact_state,
        "previous": previous,
        "motion": motion,
        "task_step": task_step,
        "detail": detail,
    }


def truth_message(state: str, contacts: Iterable[str]) -> dict[str, object]:
    """``/truth``: the simulated contact state (``"E/E"``, ``"N"``, ``"double"``) and its
    contacts (``"E/groove.E1"``), as ``fakes.plant.GroundTruth.to_dict()`` gives them."""
    return {"state": state, "contacts": sorted(contacts)}


def log_message(level: LogLevel, message: str, name: str = "dlod") -> dict[str, object]:
    """``/log``: one line, e.g. a limit trip or the fault that stopped a move."""
    return {"level": int(level), "message": message, "name": name, "file": "", "line": 0}


def _six(values: WrenchLike | Sequence[float] | NDArray[np.float64]) -> Sequence[float]:
    if isinstance(values, tuple | list):  # the common case first: ABC checks cost a microsecond
        return values
    if isinstance(values, np.ndarray):
        return values.tolist()  # type: ignore[no-any-return]
    if isinstance(values, Sequence):
        return values
    return (*values.force_n, *values.moment_nm)


def _named(names: Sequence[str], values: Sequence[float] | None) -> dict[str, float] | None:
    if values is None:
        return None
    if len(values) != len(names):
        raise ValueError(f"{len(names)} values expected, not {len(values)}")
    return dict(zip(names, map(float, values), strict=True))
