"""``dlod probe camera`` end to end: the fake camera in process and in a subprocess, snapshots."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import pytest

from dlod.cli import main
from tests.test_camera_driver import free_port, record, served


@pytest.fixture(scope="module")
def renderer():
    from fakes.camera import Renderer
    from fakes.camera.demo import demo_camera

    return Renderer(demo_camera())


def test_json_lines_each_second_and_a_snapshot(renderer, tmp_path, capsys, no_leaks):
    snapshot = tmp_path / "frame.png"
    with served(renderer) as server:
        url = server.url
        argv = ["probe", "camera", "--source", url, "--seconds", "2.2", "--json"]
        status = main([*argv, "--snapshot", str(snapshot)])
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert status == 0
    assert [line["t_s"] for line in lines[:-1]] == [1.0, 2.0]
    final = lines[-1]
    assert final["final"] is True
    assert final["source"] == url
    assert final["seen"] >= 40  # 25 Hz for 2.2 s, every frame taken
    assert final["dropped"] <= 2
    assert final["mean_rate_hz"] == pytest.approx(25, abs=3)
    assert final["interval_ms"]["p50_ms"] == pytest.approx(40, abs=5)
    assert (final["width_px"], final["height_px"], final["fourcc"]) == (640, 480, "MJPG")
    assert final["snapshot"] == str(snapshot)
    image = cv2.imread(str(snapshot))
    assert image is not None
    assert image.shape == (480, 640, 3)


def test_text_from_a_cell_file_with_a_format_flag(renderer, tmp_path, capsys, no_leaks):
    with served(renderer) as server:
        url = server.url
        cell = tmp_path / "cell.toml"
        cell.write_text(f'[camera]\nsource = "{url}"\nmax_frame_age_s = 0.3\n')
        status = main(["probe", "camera", "--config", str(cell), "--seconds", "1.1", "--fps", "25"])
    out = capsys.readouterr().out
    assert status == 0
    assert "  1.0 s " in out
    assert f"camera {url}: 640x480 MJPG, 25.0 Hz reported, streaming" in out
    assert "reconnects 0, open failures 0, read failures 0, stale 0" in out


def test_a_recording_ends_the_probe_early(tmp_path, capsys, no_leaks):
    path = record(tmp_path / "run.avi", frames=10, fps=50.0)
    status = main(["probe", "camera", "--source", str(path), "--seconds", "5", "--json"])
    final = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert status == 0
    assert final["seen"] == 10
    assert final["state"] == "ended"
    assert final["t_s"] < 2.5  # it stopped at the end, not after --seconds 5
    assert final["mean_rate_hz"] == pytest.approx(10 / final["t_s"], rel=0.01)


def test_errors_are_one_line_and_exit_2(tmp_path, capsys, no_leaks):
    url = f"http://127.0.0.1:{free_port()}/stream.mjpg"
    config = tmp_path / "cell.toml"
    config.write_text(f'[camera]\nsource = "{url}"\nopen_timeout_s = 0.3\n')
    assert main(["probe", "camera", "--config", str(config), "--seconds", "1"]) == 2
    assert f"camera: no reply to opening {url} within 300 ms" in capsys.readouterr().err
    assert main(["probe", "camera", "--source", "0", "--fourcc", "MJPEG"]) == 2
    assert "camera.fourcc: " in capsys.readouterr().err
    path = record(tmp_path / "run.avi", frames=3)
    snapshot = tmp_path / "frame.nosuchformat"
    argv = ["probe", "camera", "--source", str(path), "--snapshot", str(snapshot)]
    assert main(argv) == 2
    assert f"cannot write {snapshot}" in capsys.readouterr().err


def test_across_processes_against_the_fake_camera(tmp_path):
    """``python -m fakes.camera`` serves; ``python -m dlod probe camera`` watches it."""
    with subprocess.Popen(
        [sys.executable, "-m", "fakes.camera", "--port", "0", "--seconds", "30"],
        stdout=subprocess.PIPE,
        text=True,
    ) as fake:
        try:
            assert fake.stdout is not None
            url = fake.stdout.readline().removeprefix("fake camera: ").strip()
            snapshot = tmp_path / "frame.png"
            argv = ["probe", "camera", "--source", url, "--seconds", "1.5"]
            probe = subprocess.run(
                [sys.executable, "-m", "dlod", *argv, "--snapshot", str(snapshot)],
                capture_output=True,
                text=True,
                timeout=30,
                check=False,
            )
        finally:
            fake.terminate()
    assert probe.returncode == 0, probe.stderr
    assert "reconnects 0" in probe.stdout
    assert f"snapshot  {snapshot}" in probe.stdout
    image = cv2.imread(str(snapshot))
    assert image is not None
    assert image.shape == (480, 640, 3)
