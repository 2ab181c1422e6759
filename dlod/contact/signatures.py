"""Characteristic feature changes per transition: the paper's Table 2 as data.

A cell such as ``(0,±1,c,d)`` is a :class:`SignPattern` over an L-signature ``(a, b, c, d)``
(Table 1: a = sign of the jump, b / c = sign of the slope before / after, d = sign of the
slope change). An element is ``0``, ``1`` or ``-1`` (exact), ``±1`` (non-zero, either sign) or a
letter (any of -1, 0, 1). The same letter twice in one cell must take the same value:
``(0,b,b,0)`` says the slope keeps its sign and does not change. Letters are local to a cell.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass

from dlod.contact.graph import PAPER_GRAPH, TransitionGraph, format_path, parse_path
from dlod.contact.states import ContactState

Signature = tuple[int, ...]
SIGNS = (-1, 0, 1)
L_SIGNATURE_LENGTH = 4

_NONZERO = "±1"
_FIXED = {"0": 0, "1": 1, "+1": 1, "-1": -1}
_LETTER = re.compile(r"[a-z]")


@dataclass(frozen=True, slots=True)
class SignPattern:
    """A pattern over sign tuples, parsed from the paper's notation ``(0,b,b,0)``."""

    elements: tuple[str, ...]  # each "0", "1", "-1", "±1" or a letter

    @classmethod
    def parse(cls, text: str) -> SignPattern:
        """Parse ``(0,±1,c,d)``.

        :raises ValueError: on anything else.
        """
        body = text.strip()
        if not (body.startswith("(") and body.endswith(")")):
            raise ValueError(f"a sign pattern is written in parentheses: {text!r}")
        elements = tuple(e.strip().replace("+-", "±") for e in body[1:-1].split(","))
        for element in elements:
            if element not in _FIXED and element != _NONZERO and not _LETTER.fullmatch(element):
                raise ValueError(f"{element!r} in {text!r} is not 0, 1, -1, ±1 or a letter")
        return cls(tuple("1" if e == "+1" else e for e in elements))

    def matches(self, signature: Sequence[int]) -> bool:
        """Whether the signature fits; letters bind to the first value they meet."""
        if len(signature) != len(self.elements):
            return False
        bound: dict[str, int] = {}
        for element, value in zip(self.elements, signature, strict=True):
            if value not in SIGNS:
                return False
            if element == _NONZERO:
                ok = value != 0
            elif element in _FIXED:
                ok = value == _FIXED[element]
            else:
                ok = bound.setdefault(element, value) == value
            if not ok:
                return False
        return True

    def signatures(self) -> Iterator[Signature]:
        """Every signature the pattern matches."""
        for candidate in itertools.product(SIGNS, repeat=len(self.elements)):
            if self.matches(candidate):
                yield candidate

    def __str__(self) -> str:
        return f"({','.join(self.elements)})"


@dataclass(frozen=True, slots=True)
class SignatureRow:
    """One row: a transition (possibly through an unstable state) and a pattern per feature."""

    path: tuple[ContactState, ...]
    patterns: Mapping[str, SignPattern]

    @property
    def source(self) -> ContactState:
        """State before the transition."""
        return self.path[0]

    @property
    def target(self) -> ContactState:
        """Stable state after the transition."""
        return self.path[-1]

    def matches(self, observed: Mapping[str, Sequence[int]]) -> bool:
        """Whether every observed feature signature fits this row."""
        return all(self.patterns[f].matches(sig) for f, sig in observed.items())

    def __str__(self) -> str:
        return format_path(self.path)


class SignatureTable:
    """Rows of characteristic changes for a fixed list of features."""

    def __init__(self, features: Sequence[str], rows: Sequence[SignatureRow]) -> None:
        self.features = tuple(features)
        self.rows = tuple(rows)
        for row in self.rows:
            if set(row.patterns) != set(self.features):
                raise ValueError(f"row {row} does not give exactly the features {self.features}")

    @classmethod
    def parse(cls, features: Sequence[str], text: str) -> SignatureTable:
        """Parse lines ``N→V/F | (0,0,c,d) | ...``, one pattern per feature in order."""
        rows = []
        for line in text.strip().splitlines():
            path_text, *cells = (c.strip() for c in line.split("|"))
            if len(cells) != len(features):
                raise ValueError(f"{line!r}: expected {len(features)} patterns")
            patterns = {f: SignPattern.parse(c) for f, c in zip(features, cells, strict=True)}
            rows.append(SignatureRow(parse_path(path_text), patterns))
        return cls(features, rows)

    def row(self, path: Sequence[ContactState]) -> SignatureRow:
        """The row of exactly this path.

        :raises KeyError: if the table has no such row.
        """
        for row in self.rows:
            if row.path == tuple(path):
                return row
        raise KeyError(format_path(path))

    def consistent(
        self, current: ContactState, observed: Mapping[str, Sequence[int]]
    ) -> tuple[SignatureRow, ...]:
        """Rows that start in ``current`` and fit every observed feature signature.

        Features that were not observed are unconstrained.

        :raises ValueError: for a feature this table does not have, or a signature that is not
            a tuple of four signs.
        """
        if not isinstance(current, ContactState):
            raise TypeError(f"current must be a ContactState, not {current!r}")
        unknown = set(observed) - set(self.features)
        if unknown:
            raise ValueError(f"unknown features {sorted(unknown)}; known: {self.features}")
        for feature, signature in observed.items():
            if len(signature) != L_SIGNATURE_LENGTH or not set(signature) <= set(SIGNS):
                raise ValueError(f"{feature}: {signature!r} is not an L-signature (a, b, c, d)")
        return tuple(r for r in self.rows if r.source is current and r.matches(observed))

    def check_paths(self, graph: TransitionGraph = PAPER_GRAPH) -> None:
        """Raise ValueError unless every row is a path of the graph."""
        for row in self.rows:
            if not graph.is_valid_path(row.path):
                raise ValueError(f"row {row} is not a path of the transition graph")


VISION_FEATURES = ("u", "p", "g", "n")
"""Table 2's features: curvature u, free-end position p, end tangent angle g, end-to-end angle n."""

# Transcribed from the paper's Table 2 (stationary camera); the row printed "E/F→E/→VN" is
# E/F→E/V→N.
TABLE_2 = SignatureTable.parse(
    VISION_FEATURES,
    """
N→V/F       | (0,0,c,d)    | (0,±1,0,±1)  | (0,0,c,d)    | (0,0,c,d)
N→E/E       | (0,0,c,d)    | (0,±1,±1,±1) | (0,0,c,±1)   | (0,0,c,±1)
N→E/F       | (0,0,c,d)    | (0,±1,±1,±1) | (0,0,±1,±1)  | (0,0,1,±1)
V/F→N       | (0,±1,0,±1)  | (0,0,c,d)    | (0,±1,0,±1)  | (0,±1,0,±1)
V/F→E/F     | (0,±1,0,±1)  | (0,0,c,d)    | (0,±1,0,±1)  | (0,±1,0,±1)
V/F→V/E→N   | (±1,b,0,±1)  | (±1,b,c,d)   | (±1,b,0,±1)  | (±1,b,0,±1)
V/F→V/E→V/F | (0,±1,±1,±1) | (0,±1,±1,±1) | (0,±1,±1,±1) | (0,±1,±1,±1)
V/F→V/E→E/E | (0,±1,±1,±1) | (0,±1,±1,±1) | (0,±1,±1,±1) | (0,±1,±1,±1)
E/E→N       | (0,±1,0,±1)  | (0,±1,±1,±1) | (0,±1,0,±1)  | (0,±1,0,±1)
E/E→E/F     | (0,±1,0,±1)  | (0,±1,0,±1)  | (0,±1,0,±1)  | (0,±1,0,±1)
E/E→V/E→N   | (±1,b,0,±1)  | (±1,b,c,±1)  | (±1,b,0,±1)  | (±1,b,0,±1)
E/E→V/E→V/F | (0,±1,±1,±1) | (0,±1,±1,±1) | (0,±1,±1,±1) | (0,±1,±1,±1)
E/E→E/V→N   | (±1,b,0,±1)  | (±1,b,c,±1)  | (±1,b,0,±1)  | (±1,b,0,±1)
E/E→E/V→E/E | (0,b,c,±1)   | (0,b,c,±1)   | (0,b,c,±1)   | (0,b,c,±1)
E/E→E/V→E/F | (0,b,c,±1)   | (0,b,c,±1)   | (0,b,c,±1)   | (0,b,c,±1)
E/F→N       | (0,±1,0,±1)  | (0,±1,±1,±1) | (0,±1,0,±1)  | (0,±1,0,±1)
E/F→V/F     | (0,b,b,0)    | (0,±1,0,±1)  | (0,b,b,0)    | (0,b,b,0)
E/F→E/E     | (0,0,±1,±1)  | (0,0,±1,±1)  | (0,0,±1,±1)  | (0,0,±1,±1)
E/F→E/V→N   | (±1,b,0,±1)  | (±1,b,c,±1)  | (±1,b,0,±1)  | (±1,b,0,±1)
E/F→E/V→E/E | (0,b,c,d)    | (0,b,c,d)    | (0,b,c,d)    | (0,b,c,d)
E/F→E/V→E/F | (0,b,c,d)    | (0,b,c,d)    | (0,b,c,d)    | (0,b,c,d)
""",
)
