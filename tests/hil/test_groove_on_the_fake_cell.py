"""Hardware in the loop: the paper's groove task, ``examples/tasks/hose_into_groove.json``, run by
``dlod run --config examples/cell-fake.toml`` against ``python -m fakes.cell --scenario
groove-insertion-tilt`` in real time, over RSI on UDP and NETCANOEM behind a socketcand hub
(2.5 minutes). The fake cell's ground truth (``--truth``, stamped on the monotonic clock the
recording uses) confirms the state after every step.

Marked ``long_hil`` and run with ``--long-hil``, not in CI. Its last step finds the end lying
down on F2 by a 2.5 % bend in |M|'s slope. Where the fake cell's physics falls behind the wall
clock (the cell warns ``physics ... behind the wall clock``) the sensor sees a world that slows
down and catches up, a bend of that size; with the physics above everything else
(``fakes/priority.py``) it keeps pace on a 2-core machine. What is left are the task's margins
against the real protocols' noise: a bend about a second before F2 (``L(0,1,1,-1)``, dm_ratio
-0.03 to -0.04, against a Δm_ratio_min of 0.02) stopped step 7 in 4 of 17 runs, and the slide
off E1 can end after the 3 mm step 5 skips (README, hardware in the loop).
"""

from __future__ import annotations

import bisect
import json
import re
import time
from pathlib import Path

import pytest

from dlod.record.reader import read_recording
from dlod.record.schema import STATE
from tests.hil.test_run_on_the_fake_cell import (
    ROOT,
    cell_file,
    cell_log,
    dlod_run,
    fake_cell,
    ports,
)
from tests.test_groove_task import BOTH, E1, ON_F1, ON_F2

TASK = ROOT / "examples" / "tasks" / "hose_into_groove.json"
TASK_TIMEOUT_S = 240.0  # 130 s of moves, the devices' opening and the tare

__all__ = ["ports"]  # the fixture, used by name


def truth_at(lines: list[dict[str, object]], monotonic_s: float) -> str:
    """The fake cell's contacts at ``monotonic_s``, as ``GroundTruth.text()`` writes them."""
    stamps = [float(str(line["monotonic_s"])) for line in lines[1:]]  # the first: t = 0
    line = lines[bisect.bisect_right(stamps, monotonic_s)]
    contacts = line["contacts"]
    assert isinstance(contacts, list)
    return " & ".join(sorted(contacts)) or "N"


@pytest.mark.long_hil
def test_the_groove_task_succeeds_over_the_real_protocols_and_the_truth_confirms_each_step(
    tmp_path: Path, ports: tuple[int, int]
) -> None:
    rsi, can = ports
    truth, record = tmp_path / "truth.jsonl", tmp_path / "run.mcap"
    for _ in fake_cell("groove-insertion-tilt", rsi, can, truth):
        done = dlod_run(TASK, cell_file(tmp_path, rsi, can), record, timeout_s=TASK_TIMEOUT_S)
        time.sleep(0.5)  # the cell writes its last truth line
    assert done.returncode == 0, done.stdout + done.stderr + cell_log(truth).read_text()
    assert "task succeeded" in done.stdout
    report = done.stdout[done.stdout.rindex("report:") :]
    assert len(re.findall(r"^ok +\d ", report, flags=re.MULTILINE)) == 7, report
    assert re.search(r"ok +7 move_until .*N -> E/F: E/F", report)  # F2, while F1 is kept
    lines = [json.loads(line) for line in truth.read_text().splitlines()]
    ends = [message.data["stamp_s"] for message in read_recording(record).of(STATE)]
    assert len(ends) == 7  # one state a step, at its end
    assert [truth_at(lines, end_s) for end_s in ends] == [E1, E1, BOTH, BOTH, ON_F1, ON_F1, ON_F2]
