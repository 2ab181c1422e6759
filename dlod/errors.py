"""The one error tree of dlod.

Every error dlod raises on purpose derives from :class:`DlodError`; some also derive from the
built-in exception a caller would naturally catch (``ValueError``)::

    DlodError
     +-- InputError                  (also ValueError): bad input, reported with its location
     |    +-- InvalidSampleError     a NaN, inf or absurdly large sample reached a detector
     |                               or filter (.index, .value)
     |    +-- SignalFileError        a signal file cannot be read as samples (.path, .line)
     |    +-- ConfigError            a config or parameter file is invalid (.path, .key)
     |    +-- ContactExpressionError a contact-set expression does not parse (.text, .column)
     |    +-- UnknownFeatureError    (also KeyError): no feature of that name (.name, .known)
     |    +-- TaskFileError          a task file is malformed, invalid or inconsistent (.path,
     |                               .errors: every problem as (line, column, message))
     |    +-- RecordingFileError     a recording cannot be read, or lacks what was asked (.path)
     +-- MissingExtraError           (also ImportError): an optional package is not installed
     +-- OutputError                 a result cannot be written (.path)
     +-- ServiceError                dlod serve cannot be reached, or refused a request (.socket)
     +-- DeviceError                 a robot, sensor or camera misbehaves (.device)
          +-- ProtocolError          (also ValueError): bytes that are not the protocol
          |                          (.data, an excerpt); the packet is dropped, never a crash
          +-- DeviceTimeoutError     (also TimeoutError): no reply in time (.request, .timeout_s)
          +-- LinkLostError          the device went silent or the link closed (.silence_s)
          +-- SafetyLimitError       a value would break a limit (.limit, .value); the driver
                                     stops or clamps, never sends it

Later parts (control, tasks) add their branches here.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path


class DlodError(Exception):
    """Base of every error dlod raises on purpose."""


class InputError(DlodError, ValueError):
    """Input that dlod refuses, with a message that says where it is."""


MAX_SAMPLE_MAGNITUDE = 1e15
"""Larger samples are refused: running sums of them could overflow, and no sensor feature in
any unit dlod uses comes near (float64 resolves only 0.1 at this magnitude)."""


class InvalidSampleError(InputError):
    """A NaN, infinite or absurdly large sample was offered; the detector or filter is unchanged."""

    def __init__(self, value: float, index: int) -> None:
        self.value = value
        self.index = index
        super().__init__(
            f"sample {index} is {value!r}: detectors take finite samples of magnitude up to "
            f"{MAX_SAMPLE_MAGNITUDE:g}"
        )

    @staticmethod
    def check(value: float, index: int) -> None:
        """Raise unless ``value`` is finite and at most MAX_SAMPLE_MAGNITUDE in magnitude."""
        if not abs(value) <= MAX_SAMPLE_MAGNITUDE:  # also false for NaN
            raise InvalidSampleError(value, index)


class SignalFileError(InputError):
    """A signal file cannot be read as a column of finite samples."""

    def __init__(self, path: Path | str, message: str, line: int | None = None) -> None:
        self.path = Path(path)
        self.line = line
        where = f"{self.path}:{line}" if line is not None else str(self.path)
        super().__init__(f"{where}: {message}")


class ConfigError(InputError):
    """A config or parameter file is invalid; ``key`` is the dotted path of the bad entry."""

    def __init__(self, path: Path | str | None, message: str, key: str | None = None) -> None:
        self.path = Path(path) if path is not None else None
        self.key = key
        where = str(self.path) if self.path is not None else "parameters"
        if key:
            where += f": {key}"
        super().__init__(f"{where}: {message}")


class ContactExpressionError(InputError):
    """A contact-set expression such as ``E/E1 & (E/E2 | E/E3)`` does not parse."""

    def __init__(self, text: str, column: int, message: str) -> None:
        self.text = text
        self.column = column
        pointer = " " * column + "^"
        super().__init__(f"{message} at column {column + 1}:\n  {text}\n  {pointer}")


class UnknownFeatureError(InputError, KeyError):
    """No feature of the name ``name`` (``ft.M_abs``, ``vision.g``, ...); ``known`` lists them."""

    def __init__(self, name: str, known: Iterable[str]) -> None:
        self.name = name
        self.known = tuple(known)
        super().__init__(f"unknown feature {name!r}; known: {', '.join(self.known)}")

    def __str__(self) -> str:
        return str(self.args[0])  # not KeyError's repr of the message


class TaskFileError(InputError):
    """A task file that must not run: every problem found, each at its line and column.

    ``errors`` holds ``(line, column, message)`` (1-based, columns in characters); ``str()`` is
    one ``FILE:LINE:COLUMN: message`` line per problem, the form editors and CI logs link.
    """

    def __init__(self, path: Path | str, errors: Iterable[tuple[int, int, str]]) -> None:
        self.path = Path(path)
        self.errors = list(errors)
        if not self.errors:
            raise ValueError("a TaskFileError needs at least one error")
        super().__init__(
            "\n".join(f"{self.path}:{line}:{column}: {text}" for line, column, text in self.errors)
        )


class RecordingFileError(InputError):
    """A recording (MCAP) cannot be read, or does not hold what was asked of it."""

    def __init__(self, path: Path | str, message: str) -> None:
        self.path = Path(path)
        super().__init__(f"{self.path}: {message}")


class MissingExtraError(DlodError, ImportError):
    """An optional part needs a package that is not installed (an extra of dlod)."""

    def __init__(self, feature: str, extra: str, module: str) -> None:
        self.extra = extra
        super().__init__(f"{feature} needs {module}: pip install 'dlod[{extra}]'")


class OutputError(DlodError):
    """A result (a plot, a file) cannot be written."""

    def __init__(self, path: Path | str, message: str) -> None:
        self.path = Path(path)
        super().__init__(f"cannot write {self.path}: {message}")


class ServiceError(DlodError):
    """``dlod serve`` at ``socket`` cannot be reached, or refused a request."""

    def __init__(self, socket: Path | str, message: str) -> None:
        self.socket = Path(socket)
        super().__init__(f"{socket}: {message}")


class DeviceError(DlodError):
    """A device (``robot``, ``ft``, ``camera``) misbehaves; ``device`` names it."""

    def __init__(self, device: str, message: str) -> None:
        self.device = device
        super().__init__(f"{device}: {message}")


class ProtocolError(DeviceError, ValueError):
    """Bytes from a device that are not its protocol; ``data`` is an excerpt (at most 80 bytes)."""

    def __init__(self, device: str, message: str, data: bytes = b"") -> None:
        self.data = bytes(data[:80])
        super().__init__(device, message)


class DeviceTimeoutError(DeviceError, TimeoutError):
    """A device did not answer ``request`` within ``timeout_s``; ``detail`` says what is known."""

    def __init__(self, device: str, request: str, timeout_s: float, detail: str = "") -> None:
        self.request = request
        self.timeout_s = timeout_s
        message = f"no reply to {request} within {timeout_s * 1000:.0f} ms"
        super().__init__(device, f"{message} ({detail})" if detail else message)


class LinkLostError(DeviceError):
    """A device went silent for ``silence_s`` or its link closed."""

    def __init__(self, device: str, message: str, silence_s: float | None = None) -> None:
        self.silence_s = silence_s
        super().__init__(device, message)


class SafetyLimitError(DeviceError):
    """A value would break the limit ``limit``; it was not sent."""

    def __init__(self, device: str, limit: str, value: object, message: str = "") -> None:
        self.limit = limit
        self.value = value
        super().__init__(device, message or f"{limit} would be exceeded by {value!r}")
