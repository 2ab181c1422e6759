"""Vision and F/T evidence combined, on the simulated cell with its camera (in simulated time).

The hose's arch is raised against a face (N -> E/F). The camera's free-end height ``vision.p_v``
changes its slope before the contact (the arch's own motion) and at it; the wrist sensor's |M|
only at it. With ``combine = either`` the early vision change decides, before the hose touches
anything: a false transition (V/F while the truth is N), and the step fails. With ``both`` the
early vision change finds no F/T change within the pair window and is dropped: no false
transition. At the contact both sensors report, but the camera's change there, p = (0,0,1,1),
is not Table 2's N -> E/F (whose p has b = ±1), so ``both`` finds the evidence inconsistent and
stops the move as unexpected, with the hose on the face: the safe end, not a recognition. The
vision slope parameters (px) were picked by hand for this scenario; Table 2 has not been
measured against the fake camera (``docs/recognition.md``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from dlod.cli import main

ROOT = Path(__file__).parents[1]
SLOPE_PX = {"k": 10, "eps_search": 4, "sigma_max": 2.0, "maxdev_max": 6, "dm_ratio_min": 0.5}


def task(combine: str) -> dict[str, Any]:
    found: dict[str, Any] = json.loads(
        (ROOT / "examples" / "tasks" / "establish_contact.json").read_text()
    )
    found["cell"]["config"] = None
    found["steps"][0]["detect"] = {
        "features": ["ft.M_abs", "ft.F_abs", "vision.p_v"],
        "preset": "derived",  # the F/T features'; slope for vision.p_v, in px per frame
        "slope": SLOPE_PX | {"dm_min": 0.02},
        "combine": combine,
        "window_s": 0.3,
    }
    return found


def test_either_takes_the_cameras_early_change_for_a_false_transition(tmp_path, capsys):
    line = _run(tmp_path, capsys, "either")
    assert line.startswith("FAIL 1")
    assert "N -> E/F: V/F | truth N (not V/F)" in line  # recognised before any contact
    assert "vision@" in line


def test_both_drops_the_early_change_and_stops_where_the_camera_disagrees(tmp_path, capsys):
    line = _run(tmp_path, capsys, "both")
    assert line.startswith("FAIL 1")
    assert "N -> E/F: - | truth E/block.F5 |" in line  # nothing recognised, on the face
    assert "unexpected: unexpected from N; vision@" in line
    assert "p=(0,0,1,1) fits none" in line


def _run(tmp_path: Path, capsys: pytest.CaptureFixture[str], combine: str) -> str:
    path = tmp_path / f"{combine}.json"
    path.write_text(json.dumps(task(combine)))
    assert main(["run", str(path), "--sim"]) == 1
    return next(s for s in capsys.readouterr().out.splitlines() if s.startswith("FAIL 1"))
