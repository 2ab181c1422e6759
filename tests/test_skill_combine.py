"""Vision and F/T evidence combined, on the simulated cell with its camera (in simulated time).

The hose's arch is raised against a face (N -> E/F). The camera's free-end height ``vision.p_v``
changes its slope twice before the contact (the arch's own motion), and once at it; the wrist
sensor's |M| only at it. With ``combine = either`` the first vision change decides, before the
hose touches anything: a false transition. With ``both`` the early vision changes find no F/T
change within the pair window and are dropped; the contact, seen by both, is recognised."""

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


@pytest.mark.parametrize(("combine", "truth"), [("either", "N"), ("both", "E/block.F5")])
def test_both_sensors_must_agree_to_keep_the_arch_from_a_false_transition(
    tmp_path, capsys, combine, truth
):
    path = tmp_path / f"{combine}.json"
    path.write_text(json.dumps(task(combine)))
    assert main(["run", str(path), "--sim"]) == 0  # E/F recognised either way
    line = next(s for s in capsys.readouterr().out.splitlines() if s.startswith("ok   1"))
    assert "N -> E/F: E/F" in line
    assert f"| truth {truth} |" in line  # the simulation's contacts when the move had stopped
