"""The wire as the controller sees it: ``<Rob>`` written, ``<Sen>`` read; pure, no I/O.

``<Rob>`` in CONTROLLER style is what KR C4/C5 send (``Type``, no whitespace, no space before
``/>``, IPOC last, ``Precision`` decimals); SIMULATOR style is what the ROS simulators send
(``TYPE``, ``" />"``, Python's float repr, exponents included). ``<Sen>`` is read with an XML
parser, as the controller does: whitespace and element order are free, unknown elements are
ignored, anything not well formed is refused.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fakes.robot.config import AXES, COMPONENTS, RobStyle

Values = Sequence[float] | NDArray[np.float64]

_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_BOOLS = {"0": False, "1": True, "false": False, "true": True}
_DOCTYPE = re.compile(rb"<!(?:DOCTYPE|ENTITY)", re.IGNORECASE)


@dataclass(frozen=True)
class RobFrame:
    """One cycle's ``<Rob>``: poses in the base frame (mm, deg), axes in deg."""

    ipoc_text: str
    actual_pose: Values  # RIst X Y Z A B C
    commanded_pose: Values  # RSol
    actual_axes_deg: Values  # AIPos A1..A6
    commanded_axes_deg: Values  # ASPos
    delay: int  # Delay D: the late counter


@dataclass(frozen=True)
class SenAnswer:
    """A well-formed ``<Sen>``; whether it is the right one is the controller's call."""

    sen_type: str | None  # the Type attribute; None if absent
    ipoc_text: str  # the IPOC element's text, as sent
    correction: Mapping[str, float]  # "X".."C" -> value, only the attributes present
    stop: bool  # the Stop element said 1
    text: str | None  # EStr


class MalformedAnswerError(ValueError):
    """A datagram that is not a well-formed ``<Sen>``."""


def build_rob(frame: RobFrame, style: RobStyle, precision: int = 4) -> bytes:
    """The ``<Rob>`` datagram of ``frame``."""
    number = _formatter(style, precision)
    close = "/>" if style is RobStyle.CONTROLLER else " />"
    parts = [_root(style)]
    for tag, names, values in (
        ("RIst", COMPONENTS, frame.actual_pose),
        ("RSol", COMPONENTS, frame.commanded_pose),
        ("AIPos", AXES, frame.actual_axes_deg),
        ("ASPos", AXES, frame.commanded_axes_deg),
    ):
        attrs = " ".join(f'{n}="{number(v)}"' for n, v in zip(names, values, strict=True))
        parts.append(f"<{tag} {attrs}{close}")
    parts.append(f'<Delay D="{frame.delay}"{close}<IPOC>{frame.ipoc_text}</IPOC></Rob>')
    return "".join(parts).encode("ascii")


def build_empty_rob(ipoc_text: str, style: RobStyle) -> bytes:
    """The first ``<Rob>`` of RSI <= 2.3: only the IPOC, no positions yet."""
    return f"{_root(style)}<IPOC>{ipoc_text}</IPOC></Rob>".encode("ascii")


def parse_sen(
    data: bytes, correction_tag: str, stop_tag: str | None, text_tag: str, max_bytes: int
) -> SenAnswer:
    """Read an answer; the element names are those of the controller's RECEIVE config.

    :raises MalformedAnswerError: if ``data`` is too long, not well-formed XML, not a ``<Sen>``
        with an ``<IPOC>``, or carries a value that is not a finite number or a bool.
    """
    root = _xml(data, max_bytes)
    if root.tag != "Sen":
        raise MalformedAnswerError(f"root element is <{root.tag}>, not <Sen>")
    ipoc = root.find("IPOC")
    if ipoc is None or ipoc.text is None:
        raise MalformedAnswerError("no <IPOC>")
    element = root.find(correction_tag)
    correction = {} if element is None else _numbers(element)
    return SenAnswer(
        sen_type=root.get("Type"),
        ipoc_text=ipoc.text,
        correction=correction,
        stop=_stop(root, stop_tag),
        text=root.findtext(text_tag),
    )


def _root(style: RobStyle) -> str:
    return '<Rob Type="KUKA">' if style is RobStyle.CONTROLLER else '<Rob TYPE="KUKA">'


def _formatter(style: RobStyle, precision: int) -> Callable[[float], str]:
    if style is RobStyle.CONTROLLER:
        return lambda value: f"{value:.{precision}f}"
    return lambda value: repr(float(value))


def _xml(data: bytes, max_bytes: int) -> ET.Element:
    if len(data) > max_bytes:
        raise MalformedAnswerError(f"{len(data)} bytes, more than {max_bytes}")
    if _DOCTYPE.search(data):
        raise MalformedAnswerError("document type or entity declarations are refused")
    try:
        # a declaration-free document of at most max_bytes: no entity expansion to fear
        return ET.fromstring(data)  # noqa: S314
    except ET.ParseError as error:
        raise MalformedAnswerError(f"not well-formed XML: {error}") from None


def _numbers(element: ET.Element) -> dict[str, float]:
    values = {}
    for name in COMPONENTS:
        text = element.get(name)
        if text is None:
            continue
        if not _NUMBER.fullmatch(text):
            raise MalformedAnswerError(f"<{element.tag} {name}={text!r}> is not a number")
        values[name] = float(text)
        if math.isinf(values[name]):
            raise MalformedAnswerError(f"<{element.tag} {name}={text!r}> is out of range")
    return values


def _stop(root: ET.Element, stop_tag: str | None) -> bool:
    if stop_tag is None:
        return False
    text = root.findtext(stop_tag)
    if text is None:
        return False
    value = _BOOLS.get(text.strip().lower())
    if value is None:
        raise MalformedAnswerError(f"<{stop_tag}>{text}</{stop_tag}> is not a bool")
    return value
