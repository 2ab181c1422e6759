"""``dlod probe ft`` end to end against a socketcand hub with the fake sensor behind it."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from typing import Any

import pytest

from dlod.cli import main
from dlod.drivers.ft_sensor.probe import parse_bus
from dlod.errors import ConfigError
from fakes.ft_sensor import FakeFtSensor, SocketcandHub
from tests.ft_doubles import Load


@pytest.fixture
def sensor() -> FakeFtSensor:
    load = Load()
    load.wrench = (1.0, 2.0, 3.0, 0.01, 0.02, 0.03)
    return FakeFtSensor(load)


@pytest.fixture
def hub(sensor: FakeFtSensor, no_leaks: None) -> Iterator[SocketcandHub]:
    with SocketcandHub(sensor) as hub:
        yield hub


def bus_flag(hub: SocketcandHub) -> str:
    return f"socketcand:{hub.host}:{hub.port}:{hub.bus}"


def final_report(out: str) -> dict[str, Any]:
    """The last JSON line, after checking that only it is final."""
    lines = [json.loads(line) for line in out.splitlines()]
    assert [line["final"] for line in lines] == [False] * (len(lines) - 1) + [True]
    final: dict[str, Any] = lines[-1]
    return final


def test_probe_json_lines_report_rate_noise_status_and_age(hub, capsys):
    argv = ["probe", "ft", "--bus", bus_flag(hub), "--seconds", "1.3", "--json"]
    assert main([*argv, "--rate", "300"]) == 0
    out = capsys.readouterr().out
    report = final_report(out)
    second = json.loads(out.splitlines()[0])
    assert second["t_s"] == 1.0
    assert second["device"] == "ft"
    assert 150 < second["rate_hz"] < 320
    assert report["sensor"]["serial_number"] == "FTSIM001"
    assert 150 < report["achieved_rate_hz"] < 320
    assert report["timeouts"] == 0
    assert report["status_flags"] == []
    assert report["age_ms"] < 50
    assert report["latency_ms"]["p50_ms"] < 5
    sigma = report["axes"]["sigma"]
    assert 0.02 < sigma["Fz_N"] < 1.0  # 3 counts of gauge noise: about 0.2 N
    assert sigma["Tz_Nm"] < 0.01


def test_probe_tares_and_prints_lines_and_a_summary(hub, capsys):
    argv = ["probe", "ft", "--bus", bus_flag(hub), "--seconds", "1.2", "--tare"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert out.count("t=") == 1  # once a second
    assert "total 1.2 s: " in out  # and the summary at the end
    assert "sensor FTSIM001 firmware 3.8.1" in out
    assert "per axis, tared" in out
    fz = next(line for line in out.splitlines() if line.strip().startswith("Fz_N"))
    assert abs(float(fz.split()[1])) < 0.2  # the tare took the constant load out
    assert "link up" in out


def test_probe_from_the_cell_file_with_status_bits(hub, sensor, tmp_path, capsys):
    sensor.faults.status_bits = 0x0800
    cell = tmp_path / "cell.toml"
    cell.write_text(
        "[ft]\nmode = 'stream'\nstream_period_s = 0.004\n"
        f"[ft.bus]\ninterface = 'socketcand'\nhost = '{hub.host}'\nport = {hub.port}\n"
    )
    assert main(["probe", "ft", "--config", str(cell), "--seconds", "0.4", "--json"]) == 0
    report = final_report(capsys.readouterr().out)
    assert report["config"]["mode"] == "stream"
    assert "TEMPERATURE_HIGH" in report["status_flags"]
    assert 0 < report["latency_ms"]["p50_ms"] < 50  # stream: the virtual bus's stamp to here
    assert report["events"]["status"] == 1
    assert 100 < report["achieved_rate_hz"] < 300


def test_probe_of_a_silent_sensor_is_a_timeout_error(hub, sensor, capsys):
    sensor.faults.silent = True
    assert main(["probe", "ft", "--bus", bus_flag(hub), "--seconds", "0.2"]) == 2
    assert "no reply to SET_CALIBRATION within 100 ms" in capsys.readouterr().err


def test_probe_needs_a_bus(capsys):
    assert main(["probe", "ft", "--seconds", "0.1"]) == 2
    assert "--config CELL.toml or --bus SPEC" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        (
            "socketcand:10.0.0.2:29536",
            {
                "interface": "socketcand",
                "channel": "can0",
                "host": "10.0.0.2",
                "port": 29536,
                "tcp_tune": True,
            },
        ),
        ("socketcan:can1", {"interface": "socketcan", "channel": "can1"}),
        (
            "slcan:socket://127.0.0.1:5000",
            {"interface": "slcan", "channel": "socket://127.0.0.1:5000", "sleep_after_open": 0},
        ),
        ("virtual:ft", {"interface": "virtual", "channel": "ft"}),
    ],
)
def test_bus_specs(spec, expected):
    assert parse_bus(spec).kwargs() == expected


@pytest.mark.parametrize("spec", ["socketcand:host", "socketcand:host:port", "can0", ":x"])
def test_bad_bus_specs(spec):
    with pytest.raises(ConfigError, match="--bus"):
        parse_bus(spec)


def test_probe_against_a_hub_in_another_process(capsys):
    hub = subprocess.Popen(
        [sys.executable, "-m", "fakes.ft_sensor", "socketcand", "--port", "0"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert hub.stdout is not None
        line = hub.stdout.readline()  # "fake F/T sensor: socketcand hub on HOST:PORT, bus can0"
        where = line.split(" on ")[1].split(",")[0]
        argv = ["probe", "ft", "--bus", f"socketcand:{where}", "--seconds", "0.5", "--json"]
        assert main(argv) == 0
    finally:
        hub.terminate()
        hub.wait(5)
        if hub.stdout is not None:
            hub.stdout.close()
    report = final_report(capsys.readouterr().out)
    assert report["achieved_rate_hz"] > 250  # 500 Hz by default
    assert report["timeouts"] == 0
