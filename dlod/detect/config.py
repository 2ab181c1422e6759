"""Detector parameters from a TOML file and overrides, validated with located errors.

The file (all tables optional)::

    smoothing = 1  # moving-average length applied before detection; 1 = none

    [slope]  # SlopeChangeParams
    preset = "hose"  # a Figure 12 set ("hose", "ruler"); the keys below override it
    dm_min = 2e-5

    [oscillation]  # OscillationParams
    t_min = 8
    a_min = 1e-3
    n_min = 3

Precedence, lowest first: the preset, the file, then the overrides given to
:func:`load_detector_config` (the command line's flags). Unless set, ``junction_margin`` follows
the smoothing: (L + 1) // 2 for a moving average of L samples, the samples it rounds a change
over on each side.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import pydantic
from pydantic_core import ErrorDetails

from dlod.detect.params import MAX_WINDOW, SLOPE_PRESETS, OscillationParams, SlopeChangeParams
from dlod.errors import ConfigError

_TOP_LEVEL = {"smoothing", "slope", "oscillation"}
_Params = TypeVar("_Params", SlopeChangeParams, OscillationParams)


@dataclasses.dataclass(frozen=True)
class DetectorConfig:
    """Parameters for a detection run; None where a detector is not configured."""

    slope: SlopeChangeParams | None
    oscillation: OscillationParams | None
    smoothing: int = 1


def load_detector_config(
    path: Path | None,
    slope_overrides: Mapping[str, Any] | None = None,
    oscillation_overrides: Mapping[str, Any] | None = None,
    preset: str | None = None,
    smoothing: int | None = None,
) -> DetectorConfig:
    """Merge preset, file and overrides; a detector with no parameters at all is None.

    :raises ConfigError: for an unreadable or invalid file or an invalid merged value.
    """
    document = _read(path) if path is not None else {}
    slope = dict(_table(path, document, "slope"))
    file_preset = slope.pop("preset", None)
    slope = _with_preset(path, preset or file_preset) | slope | dict(slope_overrides or {})
    oscillation = _table(path, document, "oscillation") | dict(oscillation_overrides or {})
    length = smoothing if smoothing is not None else document.get("smoothing", 1)
    if not isinstance(length, int) or isinstance(length, bool) or not 1 <= length <= MAX_WINDOW:
        raise ConfigError(
            path, f"must be a whole number from 1 to {MAX_WINDOW}, not {length!r}", "smoothing"
        )
    if slope:
        slope.setdefault("junction_margin", (length + 1) // 2)
    return DetectorConfig(
        slope=_build(path, "slope", SlopeChangeParams, slope) if slope else None,
        oscillation=(
            _build(path, "oscillation", OscillationParams, oscillation) if oscillation else None
        ),
        smoothing=length,
    )


def _read(path: Path) -> dict[str, Any]:
    try:
        document = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise ConfigError(path, error.strerror or str(error)) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise ConfigError(path, f"not valid TOML: {error}") from None
    unknown = set(document) - _TOP_LEVEL
    if unknown:
        raise ConfigError(
            path, f"unknown key; known: {', '.join(sorted(_TOP_LEVEL))}", min(unknown)
        )
    return document


def _table(path: Path | None, document: Mapping[str, Any], name: str) -> dict[str, Any]:
    table = document.get(name, {})
    if not isinstance(table, dict):
        raise ConfigError(path, "must be a table", name)
    return dict(table)


def _with_preset(path: Path | None, preset: object) -> dict[str, Any]:
    if preset is None:
        return {}
    if not isinstance(preset, str) or preset not in SLOPE_PRESETS:
        raise ConfigError(path, f"unknown preset {preset!r}; known: hose, ruler", "slope.preset")
    values = dataclasses.asdict(SLOPE_PRESETS[preset]())
    del values["junction_margin"]  # follows the smoothing unless set
    return values


def _build(
    path: Path | None, name: str, kind: Callable[..., _Params], values: Mapping[str, Any]
) -> _Params:
    try:
        return kind(**values)
    except pydantic.ValidationError as error:
        first: ErrorDetails = error.errors()[0]
        key = ".".join([name, *(str(part) for part in first["loc"])])
        raise ConfigError(path, first["msg"], key) from None
