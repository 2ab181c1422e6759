"""Reading one feature signal from a CSV or .npy file, with located errors."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from dlod.errors import MAX_SAMPLE_MAGNITUDE, SignalFileError

MAX_SIGNAL_BYTES = 1 << 30
"""Larger files are refused rather than read into memory (1 GiB is ~10^8 samples of CSV)."""
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?(?:nan|inf|infinity)", re.I)
_FINITE = f"samples must be finite and at most {MAX_SAMPLE_MAGNITUDE:g} in magnitude"


def load_signal(path: Path | str, column: str | None = None) -> NDArray[np.float64]:
    """The samples of one column of a CSV file, or of a 1-D (or 2-D, by column) .npy array.

    A CSV file may start with a header row of names only (then ``column`` is a name or a
    0-based index; a first row with any number in it is data) and may contain blank lines,
    ``#`` comments and a byte-order mark. Numbers are decimal (``-1.5e-3``, ``nan``, ``inf``;
    not ``1_000``). Without ``column`` the file must have exactly one column.

    :raises SignalFileError: if the file cannot be read, is empty, has no such column, or holds
        a value that is not a finite number; the message names the line and column.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError as error:
        raise SignalFileError(path, error.strerror or str(error)) from None
    if size > MAX_SIGNAL_BYTES:
        raise SignalFileError(path, f"{size} bytes is more than the {MAX_SIGNAL_BYTES} allowed")
    if path.suffix.lower() == ".npy":
        return _load_npy(path, column)
    return _load_csv(path, column)


def _load_npy(path: Path, column: str | None) -> NDArray[np.float64]:
    try:
        array = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as error:
        raise SignalFileError(path, f"not a readable .npy array ({error})") from None
    if not isinstance(array, np.ndarray) or array.dtype.kind not in "iuf":
        raise SignalFileError(path, f"holds {array.dtype} values, not numbers")
    if array.ndim == 2:
        if column is None or not column.isdigit() or int(column) >= array.shape[1]:
            raise SignalFileError(
                path, f"is a {array.shape} array: choose a column 0..{array.shape[1] - 1}"
            )
        array = array[:, int(column)]
    elif array.ndim != 1:
        raise SignalFileError(path, f"is a {array.ndim}-D array; a signal is 1-D")
    elif column not in (None, "0"):
        raise SignalFileError(path, f"is a 1-D array and has no column {column!r}")
    samples: NDArray[np.float64] = array.astype(np.float64)
    if samples.size == 0:
        raise SignalFileError(path, "holds no samples")
    bad = np.flatnonzero(~(np.abs(samples) <= MAX_SAMPLE_MAGNITUDE))
    if bad.size:
        raise SignalFileError(path, f"sample {bad[0]} is {samples[bad[0]]}; {_FINITE}")
    return samples


def _load_csv(path: Path, column: str | None) -> NDArray[np.float64]:
    try:
        with path.open(newline="", encoding="utf-8-sig") as file:
            rows = [
                (number, row)
                for number, row in enumerate(csv.reader(file), start=1)
                if row and not row[0].lstrip().startswith("#") and any(c.strip() for c in row)
            ]
    except UnicodeDecodeError:
        raise SignalFileError(path, "is not a UTF-8 text (CSV) file") from None
    except (OSError, csv.Error) as error:
        raise SignalFileError(path, f"cannot be read as CSV ({error})") from None
    if not rows:
        raise SignalFileError(path, "holds no samples")
    first = [c.strip() for c in rows[0][1]]
    header = None if any(_NUMBER.fullmatch(c) for c in first) else first
    if header is not None:
        repeated = sorted({name for name in header if header.count(name) > 1})
        if repeated:
            raise SignalFileError(path, f"names the column {repeated[0]!r} twice", rows[0][0])
    data = rows[1:] if header is not None else rows
    index, name = _column(path, header, len(rows[0][1]), column)
    if not data:
        raise SignalFileError(path, "has a header but no samples")
    samples = np.empty(len(data))
    for j, (number, row) in enumerate(data):
        if index >= len(row):
            raise SignalFileError(path, f"has {len(row)} fields, no column {name}", number)
        text = row[index].strip()
        if not _NUMBER.fullmatch(text):
            raise SignalFileError(path, f"{text!r} in column {name} is not a number", number)
        value = float(text)
        if not abs(value) <= MAX_SAMPLE_MAGNITUDE:
            raise SignalFileError(path, f"column {name} is {text}; {_FINITE}", number)
        samples[j] = value
    return samples


def _column(
    path: Path, header: list[str] | None, width: int, column: str | None
) -> tuple[int, str]:
    """The 0-based index of the chosen column and how to name it in messages."""
    names = header or [str(j) for j in range(width)]
    if column is None:
        if width == 1:
            return 0, repr(names[0])
        raise SignalFileError(path, f"has {width} columns ({', '.join(names)}): choose one")
    if header is not None and column in header:
        return header.index(column), repr(column)
    if column.isdigit() and int(column) < width:
        return int(column), repr(names[int(column)])
    raise SignalFileError(path, f"has no column {column!r}; columns: {', '.join(names)}")
