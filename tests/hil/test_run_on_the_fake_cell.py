"""Hardware in the loop: ``dlod run --config`` against ``python -m fakes.cell`` in real time,
over the real protocols (RSI over UDP, NETCANOEM behind a socketcand hub), both in their own
processes. The fake cell's ground truth (``--truth``) confirms what the run recognised.

dlod runs with ``--realtime``, as on a cell PC; the fake cell's physics above it and the cell's
threads below it (``fakes/priority.py``): the fakes and dlod take 1.5 of this 2-core machine's
cores (the physics alone 0.6 to 0.85). At the usual priority dlod's loop waited up to 90 ms for
a core (``ft_max_age_s`` tripped in 3 of 14 blind moves) and the physics fell up to 0.5 s behind
the wall clock (README, "Running a task"). Where SCHED_FIFO is refused, dlod and the cell warn
and the tests run at the usual priority."""

from __future__ import annotations

import base64
import json
import os
import re
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest

from dlod.record.reader import read_recording
from dlod.record.schema import CAMERA, LOG, POSE, STATE, WRENCH
from tests.foxglove import validate_recording

ROOT = Path(__file__).parents[2]
EXAMPLE_TASK = ROOT / "examples" / "tasks" / "establish_contact.json"
CELL_FILE = ROOT / "examples" / "cell-fake.toml"
RUN_TIMEOUT_S = 120.0
CELL_PRIORITY = 45  # SCHED_FIFO of the fake cell's threads; below dlod --realtime's 50
PHYSICS_PRIORITY = 60  # of its physics, above everything


def free_port(kind: int = socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def cell_file(tmp_path: Path, rsi_port: int, can_port: int) -> Path:
    """examples/cell-fake.toml with this test's ports."""
    text = CELL_FILE.read_text()
    text = text.replace("listen_port = 49152", f"listen_port = {rsi_port}")
    text = text.replace("port = 29536", f"port = {can_port}")
    path = tmp_path / "cell.toml"
    path.write_text(text)
    return path


def cell_log(truth: Path) -> Path:
    """Where :func:`fake_cell` writes the cell's log (its warnings: a refused priority, the
    physics behind the wall clock, the robot falling behind), beside ``truth``."""
    return truth.with_name("cell.log")


def fake_cell(
    scenario: str,
    rsi_port: int,
    can_port: int,
    truth: Path,
    faults: str = "",
    camera_args: tuple[str, ...] | list[str] = ("--camera-port", "-1"),
) -> Iterator[subprocess.Popen[str]]:
    command = [
        sys.executable, "-m", "fakes.cell", "--scenario", scenario,
        "--rsi", f"127.0.0.1:{rsi_port}", "--can", f"socketcand:127.0.0.1:{can_port}",
        *camera_args, "--truth", str(truth), "--priority", str(CELL_PRIORITY),
        "--physics-priority", str(PHYSICS_PRIORITY),
    ]  # fmt: skip
    if faults:
        command += ["--faults", faults]
    with cell_log(truth).open("w") as log:  # the child holds its own copy of the descriptor
        cell = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=log, text=True, cwd=ROOT)
    try:
        assert cell.stdout is not None
        line = cell.stdout.readline()  # "rsi: robot sends to ...": the cell is up
        assert line.startswith("rsi:"), line
        yield cell
    finally:
        cell.terminate()
        cell.wait(10)
        if cell.stdout is not None:
            cell.stdout.close()


def dlod_run(
    task: Path, config: Path, record: Path, timeout_s: float = RUN_TIMEOUT_S
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [
            sys.executable,
            *("-m", "dlod", "run", str(task), "--realtime"),
            *("--config", str(config), "--record", str(record)),
        ],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        cwd=ROOT,
        env=os.environ | {"PYTHONUNBUFFERED": "1"},
    )


def truth_states(path: Path) -> list[str]:
    return [json.loads(line)["state"] for line in path.read_text().splitlines()]


@pytest.fixture
def ports() -> tuple[int, int]:
    return free_port(socket.SOCK_DGRAM), free_port()


def test_the_example_task_succeeds_on_the_fake_cell_and_the_truth_confirms_it(tmp_path, ports):
    rsi, can = ports
    truth, record = tmp_path / "truth.jsonl", tmp_path / "run.mcap"
    for _ in fake_cell("arch-onto-ceiling", rsi, can, truth):
        done = dlod_run(EXAMPLE_TASK, cell_file(tmp_path, rsi, can), record)
        time.sleep(0.5)  # the cell writes its last truth line
    assert done.returncode == 0, done.stdout + done.stderr + cell_log(truth).read_text()
    assert "task succeeded" in done.stdout
    assert re.search(r"ok +1 establish_contact .*N -> E/F: E/F", done.stdout)
    assert truth_states(truth)[-1] == "E/F"  # the simulated hose does touch the face
    recording = read_recording(record)
    assert recording.complete
    (ended,) = recording.of(STATE)
    assert ended.data["contact_state"] == "E/F"
    assert ended.data["motion"] == "stopped"
    poses = [m.data for m in recording.of(POSE)]
    actual = [p["actual"]["z_mm"] for p in poses if p["actual"] is not None]
    commanded = [p["commanded"]["z_mm"] for p in poses if p["actual"] is not None]
    assert len(actual) > 0.9 * len(poses)  # the fake robot's RIst, every tick once it sends
    moved_mm, told_mm = actual[-1] - actual[0], commanded[-1] - commanded[0]
    assert told_mm > 1.0  # up against the ceiling
    assert moved_mm == pytest.approx(told_mm, abs=0.5)  # the robot went where it was told
    wrenches = [m.data for m in recording.of(WRENCH)]
    assert wrenches[0]["raw"] != wrenches[0]["tared"]  # the board's offsets and the tool's weight


# away from the face, detecting only from 20 mm: after the faults at 9 s (or SIGTERM at 4 s), so
# that no false alarm on the noise of free motion ends the move first (in CI one did, at 6 s:
# "M_abs=(0,0,0,-1) fits none" in state N)
DOWN = {
    "direction": [0, 0, -1],
    "max_travel_mm": 25,
    "timeout_s": 60,
    "detect": {"features": ["ft.M_abs"], "preset": "derived", "start_after_mm": 20},
}
BLIND_UP = {"detect": {"features": ["ft.M_abs"], "preset": "derived", "start_after_mm": 7.9}}


@pytest.mark.parametrize(
    ("fault", "faults", "step", "limits", "limit"),
    [
        ("the F/T sensor goes silent", "ft.silent@9", DOWN, "", "ft_max_age_s"),
        ("the robot stops sending", "drop@750:*", DOWN, "", "robot_max_age_s"),
        # |M| of the press passes 2e-3 N·m about 2 mm after contact; free, it stays below 1e-4
        # (a force limit cannot show this: the board's force noise, 0.26 N, is above the press)
        ("the arch presses too hard", "", BLIND_UP, "max_moment_nm = 0.002", "max_moment_nm"),
    ],
    ids=lambda value: value if isinstance(value, str) and " " in value else "",
)
def test_a_fault_during_a_move_stops_it_with_a_clear_report_and_a_complete_recording(
    tmp_path, ports, fault, faults, step, limits, limit
):
    rsi, can = ports
    task = json.loads(EXAMPLE_TASK.read_text())
    task["steps"][0].update(step)
    task["cell"]["config"] = None
    task_path = tmp_path / "faulty.json"
    task_path.write_text(json.dumps(task))
    config = cell_file(tmp_path, rsi, can)
    if limits:
        config.write_text(config.read_text().replace("max_moment_nm = 0.5", limits))
    truth, record = tmp_path / "truth.jsonl", tmp_path / "run.mcap"
    for _ in fake_cell("arch-onto-ceiling", rsi, can, truth, faults=faults):
        done = dlod_run(task_path, config, record)
    assert done.returncode == 1, done.stdout + done.stderr
    # each fault comes a second or more into the move: the step's time counts up to the stop
    assert re.search(r"FAIL 1 establish_contact .* \| [1-9]\d*\.\d s \| safety stop", done.stdout)
    assert f"safety stop: {limit}" in done.stdout
    assert "task FAILED" in done.stdout
    recording = read_recording(record)
    assert recording.complete  # closed cleanly after the stop
    logs = [m.data["message"] for m in recording.of(LOG)]
    assert any(limit in text for text in logs)
    assert recording.of(STATE)[-1].data["motion"] == "fault"


def test_sigterm_stops_the_robot_with_a_ramp_and_closes_the_recording(tmp_path, ports):
    rsi, can = ports
    task = json.loads(EXAMPLE_TASK.read_text())
    task["steps"][0].update(DOWN)
    task["cell"]["config"] = None
    task_path = tmp_path / "down.json"
    task_path.write_text(json.dumps(task))
    truth, record = tmp_path / "truth.jsonl", tmp_path / "run.mcap"
    command = [sys.executable, "-m", "dlod", "run", str(task_path), "--realtime"]
    command += ["--config", str(cell_file(tmp_path, rsi, can)), "--record", str(record)]
    for _ in fake_cell("arch-onto-ceiling", rsi, can, truth):
        run = subprocess.Popen(
            command,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
            env=os.environ | {"PYTHONUNBUFFERED": "1"},
        )
        assert run.stdout is not None
        assert "1 steps on" in run.stdout.readline()  # the devices are opening
        time.sleep(4.0)  # opened, tared, moving
        run.terminate()
        out, err = run.communicate(timeout=30)
    assert run.returncode == 130, out + err
    assert "interrupted: the robot was stopped with a ramp" in out
    recording = read_recording(record)
    assert recording.complete
    assert any("interrupted" in m.data["message"] for m in recording.of(LOG))
    poses = recording.of(POSE)
    z = np.array([m.data["commanded"]["z_mm"] for m in poses])
    t = np.array([m.data["stamp_s"] for m in poses])
    # over 0.1 s (8 robot cycles): a tick sees 0, 1 or 2 of the 12 ms cycles, more when late
    speeds = np.abs(z[10:] - z[:-10]) / (t[10:] - t[:-10])
    moving = np.flatnonzero(speeds > 0.5)
    cruise, last = moving[len(moving) // 2], moving[-1]
    assert speeds[cruise] == pytest.approx(1.0, abs=0.15)  # 1 mm/s down
    assert speeds[cruise:].max() < 1.2  # no jump on the way to standstill
    # the ramp (500 mm/s² from 1 mm/s) takes 2 ms, within a robot cycle, and the recording ends
    # a tick after it: its poses cannot show the ramp (the last 0.1 s window is cruise as much
    # as any other, and comparing it with one was a coin toss); they show that it ends smoothly
    assert abs(z[-1] - z[-2]) <= 0.0121  # no more than one cycle's step at 1 mm/s at the end
    assert last > cruise


def test_the_vision_worker_sees_the_fake_cells_camera_against_its_empty_cell(tmp_path, ports):
    rsi, can = ports
    camera = free_port()
    config = cell_file(tmp_path, rsi, can)
    config.write_text(config.read_text().replace("127.0.0.1:8081", f"127.0.0.1:{camera}"))
    task = json.loads(EXAMPLE_TASK.read_text())
    slope = {"k": 10, "eps_search": 4, "sigma_max": 2.0, "maxdev_max": 6, "dm_ratio_min": 0.5}
    task["steps"][0].update(max_travel_mm=2, detect={"features": ["vision.p_v"], "slope": slope})
    task["steps"][0]["detect"]["slope"]["dm_min"] = 0.02
    task["cell"]["config"] = None
    task_path = tmp_path / "seen.json"
    task_path.write_text(json.dumps(task))
    truth, record = tmp_path / "truth.jsonl", tmp_path / "run.mcap"
    extra = ["--camera-port", str(camera), "--reference", str(tmp_path / "empty-cell.png")]
    for _ in fake_cell("arch-onto-ceiling", rsi, can, truth, camera_args=extra):
        done = dlod_run(task_path, config, record)
    assert done.returncode in (0, 1), done.stdout + done.stderr  # ran to its end
    recording = read_recording(record)
    samples = recording.of("/features/vision.p_v")
    valid = [m for m in samples if m.data["valid"]]
    span_s = samples[-1].data["stamp_s"] - samples[0].data["stamp_s"]
    stamps = np.array([m.data["stamp_s"] for m in samples])
    assert np.all(np.diff(stamps) > 0)  # each sample a frame of its own, in capture order
    # a stream, most of the 25 frames a second; how many the fake camera renders in time on a
    # loaded machine varies (in CI 0.72 of them), the worker's own rate is bench/vision_bench.py
    assert len(samples) >= 0.5 * span_s * 25
    assert len(valid) >= 0.8 * len(samples)  # one hose, found against the empty cell
    frames = recording.of(CAMERA)  # the worker's JPEG, the newest at each control tick
    ticks = [m.log_time_ns for m in recording.of(POSE)]
    while_ticking = [m for m in samples if ticks[0] <= m.log_time_ns <= ticks[-1]]
    assert len(frames) >= 0.9 * len(while_ticking)
    assert {m.log_time_ns for m in frames} <= {m.log_time_ns for m in samples}  # capture stamps
    image = cv2.imdecode(np.frombuffer(base64.b64decode(frames[-1].data["data"]), np.uint8), 1)
    assert image is not None
    assert image.shape == (480, 640, 3)
    assert validate_recording(record)[CAMERA] == len(frames)  # as Foxglove reads it
