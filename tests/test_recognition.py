"""State recognition: candidates from the graph, signatures from events, grouping, combining
sensors, disambiguation by the expected state, unexpected evidence, and one scenario end to end."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Collection, Sequence

import pytest

from dlod.contact import PAPER_GRAPH, TABLE_2, ContactState, SignatureTable, SignPattern
from dlod.contact.ft_table import FT_FEATURES, FT_KINDS, FT_TABLE
from dlod.detect import OscillationEvent, SlopeChangeEvent
from dlod.features import FeatureEvent
from dlod.skills.recognition import (
    FT_DETECTION,
    FT_STREAMS,
    TICK_S,
    Recognition,
    RecognitionConfig,
    RecognitionStatus,
    Recognizer,
    Sensor,
    ft_sensor,
    vision_sensor,
)

S = ContactState
R = RecognitionStatus
VISION_LATENCY_S = 0.5
FT = ft_sensor(FT_DETECTION["wire"])
VISION = vision_sensor(VISION_LATENCY_S)


def event(feature: str, change_s: float, signature: tuple[int, ...], delay_s: float = 0.3):
    """A detector event on ``feature``: L for four signs, P for three; reported after delay."""
    if len(signature) == 4:
        found: SlopeChangeEvent | OscillationEvent = SlopeChangeEvent(
            index=0,
            change_index=0,
            signature=signature,
            slope_before=0.0,
            slope_after=0.0,
            dm_ratio=0.0,
            jump=0.0,
        )
    else:
        found = OscillationEvent(
            index=0,
            change_index=0,
            signature=signature,  # type: ignore[arg-type]
            level_before=0.0,
            level_after=0.0,
            amplitude=0.0,
            damping=0.0,
            period=0.0,
            extrema=3,
        )
    return FeatureEvent(feature, change_s + delay_s, change_s, found)


def drive(
    recognizer: Recognizer,
    current: ContactState,
    events: Sequence[FeatureEvent],
    until_s: float,
    expected: Collection[ContactState] | None = None,
    follow: bool = False,
) -> list[tuple[float, Recognition]]:
    """Call the recognizer every tick up to ``until_s``, each event at its tick; the results
    that are neither idle nor pending. ``follow``: the recognised state becomes current."""
    by_tick = defaultdict(list)
    for item in events:
        by_tick[round(item.t_s / TICK_S)].append(item)
    results = []
    for tick in range(round(until_s / TICK_S) + 1):
        now = tick * TICK_S
        found = recognizer.on_events(current, by_tick.get(tick, []), now, expected)
        if found.status not in (R.IDLE, R.PENDING):
            results.append((now, found))
            if follow and found.state is not None:
                current = found.state
    return results


def one(results: list[tuple[float, Recognition]]) -> Recognition:
    assert len(results) == 1, [str(r) for _, r in results]
    return results[0][1]


# The graph


def test_candidates_are_the_graphs_stable_successors_direct_or_through_an_unstable_state():
    recognizer = Recognizer([VISION])
    assert recognizer.candidates(S.N) == {S.V_F, S.E_E, S.E_F}
    assert recognizer.candidates(S.V_F) == {S.N, S.E_F, S.V_F, S.E_E}
    assert (S.V_F, S.V_E, S.N) in recognizer.paths(S.V_F)
    assert (S.V_F, S.V_F) not in recognizer.paths(S.V_F)  # standing still is no transition
    assert recognizer.candidates(S.E_E) == {S.N, S.E_F, S.V_F, S.E_E}
    assert recognizer.candidates(S.V_E) == {S.N, S.V_F, S.E_E}  # spontaneous only
    for state in PAPER_GRAPH.states:
        for path in recognizer.paths(state):
            assert PAPER_GRAPH.is_valid_path(path)
            assert path[-1].is_stable


# One sensor


def test_evidence_that_fits_one_table_2_row_gives_its_successor():
    recognizer = Recognizer([VISION])
    # the free end moved with the gripper, then stops on the face: only N→V/F
    found = one(drive(recognizer, S.N, [event("vision.p_v", 1.0, (0, 1, 0, -1))], 3.0))
    assert found.status is R.RECOGNISED
    assert found.state is S.V_F
    assert found.consistent == ((S.N, S.V_F),)
    assert found.evidence[0].signatures == {"p": ((0, 1, 0, 1),)}  # p is a point: magnitudes


def test_the_decision_comes_when_the_group_closes():
    recognizer = Recognizer([VISION])
    results = drive(recognizer, S.N, [event("vision.p_v", 1.0, (0, 1, 0, -1))], 3.0)
    decided_at, _ = results[0]
    assert decided_at == pytest.approx(1.0 + 0.15 + VISION_LATENCY_S, abs=TICK_S + 1e-9)
    pending = Recognizer([VISION]).on_events(S.N, [event("vision.p_v", 1.0, (0, 1, 0, -1))], 1.3)
    assert pending.pending


def test_ambiguous_evidence_is_decided_by_the_expected_state():
    evidence = [event("ft.M_abs", 1.0, (0, 0, 1, 1))]  # |M| starts to rise: some contact
    found = one(drive(Recognizer([FT]), S.N, evidence, 3.0))
    assert found.status is R.AMBIGUOUS
    assert found.state is None
    assert found.successors == {S.V_F, S.E_E, S.E_F}
    found = one(drive(Recognizer([FT]), S.N, evidence, 3.0, expected={S.E_E}))
    assert found.status is R.RECOGNISED
    assert found.state is S.E_E
    # an expected state that is no candidate decides nothing
    found = one(drive(Recognizer([FT]), S.N, evidence, 3.0, expected={S.N}))
    assert found.status is R.AMBIGUOUS


def test_evidence_that_fits_no_successor_is_unexpected():
    # u starts changing after constancy: no row out of V/F looks like that
    found = one(drive(Recognizer([VISION]), S.V_F, [event("vision.u", 1.0, (0, 0, 1, 1))], 3.0))
    assert found.unexpected
    assert found.state is None
    assert found.consistent == ()
    assert found.evidence[0].consistent == ()


def test_a_spontaneous_row_ends_in_its_stable_state():
    # F/T: |M| rings after the end slid off the face (Figure 10)
    ringing = [event("ft.M_abs", 4.5, (-1, -1, 1))]
    found = one(drive(Recognizer([FT]), S.V_F, ringing, 6.0))
    assert found.state is S.N
    assert found.consistent == ((S.V_F, S.V_E, S.N),)
    # vision: a jump of u, g and n, the end dropping: V/F→V/E→N
    drop = [event(f, 4.5, (1, 1, 0, -1)) for f in ("vision.u", "vision.g", "vision.n")]
    found = one(drive(Recognizer([VISION]), S.V_F, drop, 6.0))
    assert found.state is S.N
    assert found.consistent == ((S.V_F, S.V_E, S.N),)


def test_from_an_unstable_state_the_rows_through_it_count():
    found = one(drive(Recognizer([FT]), S.V_E, [event("ft.M_abs", 1.0, (-1, -1, 1))], 3.0))
    assert found.state is S.N
    assert found.consistent == ((S.V_E, S.N),)


def test_events_of_one_sensor_within_the_window_are_one_transition():
    recognizer = Recognizer([VISION])
    close = [event("vision.u", 1.0, (0, 0, 1, 1)), event("vision.p_u", 1.1, (0, 1, 0, 1))]
    found = one(drive(recognizer, S.N, close, 3.0))
    assert set(found.evidence[0].signatures) == {"u", "p"}
    assert found.state is S.V_F
    apart = [event("vision.u", 1.0, (0, 0, 1, 1)), event("vision.p_u", 1.3, (0, 1, 0, 1))]
    assert len(drive(Recognizer([VISION]), S.N, apart, 3.0)) == 2


def test_the_window_bounds_the_groups_span_not_the_gap_between_events():
    chain = [event("vision.u", 1.0 + 0.1 * j, (0, 0, 1, 1)) for j in range(3)]  # 0.2 s span
    assert len(drive(Recognizer([VISION]), S.N, chain, 3.0)) == 2


def test_several_events_of_one_column_must_all_fit():
    both = [event("ft.M_abs", 1.0, (0, -1, 0, 1)), event("ft.M_abs", 1.05, (0, 0, 1, 1))]
    found = one(drive(Recognizer([FT]), S.V_F, both, 3.0))
    assert found.unexpected


def test_an_event_in_a_dash_cell_contradicts_the_row_unless_told_otherwise():
    # out of V/F a P event fits only V/F→V/E→N; an L event there too contradicts it
    mixed = [event("ft.M_abs", 1.0, (-1, -1, 1)), event("ft.M_abs", 1.0, (0, -1, 0, 1))]
    assert one(drive(Recognizer([FT]), S.V_F, mixed, 3.0)).unexpected
    lenient = Recognizer([FT], config=RecognitionConfig(absent_cells="ignore"))
    found = one(drive(lenient, S.V_F, mixed, 3.0))
    assert found.successors == {S.N}


def test_blanked_changes_are_dropped():
    recognizer = Recognizer([FT])
    recognizer.blank(0.8, 1.2)  # the gripper brakes
    first = recognizer.on_events(S.N, [event("ft.M_abs", 1.0, (0, 0, 1, 1))], 1.3)
    assert first.status is R.IDLE
    assert len(first.blanked) == 1
    assert drive(recognizer, S.N, [], 3.0) == []
    with pytest.raises(ValueError, match="ends before"):
        recognizer.blank(2.0, 1.0)


def test_events_no_sensor_reads_are_counted_and_ignored():
    recognizer = Recognizer([FT])
    assert recognizer.on_events(S.N, [event("ft.Fz", 1.0, (0, 0, 1, 1))], 1.3).status is R.IDLE
    assert recognizer.on_events(S.N, [event("vision.u", 1.0, (0, 0, 1, 1))], 1.3).status is R.IDLE
    assert recognizer.ignored == 2


# Two sensors


def test_either_decides_on_the_first_sensor_and_takes_the_other_as_late_evidence():
    recognizer = Recognizer([FT, VISION])
    events = [event("ft.M_abs", 1.0, (0, 0, 1, 1)), event("vision.p_v", 1.1, (0, 1, 0, -1))]
    results = drive(recognizer, S.N, events, 4.0, expected={S.V_F})
    found = one(results)
    assert found.state is S.V_F
    assert [e.sensor for e in found.evidence] == ["ft"]
    later = recognizer.on_events(S.V_F, [event("vision.p_v", 1.2, (0, 1, 0, -1))], 5.0)
    assert later.status is R.IDLE
    assert [e.sensor for e in later.late] == ["vision"]
    assert [str(r) for r in later.late[0].consistent] == ["N→V/F"]  # judged from N


def test_both_waits_for_the_second_sensor_and_takes_what_both_fit():
    recognizer = Recognizer([FT, VISION], config=RecognitionConfig(combine="both"))
    events = [event("ft.M_abs", 1.0, (0, 0, 1, 1)), event("vision.p_v", 1.2, (0, 1, 0, -1))]
    by_time = drive(recognizer, S.N, events[:1], 1.6)
    assert by_time == []  # F/T closed at 1.56 s: pending, waiting for the camera
    assert recognizer.on_events(S.N, [], 1.6).pending
    found = one(drive(recognizer, S.N, events[1:], 3.0))
    assert found.status is R.RECOGNISED
    assert found.state is S.V_F  # F/T alone: any contact; vision: V/F
    assert [e.sensor for e in found.evidence] == ["ft", "vision"]


def test_both_times_out_to_unconfirmed_and_keeps_the_state():
    config = RecognitionConfig(combine="both", pair_window_s=0.5)
    recognizer = Recognizer([FT, VISION], config=config)
    found = one(drive(recognizer, S.N, [event("ft.M_abs", 1.0, (0, 0, 1, 1))], 4.0))
    assert found.status is R.UNCONFIRMED
    assert found.state is None
    assert not found.unexpected
    # the deadline: the pair window, then the longest the camera's group could take
    deadline = 1.0 + 0.5 + 0.15 + VISION_LATENCY_S
    assert drive(Recognizer([FT, VISION], config=config), S.N, [], deadline - 0.05) == []
    assert recognizer.on_events(S.N, [], 4.1).status is R.IDLE


def test_both_is_unexpected_at_once_when_one_sensor_fits_nothing():
    recognizer = Recognizer([FT, VISION], config=RecognitionConfig(combine="both"))
    results = drive(recognizer, S.V_F, [event("vision.u", 1.0, (0, 0, 1, 1))], 3.0)
    decided_at, found = results[0]
    assert found.unexpected
    assert decided_at < 1.0 + 0.15 + VISION_LATENCY_S + 2 * TICK_S


def test_both_is_unexpected_when_the_sensors_disagree():
    recognizer = Recognizer([FT, VISION], config=RecognitionConfig(combine="both"))
    # F/T: the end slid off (V/F→V/E→N); vision: the body lies down (V/F→E/F, u falls flat)
    events = [event("ft.M_abs", 1.0, (-1, -1, 1)), event("vision.u", 1.0, (0, 1, 0, -1))]
    found = one(drive(recognizer, S.V_F, events, 3.0))
    assert found.unexpected
    assert {e.sensor for e in found.evidence} == {"ft", "vision"}


# Configuration


def test_a_vector_column_refuses_exact_signs():
    table = SignatureTable.parse(("p",), "N→V/F | (0,1,0,±1)")
    with pytest.raises(ValueError, match="vector"):
        Sensor("vision", table, {"p": ("vision.p_u", "vision.p_v")}, 0.5)


def test_streams_must_name_the_tables_features():
    with pytest.raises(ValueError, match="streams"):
        Sensor("ft", FT_TABLE, {"M_abs": ("ft.M_abs",)}, 0.4)


def test_a_row_outside_the_graph_is_refused():
    table = SignatureTable.parse(("u",), "N→V/E | (0,0,c,d)")
    with pytest.raises(ValueError, match="not a path"):
        Recognizer([Sensor("vision", table, {"u": ("vision.u",)}, 0.5)])


def test_two_sensors_may_not_read_one_stream_of_one_kind():
    twin = Sensor("ft2", FT_TABLE, FT_STREAMS, 0.4)
    with pytest.raises(ValueError, match="feeds"):
        Recognizer([FT, twin])


# The F/T table


def test_the_ft_table_rows_are_paths_of_the_graph():
    FT_TABLE.check_paths()
    assert FT_TABLE.features == FT_FEATURES
    assert FT_TABLE.kinds == FT_KINDS
    for row in FT_TABLE.rows:
        assert row.source.is_stable
        assert row.target.is_stable
        assert len(row.path) <= 3


def test_the_ft_table_tells_apart_what_the_plant_showed_apart():
    found = FT_TABLE.consistent(S.V_F, {"M_abs": (0, -1, 0, 1)})
    assert [str(r) for r in found] == ["V/F→N"]
    assert [str(r) for r in FT_TABLE.consistent(S.V_F, {"M_abs:P": (-1, -1, 1)})] == ["V/F→V/E→N"]


def test_dash_cells_match_nothing_and_p_columns_take_three_signs():
    dash = SignPattern.parse("—")
    assert dash.absent
    assert str(dash) == "—"
    assert SignPattern.parse("-") == dash
    assert not dash.matches((0, 0, 1, 1))
    assert not dash.matches(())
    assert list(dash.signatures()) == []
    with pytest.raises(ValueError, match="not a P-signature"):
        FT_TABLE.consistent(S.N, {"M_abs:P": (0, 0, 1, 1)})
    with pytest.raises(ValueError, match="declared P"):
        SignatureTable.parse(("x",), "N→V/F | (0,0,1,1)", kinds={"x": "P"})
    assert SignatureTable.parse(("x",), "N→V/F | —  # a comment", kinds={"x": "P"}).kinds == {
        "x": "P"
    }


def test_table_2_is_unchanged_by_the_new_cells():
    assert set(TABLE_2.kinds.values()) == {"L"}
    assert all(not p.absent for r in TABLE_2.rows for p in r.patterns.values())


# End to end


def test_a_scenario_through_features_detectors_and_recognizer():
    """The wire's end pressed on a face and slid off its side: N→V/F (with the step's target),
    then V/F→V/E→N from the ringing, with the cell's F/T noise, in closed loop."""
    pytest.importorskip("mujoco")
    from fakes.scenarios.catalog import scenarios
    from fakes.scenarios.ft_replay import cell_ft_noise, ft_events, motion_ramps
    from fakes.scenarios.scenario import run

    scenario = scenarios()["end-slides-off-side"]
    result = run(scenario)
    detection = FT_DETECTION[scenario.material.name]
    events, _ = ft_events(result, detection.detectors(), cell_ft_noise(), seed=7)
    recognizer = Recognizer([ft_sensor(detection)])
    for start, end in motion_ramps(scenario):
        recognizer.blank(start, end)
    by_tick = defaultdict(list)
    for item in events:
        by_tick[round(item.t_s / TICK_S)].append(item)
    state, seen = S.N, []
    targets = {S.N: {S.V_F}, S.V_F: {S.N}}
    for tick in range(round(float(result.wrench[-1, 0]) / TICK_S) + 100):
        found = recognizer.on_events(state, by_tick.get(tick, []), tick * TICK_S, targets[state])
        if found.status in (R.RECOGNISED, R.AMBIGUOUS, R.UNEXPECTED):
            seen.append(found)
            assert found.state is not None, str(found)
            state = found.state
    assert [f.consistent[0] if len(f.consistent) == 1 else f.state for f in seen] == [
        S.V_F,
        (S.V_F, S.V_E, S.N),
    ]
    truth_touch = next(t for t, g in result.changes if g.state is S.V_F)
    assert seen[0].change_t_s == pytest.approx(truth_touch, abs=0.15)


def test_the_current_state_must_be_a_contact_state():
    with pytest.raises(TypeError, match="ContactState"):
        Recognizer([FT]).on_events("N", [], 0.0)  # type: ignore[arg-type]
