"""Named contacts and contact-set expressions for tasks (paper section 2.3).

A task names obstacle primitives (``E1``, ``F2``, optionally with their body: ``groove.E1``)
and states the contacts it waits for as an expression over the current set of contacts::

    N                      no contact at all
    E/E1                   the DLO body touches edge E1 (of any body)
    E/groove.E1            ... edge E1 of the body named groove
    V/F                    the free end touches some face
    E/E1 & (E/E2 | E/E3)   & binds tighter than |; the paper's ∧ and ∨ are accepted too
"""

from __future__ import annotations

import re
from abc import ABC, abstractmethod
from collections.abc import Collection, Iterable, Iterator
from dataclasses import dataclass

from dlod.contact.states import ContactState, DloPrimitive, ObstaclePrimitive
from dlod.errors import ContactExpressionError

_BODY = r"[A-Za-z_][A-Za-z0-9_-]*"
_LABEL = re.compile(r"[0-9]*")
_BODY_NAME = re.compile(_BODY)
_CONTACT = re.compile(rf"(?P<dlo>[VE])/(?:(?P<body>{_BODY})\.)?(?P<kind>[VEF])(?P<label>[0-9]*)\b")


@dataclass(frozen=True, order=True, slots=True)
class Contact:
    """One contact between the DLO and a (named) obstacle primitive, e.g. ``E/groove.E1``."""

    dlo: DloPrimitive
    obstacle: ObstaclePrimitive
    label: str = ""  # the primitive's number within its kind: "1" for E1; "" if unnamed
    body: str = ""  # the obstacle body it belongs to: "groove"; "" if unnamed

    def __post_init__(self) -> None:
        _check_names(self.label, self.body)

    @classmethod
    def parse(cls, text: str) -> Contact:
        """Parse ``E/groove.E1``.

        :raises ContactExpressionError: if text is not one contact.
        """
        match = _CONTACT.fullmatch(text.strip())
        if match is None:
            raise ContactExpressionError(text, 0, "expected a contact such as E/E1")
        return cls(
            DloPrimitive(match["dlo"]),
            ObstaclePrimitive(match["kind"]),
            match["label"],
            match["body"] or "",
        )

    @property
    def state(self) -> ContactState:
        """The contact state of this contact alone."""
        return ContactState.of(self.dlo, self.obstacle)

    @property
    def primitive_name(self) -> str:
        """``groove.E1``: the obstacle primitive with its body."""
        body = f"{self.body}." if self.body else ""
        return f"{body}{self.obstacle.value}{self.label}"

    def __str__(self) -> str:
        return f"{self.dlo.value}/{self.primitive_name}"


def _check_names(label: str, body: str) -> None:
    if not _LABEL.fullmatch(label):
        raise ValueError(f"a primitive's label is a number, not {label!r}")
    if body and not _BODY_NAME.fullmatch(body):
        raise ValueError(f"{body!r} is not a body name (letters, digits, _ and -)")


def state_of(contacts: Collection[Contact]) -> ContactState | None:
    """The contact state of a contact set: N if empty, None for a double contact."""
    if not contacts:
        return ContactState.N
    return next(iter(contacts)).state if len(contacts) == 1 else None


class ContactExpression(ABC):
    """A condition on the set of current contacts."""

    @abstractmethod
    def matches(self, contacts: Collection[Contact]) -> bool:
        """Whether the current contacts satisfy this expression."""

    @abstractmethod
    def _format(self, parent_precedence: int) -> str: ...

    def __str__(self) -> str:
        return self._format(0)


@dataclass(frozen=True, slots=True)
class NoContact(ContactExpression):
    """``N``: true when there is no contact at all."""

    def matches(self, contacts: Collection[Contact]) -> bool:
        """True for the empty set."""
        return not contacts

    def _format(self, parent_precedence: int) -> str:
        return "N"


@dataclass(frozen=True, slots=True)
class ContactPattern(ContactExpression):
    """``E/E1``: true when some current contact has these primitives (and label and body)."""

    dlo: DloPrimitive
    obstacle: ObstaclePrimitive
    label: str = ""  # "" matches any label
    body: str = ""  # "" matches any body

    def __post_init__(self) -> None:
        _check_names(self.label, self.body)

    def matches(self, contacts: Collection[Contact]) -> bool:
        """True if any contact fits the pattern."""
        return any(self._fits(c) for c in contacts)

    def _fits(self, contact: Contact) -> bool:
        return (
            contact.dlo is self.dlo
            and contact.obstacle is self.obstacle
            and (not self.label or contact.label == self.label)
            and (not self.body or contact.body == self.body)
        )

    def _format(self, parent_precedence: int) -> str:
        return str(Contact(self.dlo, self.obstacle, self.label, self.body))


@dataclass(frozen=True, slots=True)
class AllOf(ContactExpression):
    """``a & b``: all terms hold (a double contact when both are contacts)."""

    terms: tuple[ContactExpression, ...]

    def matches(self, contacts: Collection[Contact]) -> bool:
        """True if every term matches."""
        return all(t.matches(contacts) for t in self.terms)

    def _format(self, parent_precedence: int) -> str:
        text = " & ".join(t._format(_AND) for t in self.terms)
        return f"({text})" if parent_precedence > _AND else text


@dataclass(frozen=True, slots=True)
class AnyOf(ContactExpression):
    """``a | b``: at least one term holds."""

    terms: tuple[ContactExpression, ...]

    def matches(self, contacts: Collection[Contact]) -> bool:
        """True if some term matches."""
        return any(t.matches(contacts) for t in self.terms)

    def _format(self, parent_precedence: int) -> str:
        text = " | ".join(t._format(_OR) for t in self.terms)
        return f"({text})" if parent_precedence > _OR else text


_OR, _AND = 1, 2


def all_of(*terms: ContactExpression) -> ContactExpression:
    """Conjunction, flattened: ``all_of(a, all_of(b, c))`` is ``a & b & c``."""
    return _combine(AllOf, terms)


def any_of(*terms: ContactExpression) -> ContactExpression:
    """Disjunction, flattened like :func:`all_of`."""
    return _combine(AnyOf, terms)


def _combine(
    kind: type[AllOf] | type[AnyOf], terms: Iterable[ContactExpression]
) -> ContactExpression:
    flat: list[ContactExpression] = []
    for term in terms:
        flat.extend(term.terms if isinstance(term, kind) else (term,))
    if not flat:
        raise ValueError("an expression needs at least one term")
    return flat[0] if len(flat) == 1 else kind(tuple(flat))


def parse_contact_expression(text: str) -> ContactExpression:
    """Parse ``E/E1 & (E/E2 | E/E3)``; ``str()`` of the result parses back to an equal value.

    :raises ContactExpressionError: with the column of the first error.
    """
    return _Parser(text).parse()


_TOKEN = re.compile(rf"\s*(?:(?P<op>[()&|∧∨])|(?P<contact>{_CONTACT.pattern})|(?P<none>N\b))")


@dataclass(frozen=True, slots=True)
class _Token:
    kind: str  # "op", "contact", "none" or "end"
    text: str
    column: int


class _Parser:
    """Recursive descent: expr = term ('|' term)*; term = factor ('&' factor)*."""

    def __init__(self, text: str) -> None:
        self._text = text
        self._tokens = list(self._tokenize())
        self._pos = 0

    def parse(self) -> ContactExpression:
        expression = self._expression()
        token = self._peek()
        if token.kind != "end":
            raise self._error(token, f"unexpected {token.text!r}")
        return expression

    def _tokenize(self) -> Iterator[_Token]:
        pos = 0
        while True:
            while pos < len(self._text) and self._text[pos].isspace():
                pos += 1
            if pos == len(self._text):
                yield _Token("end", "end of text", pos)
                return
            match = _TOKEN.match(self._text, pos)
            if match is None or match.lastgroup is None:
                raise ContactExpressionError(
                    self._text, pos, "expected N, a contact such as E/E1, &, | or a parenthesis"
                )
            kind = match.lastgroup
            start = match.start(kind)
            text = match[kind].replace("∧", "&").replace("∨", "|")
            yield _Token(kind, text, start)
            pos = match.end()

    def _peek(self) -> _Token:
        return self._tokens[self._pos]

    def _take(self) -> _Token:
        token = self._tokens[self._pos]
        self._pos += 1
        return token

    def _expression(self) -> ContactExpression:
        terms = [self._term()]
        while self._peek().text == "|":
            self._take()
            terms.append(self._term())
        return any_of(*terms)

    def _term(self) -> ContactExpression:
        factors = [self._factor()]
        while self._peek().text == "&":
            self._take()
            factors.append(self._factor())
        return all_of(*factors)

    def _factor(self) -> ContactExpression:
        token = self._take()
        if token.kind == "none":
            return NoContact()
        if token.kind == "contact":
            c = Contact.parse(token.text)
            return ContactPattern(c.dlo, c.obstacle, c.label, c.body)
        if token.text == "(":
            inner = self._expression()
            closing = self._take()
            if closing.text != ")":
                raise self._error(closing, f"expected ')' to close column {token.column + 1}")
            return inner
        raise self._error(token, f"expected N, a contact or '(' but found {token.text!r}")

    def _error(self, token: _Token, message: str) -> ContactExpressionError:
        return ContactExpressionError(self._text, token.column, message)
