"""Characteristic feature changes per transition: the paper's Table 2 as data.

A cell such as ``(0,±1,c,d)`` is a :class:`SignPattern` over an L-signature ``(a, b, c, d)``
(Table 1: a = sign of the jump, b / c = sign of the slope before / after, d = sign of the
slope change). An element is ``0``, ``1`` or ``-1`` (exact), ``±1`` (non-zero, either sign) or a
letter (any of -1, 0, 1). The same letter twice in one cell must take the same value:
``(0,b,b,0)`` says the slope keeps its sign and does not change. Letters are local to a cell.

Tables derived from the plant (:mod:`dlod.contact.ft_table`) add two things Table 2 does not
need: a column of oscillation events, whose cells are P-signatures ``(s,w,q)`` of three signs
(:class:`~dlod.detect.OscillationEvent`), and the cell ``—``: no event of that feature was seen at
that transition, so one now contradicts the row. A column's kind (``L`` or ``P``) is the length
of its patterns.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

from dlod.contact.graph import PAPER_GRAPH, TransitionGraph, format_path, parse_path
from dlod.contact.states import ContactState

Signature = tuple[int, ...]
SIGNS = (-1, 0, 1)
L_SIGNATURE_LENGTH = 4
P_SIGNATURE_LENGTH = 3
EventKind = Literal["L", "P"]
KIND_OF_LENGTH: Mapping[int, EventKind] = {L_SIGNATURE_LENGTH: "L", P_SIGNATURE_LENGTH: "P"}

_NONZERO = "±1"
_ABSENT = ("—", "-")  # no event: the pattern that matches nothing
_FIXED = {"0": 0, "1": 1, "+1": 1, "-1": -1}
_LETTER = re.compile(r"[a-z]")


@dataclass(frozen=True, slots=True)
class SignPattern:
    """A pattern over sign tuples, parsed from the paper's notation ``(0,b,b,0)``."""

    elements: tuple[str, ...]  # each "0", "1", "-1", "±1" or a letter; () is "—"

    @classmethod
    def parse(cls, text: str) -> SignPattern:
        """Parse ``(0,±1,c,d)``, or ``—`` (also ``-``): no event, a pattern nothing matches.

        :raises ValueError: on anything else.
        """
        body = text.strip()
        if body in _ABSENT:
            return cls(())
        if not (body.startswith("(") and body.endswith(")")):
            raise ValueError(f"a sign pattern is written in parentheses: {text!r}")
        elements = tuple(e.strip().replace("+-", "±") for e in body[1:-1].split(","))
        for element in elements:
            if element not in _FIXED and element != _NONZERO and not _LETTER.fullmatch(element):
                raise ValueError(f"{element!r} in {text!r} is not 0, 1, -1, ±1 or a letter")
        return cls(tuple("1" if e == "+1" else e for e in elements))

    @property
    def absent(self) -> bool:
        """The ``—`` cell: no signature fits."""
        return not self.elements

    def matches(self, signature: Sequence[int]) -> bool:
        """Whether the signature fits; letters bind to the first value they meet; never for
        ``—``."""
        if self.absent or len(signature) != len(self.elements):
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
        """Every signature the pattern matches (none for ``—``)."""
        for candidate in itertools.product(SIGNS, repeat=len(self.elements)):
            if self.matches(candidate):
                yield candidate

    def __str__(self) -> str:
        return f"({','.join(self.elements)})" if self.elements else _ABSENT[0]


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
    """Rows of characteristic changes for a fixed list of features.

    Each feature's kind, ``L`` or ``P``, is given by ``kinds`` or else by the length of its
    patterns (4 or 3); a column of ``—`` only is ``L`` unless declared.

    :raises ValueError: a row lacks a feature or has another, a column mixes lengths, or its
        patterns do not have its declared kind's length.
    """

    def __init__(
        self,
        features: Sequence[str],
        rows: Sequence[SignatureRow],
        kinds: Mapping[str, EventKind] | None = None,
    ) -> None:
        self.features = tuple(features)
        self.rows = tuple(rows)
        for row in self.rows:
            if set(row.patterns) != set(self.features):
                raise ValueError(f"row {row} does not give exactly the features {self.features}")
        declared = dict(kinds or {})
        if set(declared) - set(self.features):
            raise ValueError(
                f"kinds for unknown features {sorted(set(declared) - set(self.features))}"
            )
        self.kinds: Mapping[str, EventKind] = {
            f: self._kind_of(f, declared.get(f)) for f in self.features
        }

    def _kind_of(self, feature: str, declared: EventKind | None) -> EventKind:
        lengths = {len(r.patterns[feature].elements) for r in self.rows} - {0}
        if len(lengths) > 1 or not lengths <= set(KIND_OF_LENGTH):
            raise ValueError(f"column {feature}: patterns of lengths {sorted(lengths)}, not 4 or 3")
        found = KIND_OF_LENGTH[lengths.pop()] if lengths else None
        if declared is not None and found not in (None, declared):
            raise ValueError(f"column {feature} is declared {declared} but holds {found} patterns")
        return declared or found or "L"

    def signature_length(self, feature: str) -> int:
        """4 for a column of L-signatures, 3 for P.

        :raises KeyError: the table has no such feature.
        """
        return L_SIGNATURE_LENGTH if self.kinds[feature] == "L" else P_SIGNATURE_LENGTH

    @classmethod
    def parse(
        cls, features: Sequence[str], text: str, kinds: Mapping[str, EventKind] | None = None
    ) -> SignatureTable:
        """Parse lines ``N→V/F | (0,0,c,d) | ...``, one pattern per feature in order; ``#``
        starts a comment, blank lines are skipped."""
        rows = []
        for raw in text.strip().splitlines():
            line = raw.partition("#")[0].strip()
            if not line:
                continue
            path_text, *cells = (c.strip() for c in line.split("|"))
            if len(cells) != len(features):
                raise ValueError(f"{line!r}: expected {len(features)} patterns")
            patterns = {f: SignPattern.parse(c) for f, c in zip(features, cells, strict=True)}
            rows.append(SignatureRow(parse_path(path_text), patterns))
        return cls(features, rows, kinds)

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
            a tuple of four signs (three for a P column).
        """
        if not isinstance(current, ContactState):
            raise TypeError(f"current must be a ContactState, not {current!r}")
        self.check_observed(observed)
        return tuple(r for r in self.rows if r.source is current and r.matches(observed))

    def check_observed(self, observed: Mapping[str, Sequence[int]]) -> None:
        """Raise ValueError for a feature this table does not have or a malformed signature."""
        unknown = set(observed) - set(self.features)
        if unknown:
            raise ValueError(f"unknown features {sorted(unknown)}; known: {self.features}")
        for feature, signature in observed.items():
            kind, length = self.kinds[feature], self.signature_length(feature)
            if len(signature) != length or not set(signature) <= set(SIGNS):
                article = "an" if kind == "L" else "a"
                raise ValueError(f"{feature}: {signature!r} is not {article} {kind}-signature")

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
