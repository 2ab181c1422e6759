"""States and the transition graph: section 2.2's rules, Table 2's paths, random paths."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from dlod.contact import (
    PAPER_GRAPH,
    STABLE_STATES,
    TABLE_2,
    ContactState,
    DloPrimitive,
    ObstaclePrimitive,
    Stability,
    TransitionKind,
    format_path,
    parse_path,
)

S = ContactState
UNSTABLE = [S.V_E, S.E_V]


def test_states_are_named_by_dlo_then_obstacle_primitive():
    assert [s.value for s in ContactState] == ["N", "V/F", "V/E", "E/E", "E/F", "E/V", "V/V"]
    assert S.of(DloPrimitive.V, ObstaclePrimitive.F) is S.V_F
    assert S.E_V.dlo_primitive is DloPrimitive.E
    assert S.E_V.obstacle_primitive is ObstaclePrimitive.V
    assert S.N.dlo_primitive is None


def test_stability():
    assert {S.N, S.V_F, S.E_E, S.E_F} == STABLE_STATES
    assert {s for s in ContactState if s.stability is Stability.UNSTABLE} == set(UNSTABLE)
    assert S.V_V.stability is Stability.EXCLUDED


def test_v_v_is_outside_the_graph_and_the_table():
    assert S.V_V not in PAPER_GRAPH.states
    assert all(S.V_V not in row.path for row in TABLE_2.rows)


def test_stable_states_and_only_they_are_their_own_successors():
    for state in PAPER_GRAPH.states:
        assert (state in PAPER_GRAPH.successors(state)) == state.is_stable


def test_every_stable_state_is_reached_directly_from_n():
    for state in STABLE_STATES - {S.N}:
        transition = PAPER_GRAPH.transition(S.N, state)
        assert transition is not None
        assert transition.kind is TransitionKind.INITIATED


def test_transitions_between_stable_states_are_undone_by_the_reverse_motion():
    for t in PAPER_GRAPH.transitions:
        if t.source.is_stable and t.target.is_stable:
            back = PAPER_GRAPH.transition(t.target, t.source)
            assert back is not None
            assert back.kind is TransitionKind.INITIATED
            assert PAPER_GRAPH.is_reversible([t.source, t.target])


def test_unstable_states_leave_spontaneously_to_several_stable_states():
    for state in UNSTABLE:
        successors = PAPER_GRAPH.successors(state)
        assert len(successors) > 1
        assert all(s.is_stable for s in successors)
        assert successors == PAPER_GRAPH.successors(state, TransitionKind.SPONTANEOUS)
        assert S.N in successors


def test_unstable_states_cannot_be_reached_from_n():
    for state in UNSTABLE:
        assert S.N not in PAPER_GRAPH.predecessors(state)


def test_the_graph_of_contact_model_md():
    initiated = {
        (t.source.value, t.target.value)
        for t in PAPER_GRAPH.transitions
        if t.kind is TransitionKind.INITIATED and t.source is not t.target
    }
    assert initiated == {
        ("N", "V/F"), ("V/F", "N"), ("N", "E/E"), ("E/E", "N"), ("N", "E/F"), ("E/F", "N"),
        ("V/F", "E/F"), ("E/F", "V/F"), ("E/E", "E/F"), ("E/F", "E/E"),
        ("V/F", "V/E"), ("E/E", "V/E"), ("E/E", "E/V"), ("E/F", "E/V"),
    }  # fmt: skip
    spontaneous = {
        (t.source.value, t.target.value)
        for t in PAPER_GRAPH.transitions
        if t.kind is TransitionKind.SPONTANEOUS
    }
    assert spontaneous == {
        ("V/E", "N"), ("V/E", "V/F"), ("V/E", "E/E"),
        ("E/V", "N"), ("E/V", "E/E"), ("E/V", "E/F"),
    }  # fmt: skip


@pytest.mark.parametrize("row", TABLE_2.rows, ids=str)
def test_every_table_2_row_is_a_path_between_stable_states(row):
    assert PAPER_GRAPH.is_valid_path(row.path)
    assert row.source.is_stable
    assert row.target.is_stable
    assert all(not s.is_stable for s in row.path[1:-1])


@pytest.mark.parametrize("row", TABLE_2.rows, ids=str)
def test_reversibility_of_table_2_rows(row):
    through_unstable = len(row.path) == 3
    expected = not (through_unstable and row.target is S.N)
    assert PAPER_GRAPH.is_reversible(row.path) == expected


def test_reversibility_examples_from_section_2_2():
    assert PAPER_GRAPH.is_reversible(parse_path("V/F→V/E→V/F"))
    assert not PAPER_GRAPH.is_reversible(parse_path("V/F→V/E→N"))
    assert PAPER_GRAPH.is_reversible(parse_path("N→V/F→V/E→V/F→N"))
    assert not PAPER_GRAPH.is_reversible(parse_path("N→E/E→E/V→N"))


def test_reversibility_needs_a_path_that_ends_stable():
    with pytest.raises(ValueError, match="not a path"):
        PAPER_GRAPH.is_reversible(parse_path("N→V/E"))
    with pytest.raises(ValueError, match="unstable"):
        PAPER_GRAPH.is_reversible(parse_path("V/F→V/E"))


def test_paths_parse_and_format():
    path = parse_path("E/F -> E/V -> E/E")
    assert path == (S.E_F, S.E_V, S.E_E)
    assert format_path(path) == "E/F→E/V→E/E"
    with pytest.raises(ValueError, match="not a path"):
        parse_path("N→X/Y")
    assert not PAPER_GRAPH.is_valid_path([])


@st.composite
def walks(draw: st.DrawFn) -> list[ContactState]:
    """A random walk on the graph that ends in a stable state."""
    path = [draw(st.sampled_from(sorted(PAPER_GRAPH.states, key=str)))]
    for _ in range(draw(st.integers(0, 12))):
        path.append(draw(st.sampled_from(sorted(PAPER_GRAPH.successors(path[-1]), key=str))))
    while not path[-1].is_stable:
        path.append(draw(st.sampled_from(sorted(PAPER_GRAPH.successors(path[-1]), key=str))))
    return path


@given(walks())
def test_random_walks_are_valid_paths(path):
    assert PAPER_GRAPH.is_valid_path(path)


@given(walks())
def test_section_2_2_rule_agrees_with_the_graph(path):
    # reversible exactly when the graph has the way back (N never leads to an unstable state)
    assert PAPER_GRAPH.is_reversible(path) == PAPER_GRAPH.is_valid_path(path[::-1])
