"""Reading a task file: strict JSON with a position for every value, then the TaskFile model.

Every problem is reported as ``FILE:LINE:COLUMN: message`` (1-based; columns count characters,
as Python's ``json`` and editors do), at the offending value, or at the key of an unknown key,
or at the object that lacks a key. All problems are collected, not just the first::

    task = load_task("examples/tasks/hose_into_groove.json")  # raises TaskFileError
    task.model  # the TaskFile
    task.position(("steps", 1, "speed_mm_s"))  # Position(line=37, column=21)

Why the position map is written here: Python's ``json`` reports a position only for syntax
errors, and pydantic's errors give a path (``("steps", 2, "speed_mm_s")``), not a place in the
text. The one Python package that maps JSON pointers to positions (``json-source-map``) is a
small single-maintainer project, not a dependency to take on for 150 lines; YAML parsers that
track positions (ruamel.yaml) read YAML, which is not JSON (tabs, duplicate keys, escapes).
:class:`_Scanner` is a strict RFC 8259 recursive-descent parser: every string and number token
is decoded by ``json.loads`` itself, so the values are exactly Python's; on top it rejects what
``json`` lets through and a task file must not contain (NaN and Infinity, duplicate keys) and
bounds nesting and size.
"""

from __future__ import annotations

import bisect
import difflib
import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeAlias, get_args

from pydantic import BaseModel, ValidationError
from pydantic_core import ErrorDetails

from dlod.errors import TaskFileError
from dlod.skills.task import SKILLS, TaskFile

Pointer = tuple[str | int, ...]
"""A path into the document: ``("steps", 2, "speed_mm_s")``."""
JsonValue: TypeAlias = dict[str, "JsonValue"] | list["JsonValue"] | str | int | float | bool | None

MAX_FILE_BYTES = 1 << 20
"""A task of a thousand steps is about 300 kB; a larger file is not a task."""
MAX_DEPTH = 32
"""The model nests six deep; far deeper JSON would only exhaust the parser's stack."""

_WHITESPACE = re.compile(r"[ \t\n\r]*")
_STRING = re.compile(r'"(?:[^"\\\x00-\x1f]|\\["\\/bfnrt]|\\u[0-9a-fA-F]{4})*"')
_NUMBER = re.compile(r"-?(?:0|[1-9][0-9]*)(?:\.[0-9]+)?(?:[eE][+-]?[0-9]+)?")
_ESCAPE = re.compile(r'\\(?:["\\/bfnrt]|u[0-9a-fA-F]{4})')
_LITERALS = {"true": True, "false": False, "null": None}
_NOT_JSON = ("NaN", "Infinity", "-Infinity")


@dataclass(frozen=True, order=True, slots=True)
class Position:
    """A place in the text: 1-based line and column (in characters)."""

    line: int
    column: int


@dataclass(frozen=True, slots=True)
class Place:
    """Where one value of the document is, and where its key is (members of objects)."""

    value: Position
    key: Position | None = None


@dataclass
class SourceMap:
    """The parsed document and the place of each of its values, by pointer."""

    data: JsonValue
    places: dict[Pointer, Place] = field(default_factory=dict)

    def position(self, pointer: Pointer, *, at_key: bool = False) -> Position:
        """Where the value at ``pointer`` is (or its key); else its nearest existing parent."""
        for end in range(len(pointer), -1, -1):
            place = self.places.get(pointer[:end])
            if place is not None:
                if at_key and end == len(pointer) and place.key is not None:
                    return place.key
                return place.value
        return Position(1, 1)

    def get(self, pointer: Pointer) -> JsonValue:
        """The value at ``pointer``, or None if there is none."""
        node = self.data
        for part in pointer:
            found, node = _child(node, part)
            if not found:
                return None
        return node


def _child(node: JsonValue, part: str | int) -> tuple[bool, JsonValue]:
    """Whether ``node`` has the member or item ``part``, and its value."""
    if isinstance(node, dict) and isinstance(part, str) and part in node:
        return True, node[part]
    if isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
        return True, node[part]
    return False, None


class JsonSyntaxError(ValueError):
    """Text that is not strict JSON, at ``position``."""

    def __init__(self, position: Position, message: str) -> None:
        self.position = position
        self.message = message
        super().__init__(f"{position.line}:{position.column}: {message}")


def parse_json(text: str) -> SourceMap:
    """The document and its places.

    :raises JsonSyntaxError: at the first place that is not strict JSON.
    """
    return _Scanner(text).document()


@dataclass(frozen=True)
class LoadedTask:
    """A task file that validates: its model, its text's places and its path."""

    path: Path
    model: TaskFile
    source: SourceMap

    def position(self, pointer: Pointer, *, at_key: bool = False) -> Position:
        """Where the value at ``pointer`` is in the file."""
        return self.source.position(pointer, at_key=at_key)


def load_task(path: Path | str) -> LoadedTask:
    """Read and validate a task file; nothing is checked against the graph or the cell here.

    :raises TaskFileError: with every problem found, each at its line and column.
    """
    path = Path(path)
    text = read_text(path)
    return parse_task(text, path)


def read_text(path: Path) -> str:
    """The file's text (UTF-8, a BOM allowed), or a TaskFileError at line 1."""
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise TaskFileError(path, [(1, 1, f"{size} bytes: larger than {MAX_FILE_BYTES}")])
        data = path.read_bytes()
    except OSError as error:
        raise TaskFileError(path, [(1, 1, f"cannot read: {error.strerror or error}")]) from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        line = data.count(b"\n", 0, error.start) + 1
        column = error.start - (data.rfind(b"\n", 0, error.start) + 1) + 1
        raise TaskFileError(path, [(line, column, "not UTF-8 text")]) from None


def parse_task(text: str, path: Path | str = "<task>") -> LoadedTask:
    """Validate the text of a task file (see :func:`load_task`)."""
    path = Path(path)
    try:
        source = parse_json(text)
    except JsonSyntaxError as error:
        where = error.position
        raise TaskFileError(path, [(where.line, where.column, error.message)]) from None
    try:
        model = TaskFile.model_validate_json(text, strict=True)
    except ValidationError as error:
        located = sorted(_located(source, e) for e in error.errors(include_url=False))
        raise TaskFileError(path, [(p.line, p.column, m) for p, m in located]) from None
    return LoadedTask(path, model, source)


def format_pointer(pointer: Sequence[str | int]) -> str:
    """``steps/2/speed_mm_s``: the JSON pointer without its leading slash (RFC 6901 escapes)."""
    return "/".join(str(p).replace("~", "~0").replace("/", "~1") for p in pointer) or "(top)"


# -- pydantic errors located -------------------------------------------------------------------


def _located(source: SourceMap, error: ErrorDetails) -> tuple[Position, str]:
    loc = error["loc"]
    in_key = bool(loc) and loc[-1] == "[key]"  # a bad key of a mapping (a feature name)
    pointer, tags = _pointer(source.data, loc[:-1] if in_key else loc)
    kind = error["type"]
    message = _message(error, pointer, tags)
    if kind == "extra_forbidden" or in_key:
        return source.position(pointer, at_key=True), message
    if kind == "union_tag_invalid":
        return source.position((*pointer, "skill")), message
    if kind == "contact_expression":
        return _in_string(source, pointer, error), message
    return source.position(pointer), message


def _pointer(data: JsonValue, loc: tuple[str | int, ...]) -> tuple[Pointer, list[str]]:
    """The document pointer of a pydantic location, without its union tags (``rotate``)."""
    node, pointer, tags = data, [], []
    for index, part in enumerate(loc):
        found, child = _child(node, part)
        if found:
            node = child
        elif index == len(loc) - 1:  # a missing key, or a missing item of an array
            pointer.append(part)
            break
        else:  # a tag pydantic put in (the skill of a union member)
            tags.append(str(part))
            continue
        pointer.append(part)
    return tuple(pointer), tags


def _message(error: ErrorDetails, pointer: Pointer, tags: list[str]) -> str:
    kind, where = error["type"], format_pointer(pointer)
    parent = format_pointer(pointer[:-1])
    if kind == "extra_forbidden":
        key = str(pointer[-1])
        known = _known_keys(pointer[:-1], tags)
        close = difflib.get_close_matches(key, known, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        if known and not close:
            hint = f"; known: {', '.join(known)}"
        return f"{parent}: unknown key {key!r}{hint}"
    if kind == "missing":
        if isinstance(pointer[-1], int):
            return f"{parent}: too few items"
        return f"{parent}: missing key {str(pointer[-1])!r}"
    if kind == "union_tag_invalid":
        tag = (error.get("ctx") or {}).get("tag")
        close = difflib.get_close_matches(str(tag), SKILLS, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        return f"{where}/skill: unknown skill {tag!r}{hint} (one of {', '.join(SKILLS)})"
    if kind == "union_tag_not_found":
        return f"{where}: a step needs a 'skill': one of {', '.join(SKILLS)}"
    text = error["msg"]
    for prefix in ("Value error, ", "Assertion failed, "):
        text = text.removeprefix(prefix)
    return f"{where}: {text}"


def _in_string(source: SourceMap, pointer: Pointer, error: ErrorDetails) -> Position:
    """The column of the bad character inside a contact expression's string, where the string
    is written without escapes up to there."""
    start = source.position(pointer)
    column = int((error.get("ctx") or {}).get("column", 1))
    text = source.get(pointer)
    if isinstance(text, str) and "\\" not in json.dumps(text[:column], ensure_ascii=False):
        return Position(start.line, start.column + column)  # + 1 for the quote, - 1 0-based
    return start


def _known_keys(pointer: Pointer, tags: list[str]) -> list[str]:
    """The keys the model accepts at ``pointer`` (for a hint), or [] if not found."""
    candidates: list[type] = [TaskFile]
    for part in pointer:
        if isinstance(part, int):
            continue  # lists are unwrapped with their field's annotation below
        following: list[type] = []
        for model in candidates:
            fields = _fields(model)
            if part in fields:
                following += _models_in(fields[part])
        candidates = following
    chosen = [m for m in candidates if not tags or _skill(m) in tags] or candidates
    return list(_fields(chosen[0])) if chosen else []


def _fields(model: type) -> dict[str, Any]:
    fields = getattr(model, "__pydantic_fields__", {})
    return {
        (info.alias or name): info.annotation
        for name, info in fields.items()  # the alias: "$schema", not schema_uri
    }


def _models_in(annotation: object) -> list[type]:
    if isinstance(annotation, type) and hasattr(annotation, "__pydantic_fields__"):
        return [annotation]
    return [m for arg in get_args(annotation) for m in _models_in(arg)]


def _skill(model: type) -> str | None:
    if not (isinstance(model, type) and issubclass(model, BaseModel)):
        return None
    info = model.model_fields.get("skill")
    args = get_args(info.annotation) if info is not None else ()
    return str(args[0]) if args else None


# -- the scanner -------------------------------------------------------------------------------


class _Scanner:
    """Strict JSON to Python values, recording each value's place by pointer."""

    def __init__(self, text: str) -> None:
        self._text = text
        self._i = 0
        self._line_starts = [0] + [m.end() for m in re.finditer("\n", text)]
        self._map = SourceMap(None)

    def document(self) -> SourceMap:
        self._skip()
        self._map.data = self._value((), None, 0)
        self._skip()
        if self._i < len(self._text):
            raise self._error("extra data after the document")
        return self._map

    def _value(self, pointer: Pointer, key: Position | None, depth: int) -> JsonValue:
        if depth > MAX_DEPTH:
            raise self._error(f"nested deeper than {MAX_DEPTH}")
        self._map.places[pointer] = Place(self._here(), key)
        char = self._text[self._i : self._i + 1]
        if char == "{":
            return self._object(pointer, depth)
        if char == "[":
            return self._array(pointer, depth)
        if char == '"':
            return self._string()
        for word, value in _LITERALS.items():
            if self._text.startswith(word, self._i):
                self._i += len(word)
                return value
        for word in _NOT_JSON:
            if self._text.startswith(word, self._i):
                raise self._error(f"{word} is not JSON: a task file takes finite numbers only")
        match = _NUMBER.match(self._text, self._i)
        if match is None:
            found = f"{char!r}" if char else "the end of the file"
            raise self._error(f"expected a value (object, array, string, number, ...), not {found}")
        number: int | float = json.loads(match[0])
        if not math.isfinite(number):
            raise self._error(f"{match[0]} is out of range for a number")
        self._i = match.end()
        return number

    def _object(self, pointer: Pointer, depth: int) -> dict[str, JsonValue]:
        result: dict[str, JsonValue] = {}
        self._i += 1
        self._skip()
        if self._take("}"):
            return result
        while True:
            if self._text[self._i : self._i + 1] != '"':
                raise self._error("expected a key in double quotes")
            key_at = self._here()
            key = self._string()
            if key in result:
                raise self._error(f"duplicate key {key!r}", key_at)
            self._skip()
            if not self._take(":"):
                raise self._error("expected ':' after the key")
            self._skip()
            result[key] = self._value((*pointer, key), key_at, depth + 1)
            self._skip()
            if self._take("}"):
                return result
            if not self._take(","):
                raise self._error("expected ',' or '}' after an object member")
            self._skip()

    def _array(self, pointer: Pointer, depth: int) -> list[JsonValue]:
        result: list[JsonValue] = []
        self._i += 1
        self._skip()
        if self._take("]"):
            return result
        while True:
            result.append(self._value((*pointer, len(result)), None, depth + 1))
            self._skip()
            if self._take("]"):
                return result
            if not self._take(","):
                raise self._error("expected ',' or ']' after an array item")
            self._skip()

    def _string(self) -> str:
        match = _STRING.match(self._text, self._i)
        if match is None:
            raise self._string_error()
        self._i = match.end()
        value: str = json.loads(match[0])
        return value

    def _string_error(self) -> JsonSyntaxError:
        """Why the string at the cursor does not scan, at the character that breaks it."""
        text, j = self._text, self._i + 1
        while j < len(text):
            char = text[j]
            if char == "\\":
                if not _ESCAPE.match(text, j):
                    return self._error("invalid escape in a string", self._position(j))
                j += 6 if text[j + 1] == "u" else 2
            elif char == "\n":
                break
            elif ord(char) < 0x20:
                return self._error(
                    f"control character {char!r} in a string: write it as an escape",
                    self._position(j),
                )
            else:
                j += 1
        return self._error("unterminated string")

    def _skip(self) -> None:
        match = _WHITESPACE.match(self._text, self._i)
        if match is not None:
            self._i = match.end()

    def _take(self, char: str) -> bool:
        if self._text.startswith(char, self._i):
            self._i += 1
            return True
        return False

    def _here(self) -> Position:
        return self._position(self._i)

    def _position(self, index: int) -> Position:
        line = bisect.bisect_right(self._line_starts, index)
        return Position(line, index - self._line_starts[line - 1] + 1)

    def _error(self, message: str, at: Position | None = None) -> JsonSyntaxError:
        return JsonSyntaxError(at or self._here(), message)
