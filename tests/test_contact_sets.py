"""Named contacts and contact-set expressions: parse, format, evaluate."""

from __future__ import annotations

import re

import pytest
from hypothesis import given
from hypothesis import strategies as st

from dlod.contact import (
    Contact,
    ContactPattern,
    ContactState,
    DloPrimitive,
    NoContact,
    ObstaclePrimitive,
    all_of,
    any_of,
    parse_contact_expression,
    state_of,
)
from dlod.errors import ContactExpressionError

E, V, F = ObstaclePrimitive.E, ObstaclePrimitive.V, ObstaclePrimitive.F
BODY, END = DloPrimitive.E, DloPrimitive.V


def contacts(*texts: str) -> frozenset[Contact]:
    return frozenset(Contact.parse(t) for t in texts)


def test_contacts_parse_and_format():
    c = Contact.parse("E/groove.E1")
    assert c == Contact(BODY, E, "1", "groove")
    assert str(c) == "E/groove.E1"
    assert c.primitive_name == "groove.E1"
    assert c.state is ContactState.E_E
    assert str(Contact.parse("V/F")) == "V/F"
    with pytest.raises(ContactExpressionError):
        Contact.parse("X/E1")


@pytest.mark.parametrize("typo", ["E/E1E2", "E/Edge", "E/E1x", "V/F 2"])
def test_labels_are_numbers(typo):
    with pytest.raises(ContactExpressionError):
        parse_contact_expression(typo)
    with pytest.raises(ValueError, match="label is a number"):
        ContactPattern(BODY, E, "top")


def test_state_of_a_contact_set():
    assert state_of(set()) is ContactState.N
    assert state_of(contacts("V/box.F2")) is ContactState.V_F
    assert state_of(contacts("E/E1", "E/E2")) is None  # a double contact is outside the graph


def test_the_groove_task_of_section_2_3():
    second_contact = parse_contact_expression("E/E1 & (E/E2 | E/E3)")
    assert not second_contact.matches(contacts())
    assert not second_contact.matches(contacts("E/E1"))
    assert second_contact.matches(contacts("E/groove.E1", "E/groove.E3"))
    assert not second_contact.matches(contacts("E/E2", "E/E3"))
    final = parse_contact_expression("E/F1 ∧ E/F2")  # the paper's symbols
    assert final.matches(contacts("E/F1", "E/F2"))
    assert not final.matches(contacts("E/F1", "V/F2"))  # the free end, not the body


def test_unnamed_primitives_match_any_name_and_bodies_must_agree():
    assert parse_contact_expression("V/F").matches(contacts("V/box.F4"))
    assert not parse_contact_expression("V/F").matches(contacts("V/E1"))
    assert parse_contact_expression("E/groove.E1").matches(contacts("E/groove.E1"))
    assert not parse_contact_expression("E/groove.E1").matches(contacts("E/wedge.E1"))
    assert parse_contact_expression("E/E1").matches(contacts("E/wedge.E1"))


def test_n_means_no_contact():
    n = parse_contact_expression("N")
    assert n == NoContact()
    assert n.matches(contacts())
    assert not n.matches(contacts("V/F1"))


def test_and_binds_tighter_than_or():
    assert parse_contact_expression("E/E1 | E/E2 & E/E3") == parse_contact_expression(
        "E/E1 | (E/E2 & E/E3)"
    )
    assert str(parse_contact_expression("(E/E1 | E/E2) & E/E3")) == "(E/E1 | E/E2) & E/E3"
    assert str(parse_contact_expression("((E/E1))  &  ( E/E2 & E/E3 )")) == "E/E1 & E/E2 & E/E3"


@pytest.mark.parametrize(
    ("text", "column", "message"),
    [
        ("", 0, "expected N, a contact"),
        ("E/E1 &", 6, "expected N, a contact"),
        ("(E/E1 | E/E2", 12, "expected ')' to close column 1"),
        ("E/E1 E/E2", 5, "unexpected 'E/E2'"),
        ("E/E1 & X/E2", 7, "expected N, a contact"),
        ("E/E1 + E/E2", 5, "expected N, a contact"),
        (")", 0, "found ')'"),
    ],
)
def test_errors_say_where(text, column, message):
    with pytest.raises(ContactExpressionError, match=re.escape(message)) as info:
        parse_contact_expression(text)
    assert info.value.column == column
    assert info.value.text == text
    assert str(info.value).endswith(" " * (column + 2) + "^")


def primitives(kind: type[ContactPattern] | type[Contact]) -> st.SearchStrategy:
    """Patterns or contacts over a few labels and bodies ("" = unnamed), so that they meet."""
    return st.builds(
        kind,
        st.sampled_from(DloPrimitive),
        st.sampled_from(ObstaclePrimitive),
        st.sampled_from(["", "1", "2", "12"]),
        st.sampled_from(["", "groove", "box"]),
    )


atoms = st.one_of(st.just(NoContact()), primitives(ContactPattern))
expressions = st.recursive(
    atoms,
    lambda children: st.one_of(
        st.lists(children, min_size=2, max_size=3).map(lambda t: all_of(*t)),
        st.lists(children, min_size=2, max_size=3).map(lambda t: any_of(*t)),
    ),
    max_leaves=8,
)
contact_sets = st.frozensets(primitives(Contact), max_size=3)


@given(expressions)
def test_format_then_parse_gives_the_same_expression(expression):
    assert parse_contact_expression(str(expression)) == expression


@given(expressions, expressions, contact_sets)
def test_operators_compose(a, b, current):
    both = parse_contact_expression(f"({a}) & ({b})")
    either = parse_contact_expression(f"({a}) | ({b})")
    assert both.matches(current) == (a.matches(current) and b.matches(current))
    assert either.matches(current) == (a.matches(current) or b.matches(current))
