"""The cell's configuration file (TOML): one section per device, each a pydantic model.

::

    [robot]  # dlod.drivers.kuka_rsi.config.RsiConfig
    [ft]  # dlod.drivers.ft_sensor.config.FtConfig
    [camera]  # dlod.drivers.camera.config.CameraConfig

A section may be left out when the cell has no such device. Errors name the file and the dotted
key (``robot.cycle_ms``); unknown keys are errors, not ignored.
"""

from __future__ import annotations

import importlib
import tomllib
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from dlod.errors import ConfigError

SECTIONS = {
    "robot": ("dlod.drivers.kuka_rsi.config", "RsiConfig"),
    "ft": ("dlod.drivers.ft_sensor.config", "FtConfig"),
    "camera": ("dlod.drivers.camera.config", "CameraConfig"),
    "control": ("dlod.control.safety", "ControlConfig"),
    "vision": ("dlod.features.vision.config", "VisionConfig"),
    "service": ("dlod.service.config", "ServiceConfig"),
}
"""Section name -> (module, pydantic model); imported only when the section is read."""

M = TypeVar("M", bound=BaseModel)


def read_toml(path: Path | str) -> dict[str, Any]:
    """The TOML document as a dict, or a ConfigError with the file and the parser's line."""
    path = Path(path)
    try:
        with path.open("rb") as file:
            return tomllib.load(file)
    except OSError as error:
        raise ConfigError(path, f"cannot read: {error.strerror or error}") from error
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(path, f"not valid TOML: {error}") from error


def load_section(path: Path | str, section: str, model: type[M]) -> M:
    """Section ``section`` of the cell file at ``path``, validated by ``model``."""
    document = read_toml(path)
    if section not in document:
        raise ConfigError(path, f"no [{section}] section", key=section)
    return validate(path, section, document[section], model)


def validate(path: Path | str | None, section: str, data: object, model: type[M]) -> M:
    """``data`` validated by ``model``; the first error as a ConfigError with its dotted key."""
    try:
        return model.model_validate(data)
    except ValidationError as error:
        first = error.errors()[0]
        key = ".".join([section, *(str(part) for part in first["loc"])])
        raise ConfigError(path, first["msg"], key=key) from error


def section_model(section: str) -> type[BaseModel]:
    """The pydantic model of a section (``robot``, ``ft``, ``camera``)."""
    module, name = SECTIONS[section]
    model: type[BaseModel] = getattr(importlib.import_module(module), name)
    return model
