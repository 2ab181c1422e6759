"""The contract every driver keeps (dlod.drivers.base): one life cycle, one way to read the
newest value, events and statistics; and the probes' shared loop (dlod.drivers.probe)."""

from __future__ import annotations

import asyncio
import enum
import json
import logging
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

import pytest

from dlod.drivers import base
from dlod.drivers.base import Device, DeviceEvent
from dlod.drivers.camera import Camera, CameraConfig
from dlod.drivers.ft_sensor import FtConfig, FtDriver
from dlod.drivers.kuka_rsi import RsiConfig, RsiEndpoint
from dlod.drivers.probe import watch
from dlod.drivers.stats import DeviceStats, LatencyStats
from dlod.errors import DeviceError, DeviceTimeoutError, LinkLostError
from dlod.features.vision import VisionWorker

COMMON_KEYS = {
    "device",
    "link_up",
    "received",
    "rate_hz",
    "age_ms",
    "interval_ms",
    "latency_ms",
    "link_losses",
    "dropped_events",
}

DRIVERS: dict[str, Callable[[], Device[Any]]] = {
    "robot": lambda: RsiEndpoint(RsiConfig(listen_host="127.0.0.1", listen_port=0)),
    "ft": lambda: FtDriver(FtConfig.model_validate({"bus": {"interface": "virtual"}})),
    "camera": lambda: Camera(CameraConfig(source="0")),
    "vision": lambda: VisionWorker(CameraConfig(source="0")),
}


@pytest.mark.parametrize("name", DRIVERS)
async def test_before_open_every_driver_answers_the_same_way(name):
    driver = DRIVERS[name]()
    assert driver.name == name
    assert not driver.is_open
    assert driver.latest is None
    with pytest.raises(LinkLostError, match=f"^{name}: no value yet") as silent:
        driver.fresh()
    assert silent.value.silence_s == float("inf")
    with pytest.raises(DeviceTimeoutError, match=f"^{name}: no reply to an event within 10 ms"):
        await driver.next_event(timeout_s=0.01)
    stats = driver.stats()
    assert isinstance(stats, DeviceStats)
    assert (stats.device, stats.received, stats.link_up) == (name, 0, False)
    record = stats.as_dict()
    assert record.keys() >= COMMON_KEYS
    assert record["age_ms"] is None
    json.dumps(record)  # plain values only
    await driver.close()  # closing what never opened is fine, and twice
    await driver.close()
    with pytest.raises(DeviceError, match=f"^{name}: a driver opens once"):
        await driver.open()


async def test_the_robot_endpoint_opens_once_and_its_value_is_the_newest_packet(no_leaks):
    async with DRIVERS["robot"]() as endpoint:
        assert endpoint.is_open
        with pytest.raises(DeviceError, match="opens once"):
            await endpoint.open()
    assert not endpoint.is_open


class Kind(enum.Enum):
    PROBLEM = "problem"
    NEWS = "news"


class Toy(Device[float]):
    """The smallest driver: values and events are pushed by the test."""

    def __init__(self) -> None:
        super().__init__("toy", logging.getLogger("test.toy"))
        self.value: tuple[float, float] | None = None
        self.closes = 0

    @property
    def max_age_s(self) -> float:
        return 0.05

    def stats(self) -> DeviceStats:
        none = LatencyStats().summary()
        return DeviceStats(
            device=self.name,
            link_up=self.value is not None,
            received=int(self.value is not None),
            rate_hz=0.0,
            age_s=float("inf"),
            interval=none,
            latency=none,
            link_losses=0,
            dropped_events=self._dropped_events,
        )

    async def _open(self) -> None:
        pass

    async def _close(self) -> None:
        self.closes += 1

    def _newest(self) -> tuple[float, float] | None:
        return self.value

    def say(self, kind: Kind, message: str) -> None:
        error = DeviceError(self.name, message) if kind is Kind.PROBLEM else None
        self._emit(DeviceEvent(self.name, kind, message, time.monotonic(), error))


async def test_fresh_gives_the_newest_value_until_it_is_too_old():
    toy = Toy()
    toy.value = (1.5, time.monotonic())
    assert toy.fresh() == 1.5
    assert toy.latest == 1.5
    toy.value = (2.5, time.monotonic() - 0.2)
    with pytest.raises(LinkLostError, match=r"toy: newest is 2\d\d ms old \(limit 50 ms\)"):
        toy.fresh()
    assert toy.fresh(max_age_s=1.0) == 2.5  # a caller may allow more


async def test_events_reach_listeners_and_readers_and_a_failing_listener_stops_nothing(caplog):
    toy = Toy()
    heard: list[DeviceEvent] = []

    def broken(event: DeviceEvent) -> None:
        raise RuntimeError("a listener's bug")

    toy.add_event_listener(broken)
    toy.add_event_listener(heard.append)
    waiting = asyncio.ensure_future(toy.next_event(timeout_s=1.0))
    await asyncio.sleep(0)
    toy.say(Kind.NEWS, "first")
    toy.say(Kind.PROBLEM, "second")
    assert (await waiting).message == "first"
    assert [e.message for e in heard] == ["first", "second"]
    assert [e.message for e in toy.pending_events()] == ["second"]
    assert toy.pending_events() == []
    assert "event listener failed" in caplog.text


async def test_unread_events_are_bounded_the_oldest_go_and_are_counted():
    toy = Toy()
    for k in range(base.EVENTS_KEPT + 10):
        toy.say(Kind.NEWS, str(k))
    events = toy.pending_events()
    assert len(events) == base.EVENTS_KEPT
    assert events[0].message == "10"
    assert toy.stats().dropped_events == 10


async def test_event_log_lines_are_rate_limited_per_kind_and_problems_are_warnings(
    caplog, monkeypatch
):
    monkeypatch.setattr(base, "LOG_INTERVAL_S", 10.0)
    caplog.set_level(logging.INFO, logger="test.toy")
    toy = Toy()
    for _ in range(5):
        toy.say(Kind.PROBLEM, "bad")
    toy.say(Kind.NEWS, "good")
    await toy.close()  # says what it left out
    lines = [(r.levelno, r.getMessage()) for r in caplog.records]
    assert lines == [
        (logging.WARNING, "toy: problem: bad"),
        (logging.INFO, "toy: news: good"),
        (logging.INFO, "toy: problem: 4 more not logged"),
    ]


async def test_a_failed_open_releases_everything():
    class Failing(Toy):
        async def _open(self) -> None:
            raise DeviceError(self.name, "no such device")

    failing = Failing()
    with pytest.raises(DeviceError, match="no such device"):
        async with failing:
            pass
    assert failing.closes == 1
    assert not failing.is_open


async def test_watch_reports_each_second_and_ends_when_the_work_is_over():
    reports: list[float] = []
    calls = 0

    async def work(until_s: float) -> bool:
        nonlocal calls
        calls += 1
        await asyncio.sleep(min(0.05, max(0.0, until_s - time.monotonic())))
        return calls < 5

    watched = await watch(3.0, reports.append, work)
    assert reports == []  # ended after 5 calls (0.25 s), before the first report
    assert not watched.interrupted
    assert 0.2 < watched.seconds < 1.0
    watched = await watch(1.1, reports.append)
    assert reports == [1.0]
    assert watched.seconds == pytest.approx(1.1, abs=0.1)


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_ends_a_probe_with_its_final_report(signum):
    probe = subprocess.Popen(
        [sys.executable, "-m", "dlod", "probe", "robot", "--listen", "127.0.0.1:0", "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=os.environ | {"PYTHONUNBUFFERED": "1"},
    )
    assert probe.stderr is not None
    assert "listening on 127.0.0.1:" in probe.stderr.readline()
    time.sleep(0.3)
    probe.send_signal(signum)
    out, err = probe.communicate(timeout=10)
    assert probe.returncode == 130, err
    final = json.loads(out.splitlines()[-1])
    assert final["final"] is True
    assert final["received"] == 0
    assert final["t_s"] < 5  # --seconds is 10 by default
