"""Hardware in the loop: ``dlod serve`` against ``python -m fakes.cell`` in real time, driven by
``dlod ctl`` over its control socket, watched through systemd's notify protocol on a real
datagram socket (as ``Type=notify`` with ``WatchdogSec=`` would see it)."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.foxglove import validate_recording
from tests.hil.test_run_on_the_fake_cell import EXAMPLE_TASK, ROOT, cell_file, fake_cell, ports

__all__ = ["ports"]  # the fixture, used by name
READY_TIMEOUT_S = 60.0


class Systemd:
    """The notify socket's end that systemd holds, read as systemd does, all the time (a queue
    of ten datagrams fills in seconds): every message the daemon sent."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.socket = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.socket.bind(str(path))
        self.socket.settimeout(0.1)
        self.received: list[str] = []
        self._open = True
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def until(self, field: str, timeout_s: float) -> None:
        """Wait until a message has ``field`` (``READY=1``)."""
        deadline = time.monotonic() + timeout_s
        while not any(field in m.splitlines() for m in list(self.received)):
            assert time.monotonic() < deadline, f"no {field} in {timeout_s} s: {self.received}"
            time.sleep(0.05)

    def fields(self, key: str) -> list[str]:
        return [line[len(key) + 1 :] for m in list(self.received) for line in m.splitlines()
                if line.startswith(key + "=")]  # fmt: skip

    def close(self) -> None:
        self._open = False
        self._reader.join()
        self.socket.close()

    def _read(self) -> None:
        while self._open:
            with contextlib.suppress(TimeoutError):
                self.received.append(self.socket.recv(4096).decode())


@pytest.fixture
def daemon(tmp_path, ports) -> Iterator[tuple[subprocess.Popen[str], Systemd, Path]]:
    rsi, can = ports
    config = cell_file(tmp_path, rsi, can)
    text = config.read_text()
    service = "[service]\nrealtime = true\n\n"  # as on the cell; refused, a warning only
    config.write_text(text[: text.index("[vision]")] + service + text[text.index("[control]") :])
    systemd = Systemd(tmp_path / "notify.sock")
    env = os.environ | {"NOTIFY_SOCKET": str(systemd.path), "WATCHDOG_USEC": "1000000"}
    command = [
        sys.executable, "-m", "dlod", "serve", "--config", str(config),
        "--socket", str(tmp_path / "ctl.sock"), "--record-dir", str(tmp_path / "runs"),
    ]  # fmt: skip
    log = (tmp_path / "serve.log").open("w")
    for _ in fake_cell("arch-onto-ceiling", rsi, can, tmp_path / "truth.jsonl"):
        serve = subprocess.Popen(command, stderr=log, stdout=log, text=True, cwd=ROOT, env=env)
        try:
            systemd.until("READY=1", READY_TIMEOUT_S)
            yield serve, systemd, tmp_path
        finally:
            if serve.poll() is None:
                serve.kill()
            serve.wait(10)
            systemd.close()
            log.close()


def ctl(tmp_path: Path, *words: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "dlod", "ctl", "--socket", str(tmp_path / "ctl.sock"), *words],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )


def task_file(tmp_path: Path, name: str, **step: object) -> Path:
    task = json.loads(EXAMPLE_TASK.read_text())
    task["steps"][0].update(step)
    path = tmp_path / name
    path.write_text(json.dumps(task, indent=2))
    return path


def test_the_daemon_runs_submitted_tasks_refuses_bad_ones_and_stops_on_sigterm(daemon):
    serve, systemd, tmp_path = daemon
    status = json.loads(ctl(tmp_path, "status", "--json").stdout)
    assert status["state"] == "idle"
    assert {device: link["up"] for device, link in status["links"].items()} == {
        "robot": True,
        "ft": True,
    }

    bad = tmp_path / "bad.json"
    bad.write_text(EXAMPLE_TASK.read_text().replace('"speed_mm_s"', '"speeed_mm_s"'))
    refused = ctl(tmp_path, "submit", str(bad))
    assert refused.returncode == 2
    assert re.search(rf"{re.escape(str(bad))}:\d+:\d+: .*speeed_mm_s", refused.stderr)

    done = ctl(tmp_path, "submit", str(EXAMPLE_TASK), "--wait")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "task succeeded" in done.stdout
    recording = Path(re.findall(r"recording (\S+\.mcap)", done.stdout)[-1])
    assert validate_recording(recording)["/ft/wrench"] > 100
    during = [text for text in systemd.fields("STATUS") if text.startswith("run 1, step 1:")]
    assert during, systemd.fields("STATUS")  # the step, while it ran

    detect = {"features": ["ft.M_abs"], "preset": "derived", "start_after_mm": 15}
    away = task_file(tmp_path, "away.json", direction=[0, 0, -1], max_travel_mm=20, detect=detect)
    assert ctl(tmp_path, "submit", str(away)).returncode == 0  # off the ceiling, 1 mm/s, blind
    time.sleep(1.5)
    busy = ctl(tmp_path, "submit", str(EXAMPLE_TASK))
    assert busy.returncode == 1
    assert "busy: run 2" in busy.stderr
    assert json.loads(ctl(tmp_path, "status", "--json").stdout)["state"] == "running"
    assert ctl(tmp_path, "abort").stdout == "run 2: abort requested\n"
    aborted = ctl(tmp_path, "wait", "2")
    assert aborted.returncode == 130
    assert "run 2: aborted (exit 130)" in aborted.stdout
    status = json.loads(ctl(tmp_path, "status", "--json").stdout)
    assert (status["state"], status["last"]["outcome"]) == ("idle", "aborted")

    watchdogs = len(systemd.fields("WATCHDOG"))
    serve.send_signal(signal.SIGTERM)
    assert serve.wait(20) == 0
    assert "1" in systemd.fields("STOPPING")
    assert watchdogs >= 5  # every 0.5 s of the run's 10 s or so
    assert not (tmp_path / "ctl.sock").exists()
    log = (tmp_path / "serve.log").read_text()
    assert "<6>ready:" in log
    assert "<4>run 2: aborted (exit 130)" in log
