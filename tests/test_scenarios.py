"""Every scenario gives its expected ground-truth sequence; the command line writes its files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

from dlod.contact import TABLE_2, Contact
from fakes.plant.truth import GroundTruth
from fakes.scenarios.catalog import UNPRODUCIBLE, scenarios
from fakes.scenarios.scenario import ScenarioRun, rest, run

SCENARIOS = scenarios()
ROWS = {"->".join(state.value for state in row.path) for row in TABLE_2.rows}


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_scenario_gives_its_sequence(name):
    scenario = SCENARIOS[name]
    result = run(scenario)
    if scenario.row == "task":
        assert result.follows(scenario.expected)
    else:
        assert tuple(result.settled_sequence()) == scenario.expected


def test_every_table_2_row_is_produced_or_explained():
    produced = {s.row for s in SCENARIOS.values()}
    explained = {u.row for u in UNPRODUCIBLE}
    assert produced | explained >= ROWS
    assert not produced & explained
    assert all(u.reason for u in UNPRODUCIBLE)


def test_every_row_scenario_expects_its_row():
    for scenario in SCENARIOS.values():
        if scenario.row != "task":
            states = tuple(scenario.row.split("->"))
            assert scenario.expected[-len(states) :] == states
            assert scenario.expected[0] == "N"


def _run_through(*sets: str) -> ScenarioRun:
    """A run whose contacts were these sets (comma-separated contacts), 0.1 s each."""
    changes = [
        (0.1 * k, GroundTruth(frozenset(Contact.parse(c) for c in text.split(",") if c)))
        for k, text in enumerate(sets)
    ]
    wrench = np.zeros((1, 7))
    wrench[0, 0] = 0.1 * len(sets)
    return ScenarioRun(SCENARIOS["end-onto-face"], wrench, changes)


PAPER_TASK = ("N", "E/E1", "E/E1 & (E/E2 | E/E3)", "E/F1", "E/F1 & E/F2")


def test_follows_splits_nested_expressions():
    run_ = _run_through("", "E/E1", "E/E1,E/E2", "E/F1", "E/F1,E/F2")
    assert run_.follows(PAPER_TASK)
    assert _run_through("", "E/E1", "E/E1,E/E3", "E/E1,E/E3", "E/F1", "E/F1,E/F2").follows(
        PAPER_TASK
    )


def test_follows_refuses_a_missing_or_foreign_step():
    assert not _run_through("", "E/E1", "E/F1", "E/F1,E/F2").follows(PAPER_TASK)
    assert not _run_through("", "E/E1", "E/E1,E/E2", "E/E3", "E/F1", "E/F1,E/F2").follows(
        PAPER_TASK
    )
    assert not _run_through("E/E1", "E/E1,E/E2", "E/F1", "E/F1,E/F2").follows(PAPER_TASK)
    assert not _run_through("", "E/E1", "E/E1,E/E2").follows(PAPER_TASK)


def test_short_states_are_left_out_of_the_settled_sets():
    changes = [
        (0.0, GroundTruth(frozenset())),
        (1.0, GroundTruth(frozenset({Contact.parse("V/F")}))),
    ]
    changes.insert(1, (0.98, GroundTruth(frozenset({Contact.parse("V/E")}))))
    wrench = np.array([[2.0, 0, 0, 0, 0, 0, 0]])
    result = ScenarioRun(SCENARIOS["end-onto-face"], wrench, changes)
    assert result.settled_sequence() == ["N", "V/F"]


def test_the_readme_describes_every_scenario():
    readme = (Path(__file__).parents[1] / "fakes" / "README.md").read_text()
    for scenario in SCENARIOS.values():
        assert f"| `{scenario.name}` | {scenario.row} |" in readme


def test_the_cached_rest_is_the_computed_one(tmp_path, monkeypatch):
    scenario = SCENARIOS["end-onto-face"]
    monkeypatch.setenv("DLOD_CACHE", str(tmp_path))
    rest.cache_clear()
    computed = rest(scenario.material, scenario.pitch_deg)
    (saved,) = tmp_path.glob("rest-*.npz")
    rest.cache_clear()
    loaded = rest(scenario.material, scenario.pitch_deg)
    rest.cache_clear()
    assert np.array_equal(computed.state, loaded.state)
    assert np.array_equal(computed.points_w_m, loaded.points_w_m)
    assert saved.stat().st_size > 0


def _cli(*args: str, cwd: Path) -> str:
    done = subprocess.run(
        [sys.executable, "-m", "fakes.scenarios", *args],
        capture_output=True,
        text=True,
        check=True,
        cwd=cwd,
        timeout=600,
    )
    return done.stdout


def test_list_prints_name_row_material_and_obstacle(tmp_path):
    lines = [line for line in _cli("list", cwd=tmp_path).splitlines() if not line.startswith("#")]
    assert len(lines) == len(SCENARIOS)
    for line in lines:
        name, row, material, obstacles = line.split()
        scenario = SCENARIOS[name]
        assert row == scenario.row
        assert material == scenario.material.name
        assert obstacles == scenario.obstacle_names


def test_run_writes_truth_wrench_and_frames(tmp_path):
    out = tmp_path / "out"
    _cli("run", "end-off-face", "--out", str(out), "--fast", "--frames", cwd=tmp_path)
    truth = [json.loads(line) for line in (out / "truth.jsonl").read_text().splitlines()]
    assert truth[0]["state"] == "N"
    assert "V/F" in {t["state"] for t in truth}
    assert all(Contact.parse(c).body == "box" for t in truth for c in t["contacts"])
    assert np.all(np.diff([t["t"] for t in truth]) > 0)
    wrench = np.load(out / "wrench.npy")
    assert wrench.shape[1] == 7
    assert np.allclose(np.diff(wrench[:, 0]), 0.001)
    assert np.all(np.isfinite(wrench))
    assert wrench[0, 3] < 0  # the weight pulls the sensor down
    frames = [
        json.loads(line) for line in (out / "frames" / "frames.jsonl").read_text().splitlines()
    ]
    assert len(frames) == pytest.approx(wrench[-1, 0] / 0.04, abs=2)
    first = frames[0]
    assert (out / "frames" / first["frame"]).exists()
    assert (out / "frames" / first["mask"]).exists()
    assert (out / "frames" / "reference.png").exists()


def test_run_refuses_an_unknown_name(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "fakes.scenarios", "run", "no-such", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=600,
    )
    assert done.returncode == 2
    assert "no-such" in done.stderr
