"""RSI Ethernet XML, pure: ``<Rob>`` bytes in, :class:`RobState` out; ``<Sen>`` bytes built.

The parser is a hand-written tokenizer, not an XML library, for three reasons:

- **Hostile input.** It knows no DTD: ``<!DOCTYPE``, ``<!ENTITY``, comments, CDATA and
  processing instructions other than a leading ``<?xml ...?>`` are refused, and only the five
  predefined entities and character references pass (unexpanded: no value we read contains
  one). Nothing can expand, so there is no entity bomb. ``defusedxml`` is not a dependency, and
  the stdlib parsers' protection against entity expansion depends on the linked expat.
- **One error type.** Every refusal is a :class:`~dlod.errors.ProtocolError`; a fuzz test
  proves that no other exception escapes.
- **Cost.** It runs inside the endpoint's packet handler, once per 4 ms cycle.

It is tolerant where controllers and simulators differ: ``Type`` or ``TYPE``, whitespace
between tags and attributes, ``/>`` or ``" />"``, elements in any order, unknown elements
(nested or not) skipped, numbers in fixed point or with an exponent, and the RSI <= 2.3 first
frame that holds only ``<IPOC>``.

Poses are RSI's: X, Y, Z in mm and A, B, C in degrees, base frame; axes A1..A6 in degrees (mm
for linear axes).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

from dlod.errors import ProtocolError, SafetyLimitError

DEVICE = "robot"
"""The ``device`` of every error raised here."""

MAX_ROB_BYTES = 8192
"""Longer datagrams are refused unread; a real ``<Rob>`` is about 400 bytes (1 KiB with the
example config's extra signals), and every known implementation reads into 1024 bytes."""

MAX_SEN_BYTES = 1023
"""The controller reads answers into a 1024-byte buffer; ours are about 170 bytes."""

MAX_DEPTH = 8
"""Unknown elements may nest this deep under ``<Rob>``; deeper is refused as hostile."""

MAX_VALUE = 1e9
"""Values of larger magnitude are refused: no pose, axis or correction comes near in mm or deg."""

MAX_TEXT_CHARS = 80
"""Longest ``EStr`` (one line of the pendant's message window)."""

CARTESIAN = ("X", "Y", "Z", "A", "B", "C")
"""Attribute names of RIst, RSol and RKorr, in wire order."""

AXES = ("A1", "A2", "A3", "A4", "A5", "A6")
"""Attribute names of AIPos, ASPos and AKorr/AK; RSI always sends six."""

EXTERNAL = ("E1", "E2", "E3", "E4", "E5", "E6")
"""Attribute names of EK."""

Values6 = tuple[float, float, float, float, float, float]

_NAME = r"[A-Za-z_][\w.\-]*"
_TAG = re.compile(rf"<(/?)({_NAME})((?:\s[^<>]*)?/?)>")
_ATTR = re.compile(rf"\s+({_NAME})\s*=\s*(?:\"([^\"<&]*)\"|'([^'<&]*)')")
_ATTRS = re.compile(rf"(?:\s+{_NAME}\s*=\s*(?:\"[^\"<&]*\"|'[^'<&]*'))*\s*")
_DECLARATION = re.compile(r"\s*<\?xml(?:\s[^<>?]*)?\?>")
_REFERENCE = re.compile(r"&(?:lt|gt|amp|quot|apos|#[0-9]{1,7}|#x[0-9A-Fa-f]{1,6});")
_NUMBER = re.compile(r"\s*[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]{1,3})?\s*")
_INTEGER = re.compile(r"\s*[0-9]{1,20}\s*")
_DIGITS = re.compile(r"[0-9]{1,20}")
_XML_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_SEN_TYPE = re.compile(r"[A-Za-z0-9_\-]{1,32}")
_ESCAPES = str.maketrans({"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;"})

_POSE_ELEMENTS = {"RIst": CARTESIAN, "RSol": CARTESIAN, "AIPos": AXES, "ASPos": AXES}


def _canonical(names: Sequence[str]) -> str:
    """A pose element with its six attributes in wire order (the controllers' and simulators')."""
    value = r'"([+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]{1,3})?)"'
    return "".join(rf"\s+{n}={value}" for n in names) + r"\s*/>"


_FAST_POSE = re.compile(rf"<(?:(RIst|RSol){_canonical(CARTESIAN)}|(AIPos|ASPos){_canonical(AXES)})")
"""The usual shape of a pose element, read in one match; anything else takes the general path."""


@dataclass(frozen=True, slots=True)
class RobState:
    """One ``<Rob>`` datagram: the controller's state in one interpolation cycle.

    ``None`` marks an element the datagram did not carry (the RSI 2 first frame carries only
    the IPOC; the ROS 2 simulator sends no RSol or ASPos).
    """

    ipoc: str  # <IPOC> text without surrounding whitespace, echoed verbatim (leading zeros kept)
    rist_mm_deg: Values6 | None = None  # actual TCP pose X Y Z A B C, base frame
    rsol_mm_deg: Values6 | None = None  # commanded TCP pose X Y Z A B C, base frame
    aipos_deg: Values6 | None = None  # actual axis positions A1..A6
    aspos_deg: Values6 | None = None  # commanded axis positions A1..A6
    delay: int | None = None  # <Delay D>: late answers the controller has counted

    @property
    def ipoc_number(self) -> int:
        """The IPOC as an unsigned integer (for ordering; echo :attr:`ipoc`)."""
        return int(self.ipoc)

    @property
    def has_positions(self) -> bool:
        """Whether any pose or axis element came (False for the RSI 2 first frame)."""
        poses = (self.rist_mm_deg, self.rsol_mm_deg, self.aipos_deg, self.aspos_deg)
        return any(p is not None for p in poses)


def parse_rob(data: bytes) -> RobState:
    """Parse one ``<Rob>`` datagram.

    :raises ~dlod.errors.ProtocolError: if ``data`` is longer than :data:`MAX_ROB_BYTES`, not
        UTF-8, not a well-formed ``<Rob>`` in the subset described above, has no ``<IPOC>`` or
        a repeated known element, or carries a value that is not a finite number (an unsigned
        integer for Delay and IPOC) of magnitude up to :data:`MAX_VALUE`.
    """
    if len(data) > MAX_ROB_BYTES:
        raise ProtocolError(DEVICE, f"<Rob> of {len(data)} bytes, more than {MAX_ROB_BYTES}", data)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise ProtocolError(DEVICE, "<Rob> is not UTF-8 text", data) from None
    try:
        return _Reader(text).rob()
    except _Refused as refused:
        raise ProtocolError(DEVICE, f"malformed <Rob>: {refused}", data) from None


@dataclass(frozen=True)
class SenFormat:
    """How ``<Sen>`` is written: the names the controller's RECEIVE config gives.

    ``correction_names`` are the attributes of ``correction_tag`` (``X``..``C`` for RKorr,
    ``A1``..``A6`` for AKorr/AK). ``external_tag`` (EK E1..E6), ``stop_tag`` and ``text_tag``
    are left out when None. ``decimals``: fixed point, 1..6.

    :raises ValueError: for a name that is not a plain XML name or a text that does not fit.
    """

    sen_type: str = "ImFree"
    correction_tag: str = "RKorr"
    correction_names: tuple[str, ...] = CARTESIAN
    external_tag: str | None = None
    stop_tag: str | None = "Stop"
    text_tag: str | None = "EStr"
    text: str = "dlod"
    decimals: int = 6

    def __post_init__(self) -> None:
        if not _SEN_TYPE.fullmatch(self.sen_type):
            raise ValueError(f"Sen Type {self.sen_type!r} is not 1-32 letters, digits, _ or -")
        tags = (self.correction_tag, self.external_tag, self.stop_tag, self.text_tag)
        for name in (*tags, *self.correction_names):
            if name is not None and not _XML_NAME.fullmatch(name):
                raise ValueError(f"{name!r} is not a plain XML name")
        if not (self.text.isascii() and self.text.isprintable()):
            raise ValueError(f"EStr {self.text!r} must be printable ASCII")
        if len(self.text) > MAX_TEXT_CHARS:
            raise ValueError(f"EStr is longer than {MAX_TEXT_CHARS} characters")
        if not 1 <= self.decimals <= 6:
            raise ValueError(f"decimals must be 1..6, not {self.decimals}")

    def build(
        self,
        ipoc: str,
        correction: Sequence[float],
        external: Sequence[float] | None = None,
        stop: bool = False,
    ) -> bytes:
        """The ``<Sen>`` answering the datagram whose IPOC text is ``ipoc``.

        :raises ~dlod.errors.SafetyLimitError: for a value that is NaN, infinite or larger than
            :data:`MAX_VALUE` in magnitude (nothing is built).
        :raises ValueError: for an IPOC that is not digits or a vector of the wrong length.
        """
        if not _DIGITS.fullmatch(ipoc):
            raise ValueError(f"IPOC {ipoc!r} is not an unsigned integer")
        parts = [f'<Sen Type="{self.sen_type}">']
        if self.text_tag is not None:
            parts.append(f"<{self.text_tag}>{self.text.translate(_ESCAPES)}</{self.text_tag}>")
        parts.append(_vector_xml(self.correction_tag, self.correction_names, correction, self))
        if self.external_tag is not None and external is not None:
            parts.append(_vector_xml(self.external_tag, EXTERNAL, external, self))
        if self.stop_tag is not None:
            parts.append(f"<{self.stop_tag}>{int(stop)}</{self.stop_tag}>")
        parts.append(f"<IPOC>{ipoc}</IPOC></Sen>")
        return "".join(parts).encode("ascii")


def fixed_point(value: float, decimals: int, name: str = "value") -> str:
    """``value`` with ``decimals`` decimals, no exponent, no negative zero.

    :raises ~dlod.errors.SafetyLimitError: if it is not finite or exceeds :data:`MAX_VALUE`.
    """
    if not abs(value) <= MAX_VALUE:  # also false for NaN
        raise SafetyLimitError(DEVICE, f"finite {name}", value)
    return f"{round(value, decimals) + 0.0:.{decimals}f}"


def _vector_xml(tag: str, names: Sequence[str], values: Sequence[float], fmt: SenFormat) -> str:
    """``<tag N1="v1" .../>`` in fixed point."""
    if len(values) != len(names):
        raise ValueError(f"<{tag}> needs {len(names)} values, got {len(values)}")
    decimals = fmt.decimals
    pairs = zip(names, values, strict=True)
    attrs = " ".join(f'{n}="{fixed_point(v, decimals, f"{tag}.{n}")}"' for n, v in pairs)
    return f"<{tag} {attrs}/>"


class _Refused(Exception):  # noqa: N818 (internal signal, re-raised as ProtocolError)
    """A reason to refuse the document; parse_rob turns it into a ProtocolError."""


class _Reader:
    """One pass over a ``<Rob>`` document."""

    def __init__(self, text: str) -> None:
        self._text = text
        self._pos = 0
        self._values: dict[str, Values6] = {}
        self._delay: int | None = None
        self._ipoc: str | None = None

    def rob(self) -> RobState:
        """The document's state, or _Refused."""
        declaration = _DECLARATION.match(self._text)
        self._pos = declaration.end() if declaration else 0
        self._skip_text(top=True)
        closing, name, attrs, empty = self._tag()
        if closing or name != "Rob":
            raise _Refused(f"the root element is <{'/' if closing else ''}{name}>, not <Rob>")
        _attributes(attrs)
        if not empty:
            self._children()
        self._skip_text(top=True)
        if self._pos != len(self._text):
            raise _Refused(f"content after </Rob> at offset {self._pos}")
        if self._ipoc is None:
            raise _Refused("no <IPOC>")
        v = self._values
        return RobState(
            self._ipoc, v.get("RIst"), v.get("RSol"), v.get("AIPos"), v.get("ASPos"), self._delay
        )

    def _children(self) -> None:
        """Read the root's children up to ``</Rob>``."""
        while True:
            self._skip_text()
            if self._fast_pose():
                continue
            closing, name, attrs, empty = self._tag()
            if closing:
                if name != "Rob":
                    raise _Refused(f"</{name}> closes <Rob>")
                return
            self._element(name, attrs, empty)

    def _fast_pose(self) -> bool:
        """Read a pose element in its usual shape at the position, if there is one."""
        match = _FAST_POSE.match(self._text, self._pos)
        if match is None:
            return False
        name, offset = (match[1], 2) if match[1] else (match[8], 9)
        if name in self._values:
            raise _Refused(f"<{name}> appears twice")
        x0, x1, x2, x3, x4, x5 = (float(v) for v in match.groups()[offset - 1 : offset + 5])
        values = (x0, x1, x2, x3, x4, x5)
        if not all(abs(v) <= MAX_VALUE for v in values):
            raise _Refused(f"<{name}> holds a value out of range")
        self._values[name] = values
        self._pos = match.end()
        return True

    def _element(self, name: str, attrs: str, empty: bool) -> None:
        """One child of ``<Rob>``: a known element is read, an unknown one skipped."""
        if name in self._values or (name == "Delay" and self._delay is not None):
            raise _Refused(f"<{name}> appears twice")
        if name in _POSE_ELEMENTS:
            self._values[name] = _vector(name, _attributes(attrs), _POSE_ELEMENTS[name])
        elif name == "Delay":
            self._delay = _integer("Delay D", _attributes(attrs).get("D"))
        elif name == "IPOC":
            if self._ipoc is not None:
                raise _Refused("<IPOC> appears twice")
            _attributes(attrs)
            text = self._leaf_text(name, empty)
            _integer("IPOC", text)
            self._ipoc = text.strip()
            return
        else:
            _attributes(attrs)
        if not empty:
            self._skip_element(name, depth=2)

    def _leaf_text(self, name: str, empty: bool) -> str:
        """The text of a leaf element, up to its end tag."""
        if empty:
            return ""
        start = self._pos
        self._skip_text()
        text = self._text[start : self._pos]
        closing, end_name, _, _ = self._tag()
        if not closing or end_name != name:
            raise _Refused(f"<{name}> holds an element or is not closed")
        return text

    def _skip_element(self, name: str, depth: int) -> None:
        """Skip an element's content up to its end tag, checking that tags match."""
        if depth > MAX_DEPTH:
            raise _Refused(f"elements nested deeper than {MAX_DEPTH}")
        while True:
            self._skip_text()
            closing, inner, attrs, empty = self._tag()
            if closing:
                if inner != name:
                    raise _Refused(f"</{inner}> closes <{name}>")
                return
            _attributes(attrs)
            if not empty:
                self._skip_element(inner, depth + 1)

    def _tag(self) -> tuple[bool, str, str, bool]:
        """(closing, name, attribute text, empty) of the tag at the position."""
        match = _TAG.match(self._text, self._pos)
        if match is None:
            excerpt = self._text[self._pos : self._pos + 12]
            raise _Refused(f"no tag at offset {self._pos}: {excerpt!r}")
        closing, name, attrs = match[1] == "/", match[2], match[3]
        empty = attrs.endswith("/")
        if empty:
            attrs = attrs[:-1]
        if closing and (empty or attrs.strip()):
            raise _Refused(f"end tag </{name}> with attributes")
        self._pos = match.end()
        return closing, name, attrs, empty

    def _skip_text(self, top: bool = False) -> None:
        """Skip character data; outside the root only whitespace is allowed."""
        end = self._text.find("<", self._pos)
        end = len(self._text) if end < 0 else end
        text = self._text[self._pos : end]
        if top and text.strip():
            raise _Refused("text outside <Rob>")
        if "&" in text:
            _check_references(text)
        self._pos = end


def _attributes(text: str) -> dict[str, str]:
    """The attributes of a tag, each ``name="value"`` (no ``&`` or ``<`` in values)."""
    if not _ATTRS.fullmatch(text):
        raise _Refused(f"malformed attributes {text.strip()[:40]!r}")
    pairs = _ATTR.findall(text)
    found = {name: double or single for name, double, single in pairs}
    if len(found) != len(pairs):
        raise _Refused(f"an attribute appears twice in {text.strip()[:40]!r}")
    return found


def _vector(element: str, attrs: dict[str, str], names: Sequence[str]) -> Values6:
    """Six numbers from the attributes ``names`` of ``element``."""
    x0, x1, x2, x3, x4, x5 = [_number(element, n, attrs.get(n)) for n in names]
    return (x0, x1, x2, x3, x4, x5)


def _number(element: str, name: str, text: str | None) -> float:
    """A finite number of magnitude up to MAX_VALUE."""
    if text is None:
        raise _Refused(f"{element} {name} is missing")
    if not _NUMBER.fullmatch(text):
        raise _Refused(f"{element} {name}={text[:24]!r} is not a number")
    value = float(text)
    if not abs(value) <= MAX_VALUE:
        raise _Refused(f"{element} {name}={text[:24]!r} is out of range")
    return value


def _integer(what: str, text: str | None) -> int:
    """An unsigned integer of up to 20 digits."""
    if not text:
        raise _Refused(f"{what} is missing")
    if not _INTEGER.fullmatch(text):
        raise _Refused(f"{what}={text[:24]!r} is not an unsigned integer")
    return int(text)


def _check_references(text: str) -> None:
    """Only predefined entities and character references may appear (never expanded)."""
    start = text.find("&")
    while start >= 0:
        if not _REFERENCE.match(text, start):
            raise _Refused(f"undefined entity or bare '&' in {text[:24]!r}")
        start = text.find("&", start + 1)
