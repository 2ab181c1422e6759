"""Task files: the model, located errors, the static check and ``dlod check`` / ``dlod schema``."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from dlod.cli import main
from dlod.contact import (
    PAPER_GRAPH,
    ContactState,
    Transition,
    TransitionGraph,
    TransitionKind,
    parse_contact_expression,
)
from dlod.control.trajectory import LinearMove, TiltMove
from dlod.detect.params import OscillationParams, SlopeChangeParams
from dlod.errors import InputError, TaskFileError
from dlod.skills.check import (
    CellLimits,
    CheckReport,
    Severity,
    alternatives,
    check_file,
    check_task,
    describe,
    format_alternative,
    load_cell,
    one_transition,
)
from dlod.skills.task import Rotate, TaskFile
from dlod.skills.task_file import JsonSyntaxError, load_task, parse_json, parse_task
from fakes.scenarios.groove import PAPER_SEQUENCE

EXAMPLES = Path(__file__).parents[1] / "examples"
TASKS = sorted((EXAMPLES / "tasks").glob("*.json"))
CELL = EXAMPLES / "cell.toml"

S = ContactState

_DETECT = {"features": ["ft.M_abs"], "preset": "hose"}
_DOWN = {"direction": [0, 0, -1], "speed_mm_s": 1, "max_travel_mm": 10, "detect": _DETECT}
BASE: dict[str, Any] = {
    "version": 1,
    "cell": {"name": "test-cell"},
    "workpiece": {"material": "hose", "length_mm": 300, "diameter_mm": 6},
    "obstacles": [
        {
            "name": "groove",
            "kind": "groove",
            "primitives": [{"name": n, "type": n[0]} for n in ("E1", "E2", "E3", "F1", "F2")],
        }
    ],
    "initial_state": "N",
    "steps": [
        {"skill": "establish_contact", "name": "onto E1", **_DOWN, "expect": "E/E1"},
        {"skill": "move_until", "keep": "E/E1", **_DOWN, "expect": "E/E1 & (E/E2 | E/E3)"},
    ],
}


def _task(**changes: Any) -> dict[str, Any]:
    task = copy.deepcopy(BASE)
    task.update(changes)
    return task


def _step(index: int, **changes: Any) -> dict[str, Any]:
    task = _task()
    task["steps"][index].update(changes)
    return task


def _text(task: dict[str, Any]) -> str:
    return json.dumps(task, indent=2)


def _where(text: str, needle: str) -> tuple[int, int]:
    """1-based line and column of the first occurrence of needle."""
    return _at(text, text.index(needle))


def _at(text: str, index: int) -> tuple[int, int]:
    line = text.count("\n", 0, index) + 1
    return line, index - (text.rfind("\n", 0, index) + 1) + 1


def _errors(text: str) -> list[tuple[int, int, str]]:
    with pytest.raises(TaskFileError) as caught:
        parse_task(text, "task.json")
    return caught.value.errors


def _findings(task: dict[str, Any], cell: CellLimits | None = None) -> list[tuple[Any, ...]]:
    loaded = parse_task(_text(task))
    return [(f.severity, f.pointer, f.message) for f in check_task(loaded.model, cell)]


# -- the examples ------------------------------------------------------------------------------


def test_the_examples_are_the_groove_task_and_one_per_primitive():
    names = {p.stem for p in TASKS}
    skills = {"establish_contact", "move_until", "rotate", "retreat", "move_keeping", "wait_stable"}
    assert names == {"hose_into_groove", "groove_demo"} | skills
    for skill in skills:
        model = load_task(EXAMPLES / "tasks" / f"{skill}.json").model
        assert skill in {s.skill for s in model.steps}


@pytest.mark.parametrize("path", TASKS, ids=lambda p: p.stem)
def test_every_example_validates_and_checks_clean_against_its_cell(path):
    report = check_file(path)
    assert report.cell is not None
    assert report.cell.source.endswith("cell.toml [robot]")
    blind = [("steps", k) for k in (1, 2, 3)] if path.stem == "hose_into_groove" else []
    assert [(f.severity, f.pointer) for f in report.findings] == [
        (Severity.WARNING, at) for at in blind
    ]
    again = TaskFile.model_validate_json(report.task.model.model_dump_json(by_alias=True))
    assert again == report.task.model  # expressions are written back as text that parses


def test_the_groove_example_is_the_papers_sequence_with_tilts():
    task = load_task(EXAMPLES / "tasks" / "hose_into_groove.json").model
    moving = [s for s in task.steps if s.skill != "wait_stable"]
    ends = [str(s.expect) for s in moving if s.expect is not None]
    trigger = PAPER_SEQUENCE[2]  # E3 shows in no sensor: reached by a fixed tilt, unwatched
    assert [str(task.initial_state), *ends] == [s for s in PAPER_SEQUENCE if s != trigger]
    assert [s.skill for s in task.steps] == [
        "establish_contact",
        "move_keeping",  # press on: E1 loaded, so that tilting about it keeps it
        "move_keeping",  # the tilt onto E3 (tests/test_groove_task.py: the truth has it)
        "move_keeping",
        "establish_contact",
        "wait_stable",  # the hose rings against F1
        "move_until",
    ]
    tilts = [s for s in task.steps if getattr(s, "tilt", None) is not None]
    assert [s.name for s in tilts] == [
        "tilt about E1 onto E3",
        "tilt about a point behind E1",
        "tilt down onto F2",
    ]
    assert task.cell.simulation == "groove-insertion-tilt"


# -- the schema --------------------------------------------------------------------------------


def test_dlod_schema_prints_the_models_schema(capsys, tmp_path):
    assert main(["schema"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == TaskFile.model_json_schema()
    assert printed["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    out = tmp_path / "task.schema.json"
    assert main(["schema", "--output", str(out)]) == 0
    assert json.loads(out.read_text()) == printed
    steps = printed["properties"]["steps"]["items"]
    assert steps["discriminator"]["propertyName"] == "skill"
    assert set(steps["discriminator"]["mapping"]) == {
        "establish_contact",
        "move_until",
        "rotate",
        "retreat",
        "move_keeping",
        "wait_stable",
    }


def test_every_example_validates_against_the_schema():
    schema = TaskFile.model_json_schema()
    try:
        import jsonschema  # type: ignore[import-untyped]
    except ImportError:  # not a dependency: pydantic validates them (the test above)
        for path in TASKS:
            TaskFile.model_validate_json(path.read_text())
        assert all(schema["$defs"][d]["additionalProperties"] is False for d in _models(schema))
        return
    validator = jsonschema.Draft202012Validator(schema)
    jsonschema.Draft202012Validator.check_schema(schema)
    for path in TASKS:
        validator.validate(json.loads(path.read_text()))
    with pytest.raises(jsonschema.ValidationError):
        validator.validate(_step(0, speeed=1))


def _models(schema: dict[str, Any]) -> list[str]:
    return [name for name, d in schema["$defs"].items() if d.get("type") == "object"]


# -- located errors: syntax --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "needle", "message"),
    [
        ('{\n  "version": 1\n  "cell": {}\n}', '"cell"', "expected ',' or '}'"),
        ('{\n  "steps": [1, 2,]\n}', "]", "expected a value"),
        ('{\n  "a": NaN\n}', "NaN", "NaN is not JSON"),
        ('{\n  "a": 1e999\n}', "1e999", "out of range"),
        ('{\n  "a": 1,\n  "a": 2\n}', '"a": 2', "duplicate key 'a'"),
        ('{\n  "a": "E/E1\n"}', '\n"}', "unterminated string"),
        ('{\n  "a": "x\\qy"\n}', "\\q", "invalid escape"),
        ("{\n  'a': 1\n}", "'a'", "expected a key in double quotes"),
        ('{"a": 1}\n{"b": 2}', '{"b"', "extra data"),
        ("", "", "expected a value"),
    ],
)
def test_a_syntax_error_is_located(text, needle, message):
    (error,) = _errors(text)
    if needle == '\n"}':  # an unterminated string: at its opening quote
        expected = _where(text, '"E/E1')
    else:
        expected = _where(text, needle) if needle else (1, 1)
    assert error[:2] == expected
    assert message in error[2]


def test_the_syntax_error_position_is_pythons():
    text = '{\n  "version": 1,\n  "cell": {"name": "x" "config": 1}\n}'
    with pytest.raises(json.JSONDecodeError) as python:
        json.loads(text)
    with pytest.raises(JsonSyntaxError) as ours:
        parse_json(text)
    assert (ours.value.position.line, ours.value.position.column) == (
        python.value.lineno,
        python.value.colno,
    )


@pytest.mark.parametrize("path", TASKS, ids=lambda p: p.stem)
def test_the_scanner_reads_what_json_reads(path):
    text = path.read_text()
    assert parse_json(text).data == json.loads(text)


def test_the_scanner_decodes_strings_and_numbers_as_json_does():
    text = '{"s": "a\\u00e9\\n\\"\\\\/é", "n": [-0, 1.5e-3, 10, -2E+2, true, null, false]}'
    assert parse_json(text).data == json.loads(text)
    places = parse_json('{\n  "a": [1,\n    {"b": 2}]\n}').places
    assert places[("a", 1, "b")].value.line == 3
    assert places[("a", 1, "b")].key is not None
    assert places[("a", 1, "b")].key.column == 6


def test_unreadable_and_non_utf8_files_are_located(tmp_path):
    with pytest.raises(TaskFileError, match="cannot read"):
        load_task(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_bytes(b'{\n  "a": "\xff"\n}')
    with pytest.raises(TaskFileError, match=r"bad.json:2:9: not UTF-8") as caught:
        load_task(bad)
    assert isinstance(caught.value, InputError)
    assert isinstance(caught.value, ValueError)
    assert caught.value.path == bad
    bom = tmp_path / "bom.json"
    bom.write_bytes(b"\xef\xbb\xbf" + _text(BASE).encode())
    assert load_task(bom).model.cell.name == "test-cell"


# -- located errors: the model -----------------------------------------------------------------


def test_an_unknown_key_is_located_at_the_key_with_a_hint():
    text = _text(_step(0, speeed=1))
    (error,) = _errors(text)
    assert error[:2] == _where(text, '"speeed"')
    assert "steps/0: unknown key 'speeed'; did you mean 'speed_mm_s'?" in error[2]


def test_a_wrong_type_or_limit_is_located_at_the_value():
    text = _text(_step(1, speed_mm_s="fast", max_travel_mm=5000))
    first, second = _errors(text)
    assert first[:2] == _where(text, '"fast"')
    assert "steps/1/speed_mm_s: Input should be a valid number" in first[2]
    assert second[:2] == _where(text, "5000")
    assert "steps/1/max_travel_mm: Input should be less than or equal to 1000" in second[2]


def test_every_error_is_reported_not_just_the_first():
    task = _step(0, speed_mm_s=-1, direction=[0, 0, 0])
    task["workpiece"]["material"] = "rope"
    task["steps"][1]["detect"] = {"features": ["ft.Mabs"], "preset": "hose"}
    messages = [m for _, _, m in _errors(_text(task))]
    assert len(messages) == 4
    assert any("workpiece/material" in m for m in messages)
    assert any("steps/0/direction: a direction needs a length" in m for m in messages)
    assert any("did you mean 'ft.M_abs'?" in m for m in messages)


def test_a_missing_key_is_located_at_its_object():
    task = _task()
    del task["steps"][1]["keep"]
    del task["workpiece"]
    text = _text(task)
    top, step = _errors(text)
    assert top[:2] == (1, 1)
    assert "missing key 'workpiece'" in top[2]
    assert step[:2] == _at(text, text.rfind("{", 0, text.index('"move_until"')))
    assert "steps/1: missing key 'keep'" in step[2]


def test_an_unknown_skill_is_located_at_its_name():
    text = _text(_step(1, skill="move_untill"))
    (error,) = _errors(text)
    assert error[:2] == _where(text, '"move_untill"')
    assert "unknown skill 'move_untill'; did you mean 'move_until'?" in error[2]
    task = _task()
    del task["steps"][0]["skill"]
    (error,) = _errors(_text(task))
    assert "steps/0: a step needs a 'skill'" in error[2]


def test_a_bad_contact_expression_is_located_at_its_character():
    text = _text(_step(1, expect="E/E1 & (E/X2 | E/E3)"))
    (error,) = _errors(text)
    assert error[:2] == _where(text, "E/X2")
    assert "at column 9 of 'E/E1 & (E/X2 | E/E3)'" in error[2]


def test_model_rules():
    loaded = parse_task(_text(_step(0, direction=[0, 3, -4])))
    assert loaded.model.steps[0].direction == pytest.approx((0, 0.6, -0.8))  # type: ignore[union-attr]
    assert (
        Rotate.model_validate({"skill": "rotate", "angle_deg": 3, "speed_deg_s": 1}).expect is None
    )
    cases = [
        (_step(0, detect={"features": ["ft.M_abs"]}), "no detector"),
        (_step(0, detect={"features": ["ft.M_abs"], "preset": "hose", "slope": {}}), "slope"),
        (_step(0, detect={"features": ["ft.M_abs", "ft.M_abs"], "preset": "hose"}), "twice"),
        (_task(workpiece={"material": "ruler", "length_mm": 500, "diameter_mm": 1}), "section_mm"),
        (_task(version=2), "version"),
        (_task(steps=[]), "at least 1 item"),
    ]
    task = _task()
    task["steps"].append({"skill": "rotate", "angle_deg": 0, "speed_deg_s": 1})
    cases.append((task, "angle_deg is 0"))
    task = _task()
    task["obstacles"][0]["primitives"].append({"name": "F3", "type": "E"})
    cases.append((task, "F3 names a face (F), but its type is E"))
    for case, message in cases:
        assert any(message in m for _, _, m in _errors(_text(case))), message


def test_detect_gives_the_detectors_parameters():
    slope: dict[str, Any] = {
        "k": 40,
        "eps_search": 10,
        "sigma_max": 1e-4,
        "maxdev_max": 6,
        "dm_ratio_min": 0.5,
        "dm_min": 1e-5,
    }
    oscillation: dict[str, Any] = {"t_min": 3, "a_min": 0.002, "n_min": 3}
    detect = {"features": ["ft.M_abs"], "slope": slope, "oscillation": oscillation}
    step = parse_task(_text(_step(0, detect=detect))).model.steps[0]
    config = step.detect.detector_config()  # type: ignore[union-attr]
    assert config.slope == SlopeChangeParams(**slope)
    assert config.oscillation == OscillationParams(**oscillation)
    step = parse_task(_text(_step(0, detect={**_DETECT, "smoothing": 5}))).model.steps[0]
    config = step.detect.detector_config()  # type: ignore[union-attr]
    assert config.slope == SlopeChangeParams.hose(junction_margin=3)  # follows the smoothing
    assert config.oscillation is None
    assert config.smoothing == 5
    move = step.motion()  # type: ignore[union-attr]
    assert isinstance(move, LinearMove)
    assert (move.speed_mm_s, move.max_travel_mm, move.direction) == (1, 10, (0, 0, -1))
    bad = {**detect, "slope": {**slope, "k": 2}}
    assert any("detect/slope/k" in m for _, _, m in _errors(_text(_step(0, detect=bad))))


def test_contact_expressions_are_bounded():
    deep = "(" * 9 + "E/E1" + ")" * 9
    assert "nested deeper than 8" in _errors(_text(_step(0, expect=deep)))[0][2]
    long = " | ".join(["E/E1"] * 60)
    assert "more than 200 characters" in _errors(_text(_step(0, expect=long)))[0][2]


# -- the static check --------------------------------------------------------------------------


def test_alternatives_are_the_disjunctive_normal_form():
    def alts(text: str) -> set[str]:
        return {format_alternative(a) for a in alternatives(parse_contact_expression(text))}

    assert alts("E/E1 & (E/E2 | E/E3)") == {"E/E1 & E/E2", "E/E1 & E/E3"}
    assert alts("N | E/F1") == {"N", "E/F1"}
    assert alts("N") == {"N"}
    assert alts("N & E/E1") == set()  # can never hold
    assert alts("(E/E1 | E/E2) & (E/F1 | N)") == {"E/E1 & E/F1", "E/E2 & E/F1"}


def test_one_transition_is_an_edge_or_a_path_through_one_unstable_state():
    assert one_transition(S.N, S.E_E)
    assert one_transition(S.E_F, S.E_F)  # the self loop of a stable state
    assert one_transition(S.V_F, S.E_E)  # V/F -> V/E -> E/E (Table 2)
    assert not one_transition(S.V_F, S.V_E)  # unstable: it does not end a step
    assert not one_transition(S.N, S.V_V)


def test_the_groove_sequence_checks_clean_and_each_step_starts_where_the_last_ended():
    assert _findings(BASE) == []


def test_an_inconsistent_sequence_is_located_at_the_second_step():
    text = _text(_step(1, keep="E/F1", expect="E/F1"))
    loaded = parse_task(text)
    findings = check_task(loaded.model)
    (finding,) = findings
    assert finding.pointer == ("steps", 1, "keep")
    assert "keep E/groove.F1 does not hold at its start (the end of step 1), in E/groove.E1" in (
        finding.message
    )
    report = CheckReport(loaded, None, findings)
    with pytest.raises(TaskFileError) as caught:
        report.raise_for_errors()
    (line, column, _message) = caught.value.errors[0]
    assert (line, column) == _where(text, '"E/F1"')


@pytest.mark.parametrize(
    ("steps", "message"),
    [
        ({0: {"expect": "E/E1 & E/F2"}}, "establishes 2 contacts at once"),
        ({0: {"expect": "V/E1"}}, "unstable (V/E): it leaves by itself to E/E, N, V/F"),
        ({0: {"expect": "N"}}, "nothing to establish"),
        ({1: {"expect": "E/E1"}}, "the move would end at once"),
        ({0: {"expect": "E/E1 & N"}}, "can never hold"),
    ],
)
def test_transitions_that_no_step_makes_are_errors(steps, message):
    task = _task()
    for index, changes in steps.items():
        task["steps"][index].update(changes)
    findings = _findings(task)
    assert any(sev is Severity.ERROR and message in text for sev, _, text in findings), findings


def test_a_transition_missing_from_the_graph_is_unreachable():
    graph = TransitionGraph(
        t for t in PAPER_GRAPH.transitions if (t.source, t.target) != (S.N, S.E_E)
    )
    model = parse_task(_text(BASE)).model
    finding, _second = check_task(model, graph=graph)  # E/E2 and E/E3 are E/E too
    assert finding.pointer == ("steps", 0, "expect")
    assert "E/groove.E1 is not one transition from N" in finding.message
    assert Transition(S.N, S.E_E, TransitionKind.INITIATED) in PAPER_GRAPH.transitions


def test_other_skills_rules():
    retreat = {"skill": "retreat", "direction": [0, 0, 1], "distance_mm": 5, "speed_mm_s": 1}
    wait = {"skill": "wait_stable", "max_peak_to_peak": {"ft.M_abs": 1e-3}, "settle_s": 1}
    cases = [
        ({**retreat, "expect": "E/E1 & E/E2 & E/F1"}, "a retreat establishes no contact"),
        ({**wait, "timeout_s": 5, "expect": "N"}, "nothing moves while waiting"),
        ({**wait, "timeout_s": 1}, "could never be stable in time"),
        ({"skill": "rotate", "angle_deg": 3, "speed_deg_s": 1, "expect": "V/V"}, "V/V"),
    ]
    for step, message in cases:
        findings = _findings(_task(steps=[*BASE["steps"], step]))
        assert any(message in text for _, _, text in findings), (message, findings)
    ok = [
        {**retreat},
        {**wait, "timeout_s": 5},
        {"skill": "rotate", "angle_deg": 3, "speed_deg_s": 1, "expect": "E/E1"},
    ]
    assert _findings(_task(steps=[*BASE["steps"], *ok])) == []


def test_a_move_keeping_keeps_the_state_it_starts_in_and_has_no_expect():
    detect = {"features": ["ft.M_abs"], "preset": "hose"}
    keep = {"skill": "move_keeping", "direction": [0, 0, -1], "distance_mm": 2, "speed_mm_s": 1}
    task = _task(steps=[BASE["steps"][0], {**keep, "detect": detect}, *BASE["steps"][1:]])
    loaded = parse_task(_text(task))
    assert loaded.model.steps[1].expect is None  # E = A
    assert _findings(task) == []
    lines = list(describe(loaded.model))
    assert "move_keeping" in lines[1]
    assert "E/E1 -> E/E1" in lines[1]
    with pytest.raises(TaskFileError, match="expect"):
        parse_task(_text(_task(steps=[{**keep, "detect": detect, "expect": "N"}])))
    blind = _task(steps=[BASE["steps"][0], keep, *BASE["steps"][1:]])
    ((severity, at, message),) = _findings(blind)  # a press on that nothing watches
    assert (severity, at) == (Severity.WARNING, ("steps", 1))
    assert "no detect: nothing watches the state during the move" in message


def test_an_unknown_or_ambiguous_primitive():
    findings = _findings(_step(0, expect="E/E7"))
    assert findings[0][1] == ("steps", 0, "expect")
    assert "E/E7: no obstacle declares E7 (declared: groove.E1, groove.E2" in findings[0][2]
    assert "declares no obstacle 'box' (groove)" in _findings(_step(0, expect="E/box.E1"))[0][2]
    qualified = _findings(_step(0, expect="E/groove.E9"))[0][2]
    assert "obstacle 'groove' does not declare E9" in qualified
    task = _task()
    task["obstacles"].append(
        {"name": "box", "kind": "box", "primitives": [{"name": "E1", "type": "E"}]}
    )
    (finding,) = _findings(task)[:1]
    assert finding[0] is Severity.WARNING
    assert "E/E1 is any of E/box.E1 or E/groove.E1" in finding[2]
    task["obstacles"].append(copy.deepcopy(task["obstacles"][1]))
    assert any("duplicate obstacle 'box'" in m for _, _, m in _findings(task))


def test_limits_above_the_cells_are_errors(tmp_path):
    cell = load_cell(CELL)  # 0.5 mm per 12 ms: 41.7 mm/s per axis, 100 mm in total
    assert cell.max_speed_mm_s == pytest.approx(41.667, rel=1e-3)
    assert cell.devices == {"robot", "ft", "camera", "control", "vision", "service"}
    assert cell.control is not None
    assert cell.control.max_force_n == 20.0
    findings = _findings(_task(limits={"max_speed_mm_s": 50, "max_travel_mm": 200}), cell)
    assert [(f[1], f[0]) for f in findings] == [
        (("limits", "max_speed_mm_s"), Severity.ERROR),
        (("limits", "max_travel_mm"), Severity.ERROR),
    ]
    assert "above the cell's 41.67 mm/s" in findings[0][2]
    fast = _step(1, speed_mm_s=60, direction=[1, 0, -1])  # 42.4 mm/s along x and z
    control, axis = [f for f in _findings(fast, cell) if f[0] is Severity.ERROR]
    assert control[1] == axis[1] == ("steps", 1, "speed_mm_s")
    assert "60 mm/s is above the cell's [control] max_speed_mm_s 50" in control[2]
    assert "42.43 mm/s along x" in axis[2]
    (finding,) = _findings(_step(1, speed_mm_s=3), CellLimits("cell", devices=frozenset()))[:1]
    assert "ft.M_abs needs the cell's [ft] section" in finding[2]
    turn = {"skill": "rotate", "angle_deg": 50, "speed_deg_s": 6}
    messages = [m for _, _, m in _findings(_task(steps=[*BASE["steps"], turn]), cell)]
    assert any("6 deg/s is above the cell's 4.167" in m for m in messages)
    assert any("50 deg is more than the cell's 45 deg of A" in m for m in messages)
    own = _task(limits={"max_speed_mm_s": 0.5})
    assert "1 mm/s is above limits/max_speed_mm_s 0.5" in _findings(own)[0][2]
    strong = _findings(_task(limits={"max_force_n": 30, "max_moment_nm": 1}), cell)
    assert [(f[1], f[2]) for f in strong] == [
        (("limits", "max_force_n"), "limits/max_force_n: 30 N is above the cell's [control] "
         "max_force_n 20 N"),
    ]  # fmt: skip
    turn_fast = {"skill": "rotate", "angle_deg": 2, "speed_deg_s": 25}
    messages = [m for _, _, m in _findings(_task(steps=[*BASE["steps"], turn_fast]), cell)]
    assert any(
        "25 deg/s is above the cell's [control] max_yaw_speed_deg_s 20" in m for m in messages
    )


_TILT = {"angle_deg": 9, "pivot_mm": [114.6, 0, -43], "speed_deg_s": 0.25}


def test_a_step_moves_straight_or_tilts_about_its_pivot():
    tilting = {"keep": "E/E1", "tilt": _TILT, "detect": _DETECT, "expect": "E/E1 & E/E3"}
    step = parse_task(_text(_task(steps=[BASE["steps"][0], {"skill": "move_until", **tilting}])))
    move = step.model.steps[1].motion()  # type: ignore[union-attr]
    assert isinstance(move, TiltMove)
    assert (move.angle_deg, move.pivot_mm, move.shift_mm) == (9, (114.6, 0, -43), (0, 0, 0))
    assert step.model.steps[1].unit == "deg"  # type: ignore[union-attr]
    both = _text(_step(1, tilt=_TILT))
    ((line, column, message),) = _errors(both)
    assert (line, column) == _at(both, both.index("{", both.index('"move_until"') - 20))
    assert "a step with tilt moves by it: no direction, speed_mm_s, max_travel_mm" in message
    neither = copy.deepcopy(BASE)
    del neither["steps"][0]["direction"]
    assert "a straight move needs direction (or give tilt)" in _errors(_text(neither))[0][2]
    gated = {**tilting, "detect": {**_DETECT, "start_after_mm": 1}}
    wrong = _text(_task(steps=[BASE["steps"][0], {"skill": "move_until", **gated}]))
    assert "a tilt's detection starts after start_after_deg" in _errors(wrong)[0][2]


def test_a_tilt_is_checked_against_the_cells_turn_and_tcp_limits():
    cell = load_cell(CELL)  # 0.05 deg per 12 ms: 4.17 deg/s; 45 deg in total; 50 mm/s

    def messages(**tilt: Any) -> list[str]:
        step = {"skill": "move_until", "keep": "E/E1", "tilt": {**_TILT, **tilt}}
        steps = [BASE["steps"][0], {**step, "detect": _DETECT, "expect": "E/E1 & E/E3"}]
        return [m for _, _, m in _findings(_task(steps=steps), cell)]

    assert messages() == []
    assert any("12 deg/s is above the cell's [control] max_tilt_speed_deg_s 10" in m
               for m in messages(speed_deg_s=12))  # fmt: skip
    assert any("5 deg/s is above the cell's 4.167" in m for m in messages(speed_deg_s=5))
    assert any("50 deg is more than the cell's 45 deg of B" in m for m in messages(angle_deg=50))
    far = messages(pivot_mm=[1000, 0, 0], speed_deg_s=4)  # 70 mm/s round a pivot 1 m away
    assert any("69.8132 mm/s is above the cell's [control] max_speed_mm_s 50" in m for m in far)
    never = _task(steps=[BASE["steps"][0], {
        "skill": "move_until", "keep": "E/E1", "tilt": _TILT, "expect": "E/E1 & E/E3",
        "detect": {**_DETECT, "start_after_deg": 9},
    }])  # fmt: skip
    (finding,) = _findings(never, cell)
    assert finding[1] == ("steps", 1, "detect", "start_after_deg")
    assert "start_after_deg 9 deg is not less than tilt/angle_deg 9 deg" in finding[2]


def test_gating_and_detection_windows_are_warnings():
    gated = _step(0, detect={**_DETECT, "start_after_mm": 10})
    (finding,) = _findings(gated)
    assert finding[0] is Severity.WARNING
    assert finding[1] == ("steps", 0, "detect", "start_after_mm")
    assert "not less than max_travel_mm 10 mm: detection never starts" in finding[2]
    short = _step(0, speed_mm_s=20, max_travel_mm=3)
    assert "never reaches its cruise speed" in _findings(short)[0][2]
    quick = _step(0, speed_mm_s=10, max_travel_mm=10, accel_mm_s2=1000)
    assert "reports nothing before 191 samples" in _findings(quick)[0][2]
    vision = _step(0, detect={"features": ["vision.g"], "preset": "hose"})
    assert "vision.g is in rad" in _findings(vision)[0][2]


def test_the_total_travel_beyond_the_rsi_limit_is_a_warning():
    cell = load_cell(CELL)
    steps = [
        {"skill": "establish_contact", **_DOWN, "max_travel_mm": 60, "expect": "E/E1"},
        {
            "skill": "move_until",
            "keep": "E/E1",
            **_DOWN,
            "max_travel_mm": 60,
            "expect": "E/E1 & E/E2",
        },
    ]
    (finding,) = _findings(_task(steps=steps), cell)
    assert finding[0] is Severity.WARNING
    assert finding[1] == ("steps", 1)
    assert "up to 120 mm from the start pose along z" in finding[2]


# -- dlod check --------------------------------------------------------------------------------


def test_dlod_check_exit_codes_and_messages(tmp_path, capsys):
    good = EXAMPLES / "tasks" / "groove_demo.json"
    assert main(["check", str(good)]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert "ok: cell 'dlod-demo-cell', 3 steps, limits of" in out
    assert "E/E1 -> E/E1 & (E/E2 | E/E3) keeping E/E1" in out

    bad = tmp_path / "bad.json"
    text = _text(_step(1, keep="E/F1", expect="E/F1 & E/F2", speeed=1))
    bad.write_text(text)
    assert main(["check", str(bad)]) == 2
    out, err = capsys.readouterr()
    line, column = _where(text, '"speeed"')
    assert out == ""
    assert f"{bad}:{line}:{column}: error: steps/1: unknown key 'speeed'" in err
    assert err.endswith("dlod check: 1 error: the task must not run\n")

    bad.write_text(_text(_step(1, keep="E/F1", expect="E/F1")))
    assert main(["check", str(bad), "--config", str(CELL)]) == 2
    out, err = capsys.readouterr()
    assert "error: step 2: keep E/groove.F1 does not hold at its start" in err

    warned = tmp_path / "warned.json"
    warned.write_text(_text(_step(0, detect={**_DETECT, "start_after_mm": 10})))
    assert main(["check", str(warned)]) == 0
    out, err = capsys.readouterr()
    assert "warning: step 1 'onto E1': start_after_mm 10 mm" in err
    assert "ok, 1 warning" in out

    missing = _task(cell={"name": "x", "config": "nowhere.toml"})
    bad.write_text(_text(missing))
    assert main(["check", str(bad)]) == 2
    assert "cell/config: no file" in capsys.readouterr().err
    bad_cell = tmp_path / "cell.toml"
    bad_cell.write_text("[robot]\ncycle_ms = -4\n")
    assert main(["check", str(good), "--config", str(bad_cell)]) == 2
    assert "robot.cycle_ms" in capsys.readouterr().err


def test_schema_and_check_import_no_device_library():
    check = (
        "import sys; from dlod.cli import main; "
        f"main(['check', {str(EXAMPLES / 'tasks' / 'retreat.json')!r}]); main(['schema']); "
        "print(sorted(m for m in ('cv2', 'can') if m in sys.modules), file=sys.stderr)"
    )
    done = subprocess.run(
        [sys.executable, "-c", check], capture_output=True, text=True, check=True, timeout=60
    )
    assert done.stderr.strip().endswith("[]")


def test_the_readme_shows_what_dlod_check_prints(capsys, monkeypatch):
    root = EXAMPLES.parent
    readme = (root / "README.md").read_text()
    command = "$ dlod check examples/tasks/hose_into_groove.json\n"
    shown = readme[readme.index(command) + len(command) :].split("```")[0]
    monkeypatch.chdir(root)
    assert main(["check", "examples/tasks/hose_into_groove.json"]) == 0
    printed = capsys.readouterr()
    assert printed.err + printed.out == shown  # the findings first, then the summary


def test_step_names_are_unique_and_any_text():
    (finding,) = _findings(_step(1, name="onto E1"))
    assert finding[1] == ("steps", 1, "name")
    assert "step 2 'onto E1': step 1 has the same name" in finding[2]
    (finding,) = _findings(_step(0, name="{a} {0}", expect="E/E9"))
    assert finding[2].startswith("step 1 '{a} {0}': expect: E/E9: no obstacle declares E9")


def test_the_derived_preset_is_for_the_f_t_features_of_a_material_the_table_knows():
    derived = {"features": ["ft.M_abs", "ft.F_abs"], "preset": "derived"}
    assert _findings(_step(0, detect=derived)) == []
    ruler = _task(workpiece={"material": "ruler", "length_mm": 500, "section_mm": [18, 0.5]})
    ruler["steps"][0]["detect"] = derived
    (finding,) = [f for f in _findings(ruler) if f[0] is Severity.ERROR]
    assert finding[1] == ("steps", 0, "detect", "preset")
    assert "no derived F/T detection for a ruler (only wire, hose)" in finding[2]
    on_vision = _step(0, detect={"features": ["vision.g"], "preset": "derived"})
    (finding,) = _findings(on_vision)
    assert "the derived detection watches ['ft.F_abs', 'ft.M_abs'], not ['vision.g']" in finding[2]
