"""``dlod run`` and ``dlod demo`` on the simulated cell: a task runs and is recorded; a bad task
file is a located error and moves nothing."""

from __future__ import annotations

import base64
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from dlod.cli import DEMO_TASK, main
from dlod.record.plot import contacts_label
from dlod.record.reader import read_recording
from dlod.record.schema import EVENTS, POSE, STATE, TRUTH, WRENCH, feature_topic
from tests.foxglove import validate_recording

ROOT = Path(__file__).parents[1]
RETREAT = ROOT / "examples" / "tasks" / "retreat.json"
GROOVE_TASK = ROOT / "examples" / "tasks" / "hose_into_groove.json"


def test_a_task_runs_on_the_simulated_cell_and_everything_is_recorded(tmp_path, capsys):
    record = tmp_path / "run.mcap"
    assert main(["run", str(RETREAT), "--sim", "--record", str(record)]) == 0
    out = capsys.readouterr().out
    assert "2 steps on arch-off-ceiling" in out
    assert "task succeeded" in out
    assert "control loop: " in out
    recording = read_recording(record)
    assert recording.complete
    states = [m.data["contact_state"] for m in recording.of(STATE)]
    assert states == ["E/F", "N"]  # each step's end, recognised
    truth = [m.data["state"] for m in recording.of(TRUTH)]
    assert truth[0] == "N"
    assert "E/F" in truth
    assert truth[-1] == "N"
    assert len(recording.of(feature_topic("ft.M_abs"))) > 500  # every tick's sample
    assert recording.of(EVENTS)
    assert "dlod.detectors" in recording.metadata
    first = recording.of(WRENCH)[0].data
    assert first["raw"]["fz_n"] < -1.0  # the tool's and the hose's weight on the sensor
    assert abs(first["tared"]["fz_n"]) < 0.5  # tared away at the start
    assert all(m.data["actual"] is None for m in recording.of(POSE))  # no RIst in the sim


def _task_with(tmp_path: Path, text: str) -> Path:
    """The task beside a copy of the cell file it names (``../cell.toml``)."""
    (tmp_path / "cell.toml").write_text((ROOT / "examples" / "cell.toml").read_text())
    (tmp_path / "tasks").mkdir(exist_ok=True)
    path = tmp_path / "tasks" / "task.json"
    path.write_text(text)
    return path


SPEED_LINE = 1 + RETREAT.read_text().splitlines().index('      "speed_mm_s": 1,')


@pytest.mark.parametrize(
    ("edit", "located"),
    [
        (lambda t: t.replace('"speed_mm_s": 1,', '"speed_mm_s": 1,,', 1), f":{SPEED_LINE}:"),
        (lambda t: t.replace('"speed_mm_s": 1,', '"speed_mm_s": -1,', 1), "speed_mm_s"),
        (lambda t: t.replace('"expect": "E/ceiling.F1"', '"expect": "E/ceiling.F9"', 1), "F9"),
        (lambda t: t.replace('"skill": "retreat"', '"skill": "teleport"', 1), "teleport"),
    ],
)
def test_a_bad_task_file_is_a_located_error_and_nothing_is_opened(tmp_path, capsys, edit, located):
    path = _task_with(tmp_path, edit(RETREAT.read_text()))
    record = tmp_path / "run.mcap"
    assert main(["run", str(path), "--sim", "--record", str(record)]) == 2
    err = capsys.readouterr().err
    assert f"{path}:" in err
    assert located in err
    assert "the task was not run: nothing moved" in err
    assert not record.exists()  # nothing opened, not even the recording


def test_run_needs_a_cell(tmp_path, capsys):
    task = json.loads(RETREAT.read_text())
    del task["cell"]["config"]
    path = _task_with(tmp_path, json.dumps(task))
    assert main(["run", str(path)]) == 2
    assert "give --config CELL.toml (or --sim)" in capsys.readouterr().err
    task["cell"]["simulation"] = "no-such-cell"
    path.write_text(json.dumps(task))
    assert main(["run", str(path), "--sim"]) == 2
    assert "no simulated cell 'no-such-cell'" in capsys.readouterr().err
    assert main(["run", str(RETREAT), "--sim", "--realtime"]) == 2  # simulated time: no drivers
    assert "--realtime is for a cell's drivers (--config), not --sim" in capsys.readouterr().err


def test_the_demo_writes_a_recording_and_a_plot(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--task", str(RETREAT), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "task succeeded" in printed
    assert f"plot: {out / 'demo.png'}" in printed
    assert read_recording(out / "demo.mcap").complete
    assert (out / "demo.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_plots_truth_band_names_each_contact_with_its_type():
    assert contacts_label(["E/groove.F1", "V/groove.F2"]) == "E/F1 & V/F2"
    assert contacts_label(["E/groove.F1", "E/groove.F2"]) == "E/F1 & E/F2"  # not the same
    assert contacts_label(["V/F"]) == "V/F"
    assert contacts_label([]) == "N"


def test_the_demo_says_where_its_task_is(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # not the repository: the default task is not here
    assert main(["demo"]) == 2
    assert "run dlod demo in the repository, or give --task" in capsys.readouterr().err


def test_the_readme_main_job_is_the_demo_of_the_papers_groove_task():
    readme = (ROOT / "README.md").read_text()
    command = readme.split("<!-- main-command -->")[1].split("```")[1]
    assert command.strip().endswith(".venv/bin/dlod demo")
    # the default task, run from the repository as the README's command does: the one
    # tests/test_groove_task.py runs to its end (a minute) and checks against the ground truth;
    # the demo's own path (the run, the recording, the plot) is the test above's
    assert ROOT / DEMO_TASK == GROOVE_TASK


def test_a_run_watching_vision_records_the_frames_as_jpeg(tmp_path, capsys):
    task = json.loads((ROOT / "examples" / "tasks" / "establish_contact.json").read_text())
    slope = {"k": 10, "eps_search": 4, "sigma_max": 2.0, "maxdev_max": 6, "dm_ratio_min": 0.5}
    task["steps"][0]["detect"] = {"features": ["vision.p_v"], "slope": slope | {"dm_min": 0.02}}
    task["steps"][0]["max_travel_mm"] = 3
    record = tmp_path / "run.mcap"
    main(["run", str(_task_with(tmp_path, json.dumps(task))), "--sim", "--record", str(record)])
    recording = read_recording(record)
    frames = recording.of("/camera/jpeg")
    assert recording.topics["/camera/jpeg"].schema_name == "foxglove.CompressedImage"
    samples = len(recording.of(feature_topic("vision.p_v")))
    assert abs(len(frames) - samples) <= 1  # a frame per sample (and the one at t = 0)
    counts = validate_recording(record)  # as Foxglove reads it
    assert counts["/camera/jpeg"] == len(frames)
    assert counts["/log"] >= 1
    image = cv2.imdecode(np.frombuffer(base64.b64decode(frames[0].data["data"]), np.uint8), 1)
    assert image is not None
    assert image.shape == (480, 640, 3)
