"""``dlod probe robot`` end to end against the fake controller: in process and as a command."""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from dlod.cli import main
from dlod.drivers.kuka_rsi.driver import RsiStats
from dlod.drivers.kuka_rsi.probe import format_line
from dlod.drivers.stats import Percentiles
from fakes.robot import FakeRobot, RobotConfig, StopCause

ROOT = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def robot_sending_to(port: int, cycles: int = 400) -> FakeRobot:
    # it sends before the probe has bound: Timeout 1000 x 12 ms leaves 12 s for that
    config = RobotConfig(address=("127.0.0.1", port), cycle_s=0.012, timeout=1000)
    return FakeRobot(config, max_cycles=cycles)


@pytest.mark.usefixtures("no_leaks")
def test_probe_json_lines_every_second_and_at_the_end(capsys):
    port = free_port()
    with robot_sending_to(port) as robot:
        code = main(
            ["probe", "robot", "--listen", f"127.0.0.1:{port}", "--seconds", "2.2", "--json"]
        )
        status = robot.status()
    out, err = capsys.readouterr()
    assert code == 0
    lines = [json.loads(line) for line in out.splitlines()]
    assert [line["final"] for line in lines] == [False, False, True]
    final = lines[-1]
    assert final["received"] >= 150
    assert final["answered"] == final["received"]
    assert final["latency_ms"]["p50_ms"] < 2.0
    assert final["foreign"] == 0
    # 83 Hz at 12 ms; a loaded 2-core machine can pause the fake's thread for a few cycles
    assert 40 <= lines[0]["rate_hz"] <= 90
    assert final["received"] <= 2.2 / 0.012 + 5
    assert f"listening on 127.0.0.1:{port}" in err
    assert status.fault is None
    assert status.commanded_pose == robot.config.start_pose  # held still


def test_probe_with_a_cell_file_as_a_command(tmp_path):
    port = free_port()
    cell = tmp_path / "cell.toml"
    example = (ROOT / "examples" / "robot.toml").read_text()
    cell.write_text(
        example.replace('listen_host = "0.0.0.0"', 'listen_host = "127.0.0.1"').replace(
            "listen_port = 49152", f"listen_port = {port}"
        )
    )
    env = os.environ | {"PYTHONPATH": str(ROOT)}
    command = [sys.executable, "-m", "dlod", "probe", "robot", "--config", str(cell)]
    with robot_sending_to(port, cycles=10_000) as robot:
        done = subprocess.run(
            [*command, "--seconds", "1.5"], capture_output=True, text=True, env=env, timeout=60
        )
        status = robot.status()
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert len(lines) == 2
    assert lines[0].startswith("  1.0 s: ")
    assert lines[-1].startswith("total   1.5 s: ")
    assert "Hz | interarrival p50 1" in lines[-1]  # 11.99 or 12.0x ms
    late = re.search(r"late (\d+) \(Delay \d+\) \| foreign 0 \| malformed 0", lines[-1])
    assert late is not None, lines[-1]
    assert int(late[1]) <= status.stats.late  # the fake shares a loaded machine with us
    assert status.fault is None or status.fault.cause is StopCause.TIMEOUT  # after we left


def test_probe_without_a_robot_says_what_to_check(capsys):
    code = main(["probe", "robot", "--listen", f"127.0.0.1:{free_port()}", "--seconds", "0.2"])
    out, err = capsys.readouterr()
    assert code == 1
    assert "0 packets" in out
    assert "IP_NUMBER and PORT" in err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--listen", "nonsense"], "is not HOST:PORT"),
        (["--listen", "localhost:49152"], "robot.listen_host"),
        (["--listen", "127.0.0.1:49152", "--seconds", "0"], "--seconds"),
        (["--config", "no/such/cell.toml"], "cannot read"),
    ],
)
def test_probe_refuses_bad_arguments(capsys, argv, message):
    assert main(["probe", "robot", *argv]) == 2
    assert message in capsys.readouterr().err


def test_the_line_for_the_readme():
    gap = Percentiles(1000, 0.004, 0.0043, 0.0046, 0.005)
    reply = Percentiles(1000, 0.00008, 0.00015, 0.0002, 0.0003)
    stats = RsiStats(
        device="robot", link_up=True, received=2500, rate_hz=250.0, age_s=0.001, interval=gap,
        latency=reply, link_losses=0, dropped_events=0, answered=2500,
        slow_replies=0, delay=0, late=0, foreign=3, malformed=0, stale=0, superseded=0,
        long_gaps=0, empty_frames=0, clamps=0, not_finite=0, command_errors=0, send_errors=0,
        internal_errors=0,
    )  # fmt: skip
    assert format_line(stats, 10.0, final=True) == (
        "total  10.0 s: 2500 packets, 250.0 Hz | interarrival p50 4.00 ms, jitter 0.30 ms | "
        "reply p50 0.080 p99 0.150 max 0.300 ms | late 0 (Delay 0) | foreign 3 | malformed 0"
        " | link up"
    )
