"""Table 2 as data: sign patterns with wildcards, and which transitions fit observations."""

from __future__ import annotations

import pytest

from dlod.contact import (
    TABLE_2,
    VISION_FEATURES,
    ContactState,
    SignatureTable,
    SignPattern,
    parse_path,
)

S = ContactState


def test_patterns_follow_the_paper_notation():
    pattern = SignPattern.parse("(0,±1,c,d)")
    assert pattern.matches((0, 1, 0, -1))
    assert pattern.matches((0, -1, 1, 1))
    assert not pattern.matches((0, 0, 1, 1))  # ±1 is non-zero
    assert not pattern.matches((1, 1, 0, 1))  # a = 0 exactly
    assert not pattern.matches((0, 1, 0))  # wrong length
    assert not pattern.matches((0, 1, 2, 0))  # not a sign
    assert str(pattern) == "(0,±1,c,d)"


def test_a_repeated_letter_takes_one_value():
    keeps_its_slope = SignPattern.parse("(0,b,b,0)")
    assert set(keeps_its_slope.signatures()) == {(0, -1, -1, 0), (0, 0, 0, 0), (0, 1, 1, 0)}


def test_letters_are_unconstrained():
    assert len(list(SignPattern.parse("(0,b,c,d)").signatures())) == 27
    assert len(list(SignPattern.parse("(±1,b,0,±1)").signatures())) == 12


@pytest.mark.parametrize("bad", ["0,1,c,d", "(0,2,c,d)", "(0,1,cd,d)", "(0,,c,d)"])
def test_bad_patterns_are_rejected(bad):
    with pytest.raises(ValueError, match=r"pattern|is not"):
        SignPattern.parse(bad)


def test_table_2_has_its_21_rows_and_four_features():
    assert len(TABLE_2.rows) == 21
    assert TABLE_2.features == VISION_FEATURES == ("u", "p", "g", "n")
    assert str(TABLE_2.row(parse_path("E/F→E/V→N")).patterns["p"]) == "(±1,b,c,±1)"
    TABLE_2.check_paths()


def test_nothing_observed_leaves_every_transition_out_of_the_state():
    rows = TABLE_2.consistent(S.N, {})
    assert {str(r) for r in rows} == {"N→V/F", "N→E/E", "N→E/F"}


def test_the_free_end_stopping_means_n_to_v_f():
    # p: the end moved with the gripper (b = ±1), then stops on the face (c = 0)
    rows = TABLE_2.consistent(S.N, {"p": (0, 1, 0, -1)})
    assert [str(r) for r in rows] == ["N→V/F"]


def test_tangent_angle_tells_e_e_from_e_f():
    # g: constant before, then changing: N→E/E allows c = 0, N→E/F does not
    assert [str(r) for r in TABLE_2.consistent(S.N, {"g": (0, 0, 0, 1)})] == ["N→V/F", "N→E/E"]
    both = {str(r) for r in TABLE_2.consistent(S.N, {"g": (0, 0, 1, 1), "n": (0, 0, 1, 1)})}
    assert both == {"N→V/F", "N→E/E", "N→E/F"}
    assert {str(r) for r in TABLE_2.consistent(S.N, {"n": (0, 0, -1, -1)})} == {"N→V/F", "N→E/E"}


def test_a_jump_out_of_e_e_means_falling_off():
    rows = TABLE_2.consistent(S.E_E, {"u": (-1, 1, 0, -1)})
    assert {str(r) for r in rows} == {"E/E→V/E→N", "E/E→E/V→N"}
    assert all(r.target is S.N for r in rows)


def test_inconsistent_observations_leave_no_transition():
    assert TABLE_2.consistent(S.V_F, {"u": (0, 0, 0, 0), "p": (0, 1, 1, 1)}) == ()


@pytest.mark.parametrize("bad", [(0, 1, 0), (0, 1, 0, 2), (0, 1, 0, -1, 0)])
def test_a_malformed_signature_is_an_error_not_no_match(bad):
    with pytest.raises(ValueError, match="not an L-signature"):
        TABLE_2.consistent(S.N, {"p": bad})


def test_the_state_must_be_a_contact_state():
    with pytest.raises(TypeError, match="ContactState"):
        TABLE_2.consistent("N", {})  # type: ignore[arg-type]


def test_unknown_features_are_an_error():
    with pytest.raises(ValueError, match="unknown features"):
        TABLE_2.consistent(S.N, {"force": (0, 0, 1, 1)})


def test_a_table_needs_every_feature_in_every_row():
    with pytest.raises(ValueError, match="expected 2 patterns"):
        SignatureTable.parse(("x", "y"), "N→V/F | (0,0,c,d)")
