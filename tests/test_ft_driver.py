"""The F/T driver against the fake sensor: python-can virtual, the socketcand hub, slcan.

Every fault the fake injects is here (silence, a dropped second frame, status bits, delayed
replies, a bias step, the hub hanging up, the adapter unplugged), and each user complaint of
ft_can.md section 4 (gravity compensation, tare control, drift, rate, filter, saturation and
dropout diagnostics) has a test.
"""

from __future__ import annotations

import asyncio
import itertools
import logging
import math
import subprocess
import sys
import threading
import time
from collections.abc import AsyncIterator, Iterator
from pathlib import Path
from typing import Any

import can
import numpy as np
import pytest

from dlod.config import load_section
from dlod.drivers import base as device_base
from dlod.drivers.ft_sensor import FtConfig, FtDriver, FtEventKind
from dlod.drivers.ft_sensor import driver as ft_driver
from dlod.drivers.ft_sensor.codec import Status
from dlod.drivers.ft_sensor.config import BusConfig, FilterConfig, GravityConfig
from dlod.drivers.ft_sensor.driver import FtEvent, gravity_wrench
from dlod.errors import ConfigError, DeviceError, DeviceTimeoutError, LinkLostError
from fakes.ft_sensor import (
    FakeFtSensor,
    FtSensorConfig,
    SlcanAdapter,
    SocketcandHub,
    VirtualBusSensor,
    thermistor_counts,
)
from tests.ft_doubles import Load

EXAMPLE = Path(__file__).parent.parent / "examples" / "ft.toml"
FAST = {"poll_rate_hz": 400.0, "link_lost_s": 0.3, "reconnect_interval_s": 0.1}


@pytest.fixture
def load() -> Load:
    return Load()


@pytest.fixture
def sensor(load: Load) -> FakeFtSensor:
    return FakeFtSensor(load)


@pytest.fixture
def channel(request: pytest.FixtureRequest) -> str:
    return f"ftd-{request.node.name}"


@pytest.fixture
def served(sensor: FakeFtSensor, channel: str, no_leaks: None) -> Iterator[VirtualBusSensor]:
    with VirtualBusSensor(sensor, channel) as served:
        yield served


def virtual(channel: str, **fields: Any) -> FtConfig:
    return FtConfig(bus=BusConfig(interface="virtual", channel=channel), **{**FAST, **fields})


@pytest.fixture
async def ft(served: VirtualBusSensor, channel: str) -> AsyncIterator[FtDriver]:
    async with FtDriver(virtual(channel)) as driver:
        yield driver


async def wait_event(ft: FtDriver, kind: FtEventKind, timeout_s: float = 2.0) -> FtEvent:
    deadline = time.monotonic() + timeout_s
    while True:
        event = await ft.next_event(max(deadline - time.monotonic(), 0.001))
        if event.kind is kind:
            assert isinstance(event, FtEvent)
            return event


async def samples(ft: FtDriver, n: int) -> list[Any]:
    return [await ft.next_sample() for _ in range(n)]


def forces(batch: list[Any], attribute: str = "tared") -> np.ndarray:
    return np.array([getattr(s, attribute).as_array() for s in batch])


# Start-up


async def test_start_up_reads_the_board(ft: FtDriver, sensor: FakeFtSensor):
    assert ft.info is not None
    assert ft.info.serial_number == "FTSIM001"
    assert str(ft.info.firmware) == "3.8.1"
    assert ft.info.counts.counts_per_force == 1_000_000
    assert ft.info.units is not None
    assert ft.info.units.si
    matrix = np.array([row.coefficients for row in ft.info.matrix])
    np.testing.assert_array_equal(matrix, sensor.calibration.matrix)


async def test_raw_and_tared_side_by_side(ft: FtDriver, sensor: FakeFtSensor, load: Load):
    bias = await ft.tare(50)
    offsets = sensor.calibration.wrench(sensor.offsets_counts)
    np.testing.assert_allclose(bias.as_array(), offsets, atol=0.5)
    load.wrench = (1.0, -2.0, 30.0, 0.1, -0.2, 0.05)
    batch = (await samples(ft, 30))[10:]  # the load reaches the gauges at the next reading
    np.testing.assert_allclose(forces(batch).mean(axis=0), load.wrench, atol=0.2)
    np.testing.assert_allclose(
        forces(batch, "raw").mean(axis=0), np.add(load.wrench, offsets), atol=0.5
    )
    sample = batch[-1]
    assert sample.usable
    assert sample.filtered == sample.tared  # no filter configured
    assert len(sample.gauges) == 6
    received = await ft.next_sample()
    age_at_receipt_s = time.monotonic() - received.stamp_s
    assert 0.0 <= age_at_receipt_s < ft.config.stale_max_age_s  # stamped on arrival
    assert all(a.stamp_s <= b.stamp_s for a, b in itertools.pairwise(batch))
    assert [s.sequence for s in batch] == list(range(batch[0].sequence, batch[-1].sequence + 1))


async def test_no_tare_unless_asked(ft: FtDriver):
    assert ft.bias.as_array().tolist() == [0.0] * 6  # UR driver #512: no forced zeroing


async def test_tare_on_start_and_bias_exposed_and_restored(served, channel, sensor):
    async with FtDriver(virtual(channel, tare_on_start=True, tare_samples=20)) as ft:
        bias = ft.bias  # valkyrie #19: the tare values are visible
        assert np.abs(forces(await samples(ft, 20)).mean(axis=0)[:3]).max() < 0.2
        ft.set_bias(bias.__class__((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
        assert abs((await ft.next_sample()).tared.force_n[2] - bias.force_n[2]) < 1.0
        ft.set_bias(bias)
        assert abs((await ft.next_sample()).tared.force_n[2]) < 1.0


async def test_silent_board_fails_start_up_with_a_timeout(sensor, channel, no_leaks):
    sensor.faults.silent = True
    with VirtualBusSensor(sensor, channel):
        driver = FtDriver(virtual(channel, reply_timeout_s=0.02, start_up_retries=1))
        with pytest.raises(DeviceTimeoutError, match="SET_CALIBRATION"):
            await driver.open()
        await driver.close()


async def test_wrong_units_are_refused(channel, no_leaks):
    sensor = FakeFtSensor(config=FtSensorConfig(force_unit_code=1))  # lbf
    with VirtualBusSensor(sensor, channel), pytest.raises(DeviceError, match="not N/N·m"):
        await FtDriver(virtual(channel)).open()


async def test_old_firmware_without_unit_codes_starts(sensor, channel, no_leaks):
    sensor.faults.ignored_opcodes = frozenset({0x8})
    with VirtualBusSensor(sensor, channel):
        async with FtDriver(virtual(channel, reply_timeout_s=0.02, start_up_retries=0)) as ft:
            assert ft.info is not None
            assert ft.info.units is None
            await ft.next_sample()


async def test_a_bad_calibration_slot_is_a_critical_status(channel, no_leaks):
    with VirtualBusSensor(FakeFtSensor(), channel):
        async with FtDriver(virtual(channel, calibration_slot=3)) as ft:
            event = await wait_event(ft, FtEventKind.STATUS)
            assert event.status & Status.BAD_CALIBRATION
            assert isinstance(event.error, DeviceError)
            assert not (await ft.next_sample()).usable


async def test_a_wrong_calibration_echo_is_refused(channel, no_leaks):
    with can.Bus(interface="virtual", channel=channel) as board:
        config = virtual(channel, calibration_slot=2)
        start = asyncio.ensure_future(FtDriver(config).open())
        request = await ft_driver._in_thread(lambda: board.recv(1.0), "ft-test: recv")
        assert request is not None
        assert request.arbitration_id == 0x206
        board.send(can.Message(arbitration_id=0x206, is_extended_id=False, data=b"\x01"))
        with pytest.raises(DeviceError, match="echo is slot 1, not 2"):
            await start


async def test_close_twice_and_start_once(served, channel):
    driver = FtDriver(virtual(channel))
    async with driver:
        with pytest.raises(DeviceError, match="ft: a driver opens once"):
            await driver.open()
    await driver.close()
    await driver.close()


async def test_a_given_bus_is_left_open(served, channel):
    with can.Bus(interface="virtual", channel=channel) as bus:
        async with FtDriver(virtual(channel), bus=bus) as ft:
            await ft.next_sample()
        bus.send(can.Message(arbitration_id=0x20F, is_extended_id=False))  # still open


async def test_diagnostics_read_the_thermistor(ft, sensor):
    sensor.temperature_c = 35.0
    assert await ft.read_diagnostic(2) == thermistor_counts(35.0)


async def test_reset_board_restores_the_calibration_slot(served, channel, sensor):
    async with FtDriver(virtual(channel, calibration_slot=0)) as ft:
        await ft.next_sample()
        info = await ft.reset_board()
        assert info.serial_number == "FTSIM001"
        assert (await ft.next_sample(timeout_s=0.5)).usable


# Faults of the fake board


async def test_silence_is_timeouts_then_link_lost_then_restored(ft, sensor):
    await ft.next_sample()
    sensor.faults.silent = True
    timeout = await wait_event(ft, FtEventKind.TIMEOUT)
    assert isinstance(timeout.error, DeviceTimeoutError)
    lost = await wait_event(ft, FtEventKind.LINK_LOST)
    assert isinstance(lost.error, LinkLostError)
    assert lost.error.silence_s is not None
    assert lost.error.silence_s >= 0.3
    with pytest.raises(LinkLostError, match="ms old"):
        ft.fresh()
    sensor.faults.silent = False
    await wait_event(ft, FtEventKind.LINK_RESTORED)
    assert ft.fresh().usable
    stats = ft.stats()
    assert stats.timeouts >= 2
    assert stats.link_losses == 1
    assert stats.link_up


async def test_a_dropped_second_frame_is_reported_and_polling_goes_on(ft, sensor):
    sensor.faults.drop_second_gauge_frame = True
    event = await wait_event(ft, FtEventKind.INCOMPLETE)
    assert event.error is not None
    await wait_event(ft, FtEventKind.TIMEOUT)
    sensor.faults.drop_second_gauge_frame = False
    # the request in flight when the fault ends may still time out, and the next one waits a
    # reply timeout more for its late reply: two timeouts and a period, with room for a busy CI
    await ft.next_sample(timeout_s=1.0)
    assert ft.stats().incomplete >= 1


@pytest.mark.parametrize(
    ("bits", "critical"),
    [(0x0004, True), (0x0800, True), (0x1000, True), (0x4000, False), (0x0001, False)],
)
async def test_status_bits_are_events(ft, sensor, bits, critical):
    await ft.next_sample()
    sensor.faults.status_bits = bits
    event = await wait_event(ft, FtEventKind.STATUS)
    assert event.status & bits
    assert event.status & Status.ANY_ERROR
    assert (event.error is not None) is critical
    assert (await ft.next_sample()).usable is not critical
    sensor.faults.status_bits = 0
    cleared = await wait_event(ft, FtEventKind.STATUS)
    assert cleared.status == 0
    assert cleared.error is None
    assert ft.stats().status_changes == 2


async def test_late_replies_are_timeouts(ft, sensor):
    sensor.faults.reply_delay_s = 0.15
    await wait_event(ft, FtEventKind.TIMEOUT)
    sensor.faults.reply_delay_s = 0.0
    await ft.next_sample()
    assert ft.stats().timeouts >= 1


async def test_a_bias_step_is_a_jump_event_when_watched(served, channel, sensor):
    async with FtDriver(virtual(channel, gauge_jump_counts=80)) as ft:
        await samples(ft, 20)
        assert ft.stats().jumps == 0  # 3 counts of noise
        sensor.step_bias([0.0, 0.0, 400.0, 0.0, 0.0, 0.0])
        event = await wait_event(ft, FtEventKind.JUMP)
        assert "sg2 jumped" in event.message
        assert ft.stats().jumps == 1


async def test_a_bias_step_shows_and_a_new_tare_removes_it(ft, sensor):
    await ft.tare(30)
    sensor.step_bias([400.0] * 6)  # a knock; valkyrie #24, UR #633: re-tare before use
    shifted = forces((await samples(ft, 20))[5:]).mean(axis=0)
    assert np.abs(shifted[:3]).max() > 5.0
    await ft.tare(30)
    assert np.abs(forces(await samples(ft, 20)).mean(axis=0)[:3]).max() < 0.2


async def test_saturation_is_flagged_counted_per_gauge_and_ends(ft, load):
    await ft.next_sample()
    load.wrench = (0.0, 0.0, 5000.0, 0.0, 0.0, 0.0)  # far beyond the Mini45's 1160 N
    event = await wait_event(ft, FtEventKind.SATURATED)
    assert event.error is not None
    assert "sg" in event.message
    sample = await ft.next_sample()
    assert sample.saturated
    assert not sample.usable
    load.wrench = (0.0,) * 6
    ended = await wait_event(ft, FtEventKind.SATURATED)
    assert ended.error is None
    stats = ft.stats()
    assert stats.saturated_samples >= 1
    assert sum(stats.saturations_per_gauge) >= stats.saturated_samples


async def test_tare_skips_unusable_samples(ft, sensor):
    sensor.faults.status_bits = 0x0002
    with pytest.raises(DeviceTimeoutError, match="tare"):
        await ft.tare(2)


async def test_frames_that_are_not_the_protocol_are_events(ft, channel):
    with can.Bus(interface="virtual", channel=channel) as other:
        other.send(can.Message(arbitration_id=0x207, is_extended_id=False, data=b"\x00" * 5))
        event = await wait_event(ft, FtEventKind.PROTOCOL)
    assert "5 data bytes" in event.message
    await ft.next_sample()
    assert ft.stats().protocol_errors == 1


async def test_random_frames_on_the_bus_never_stop_the_driver(ft, channel):
    rng = np.random.default_rng(4)
    with can.Bus(interface="virtual", channel=channel) as other:
        for _ in range(400):
            ident = int(rng.choice([0x200, 0x201, 0x202, 0x203, 0x205, 0x206, 0x207, 0x20F]))
            data = rng.integers(0, 256, int(rng.integers(0, 9))).astype(np.uint8).tobytes()
            other.send(can.Message(arbitration_id=ident, is_extended_id=False, data=data))
        await asyncio.sleep(0.1)
    ft.pending_events()
    await samples(ft, 5)
    stats = ft.stats()
    assert stats.protocol_errors > 0
    assert stats.link_up


async def test_drift_with_temperature_is_seen_and_tared_away(ft, sensor):
    await ft.tare(30)
    sensor.temperature_c = 45.0  # 20 °C warmer: about 1 N on some axis (gbionics #45)
    drifted = forces((await samples(ft, 40))[5:]).mean(axis=0)
    assert np.abs(drifted[:3]).max() > 0.4
    await ft.tare(30)
    assert np.abs(forces(await samples(ft, 40)).mean(axis=0)[:3]).max() < 0.2


# Rate, latency, stale data (robotiq #124, net_ft #3, mesh-support #603)


RATE_WINDOW_S = 1.0
"""Rates are measured over 1 s: a loaded 2-core CI machine can stall the loop for tens of ms,
which a 0.3 s window turns into a wrong rate. The bounds check the schedule (about the
configured rate, never above it) and that timeouts stay rare; bench/ measures the real rate."""
RARE_TIMEOUTS = 2  # a 100 ms reply timeout a loaded machine may cause now and then


async def achieved_rate_hz(ft: FtDriver, seconds: float = RATE_WINDOW_S) -> float:
    before = ft.stats().received
    await asyncio.sleep(seconds)
    return (ft.stats().received - before) / seconds


async def test_poll_rate_latency_and_age(ft):
    assert 200 <= await achieved_rate_hz(ft) <= 410  # 400 Hz configured, absolute deadlines
    stats = ft.stats()
    assert stats.latency.count > 200
    assert stats.latency.p50_s < 0.01
    assert stats.age_s < 0.05
    assert stats.timeouts <= RARE_TIMEOUTS
    assert ft.fresh() is ft.latest
    report = stats.as_dict()
    assert report["status_flags"] == []
    assert report["link_up"] is True


async def test_streaming_mode(served, channel, sensor):
    config = virtual(channel, mode="stream", stream_period_s=0.005)
    async with FtDriver(config) as ft:
        assert 120 <= await achieved_rate_hz(ft) <= 210  # 200 Hz configured
        assert sensor.streaming_period_s == 0.005
        assert ft.stats().requests < 20  # a stream, not a poll
    assert sensor.streaming_period_s is None  # stopped at close


async def test_a_reset_board_loses_its_stream_and_the_driver_restarts_it(served, channel, sensor):
    async with FtDriver(virtual(channel, mode="stream", stream_period_s=0.005)) as ft:
        await ft.next_sample()
        sensor.power_cycle()
        await wait_event(ft, FtEventKind.TIMEOUT)
        await ft.next_sample(timeout_s=0.5)
        assert sensor.streaming_period_s == 0.005


# Filter (gz-sensors #500) and gravity (netft_utils #7, cartesian_controllers #39 #70 #120)


@pytest.mark.parametrize(
    "filter_",
    # the low pass weighs each sample by the time since the last one: at its default 20 Hz it
    # halves the noise only while the polls keep about 250 Hz (CI once had 0.51 of it, busy);
    # at 5 Hz it halves it down to about 60 Hz
    [
        FilterConfig(kind="moving_average", window_samples=16),
        FilterConfig(kind="low_pass", cutoff_hz=5.0),
    ],
)
async def test_filters_reduce_noise(served, channel, filter_):
    async with FtDriver(virtual(channel, filter=filter_)) as ft:
        await ft.tare(20)
        batch = (await samples(ft, 120))[40:]
    raw_sigma = forces(batch).std(axis=0)[2]
    filtered_sigma = forces(batch, "filtered").std(axis=0)[2]
    assert filtered_sigma < raw_sigma / 2


def test_gravity_wrench_is_weight_and_its_moment_in_the_sensor_frame():
    gravity = GravityConfig(tool_mass_kg=2.12, centre_of_mass_m=(-0.024, 0.0, 0.0923))
    wrench = gravity_wrench(gravity, np.array([0.0, 0.0, -9.81]))
    np.testing.assert_allclose(wrench[:3], [0, 0, -20.7972])
    np.testing.assert_allclose(wrench[3:], [0.0, -0.024 * 20.7972, 0.0], atol=1e-12)
    assert gravity_wrench(None, np.zeros(3)).tolist() == [0.0] * 6


async def test_gravity_compensation_survives_the_tare_and_a_rotation(served, channel, load):
    tool = GravityConfig(tool_mass_kg=1.5, centre_of_mass_m=(0.01, -0.02, 0.08))
    down = np.array([0.0, 0.0, -9.81])
    load.wrench = tuple(gravity_wrench(tool, down))
    async with FtDriver(virtual(channel, gravity=tool)) as ft:
        await ft.tare(40)  # the tool hangs on the sensor while taring
        weight_n = (await ft.next_sample()).raw.force_n[2] - ft.bias.force_n[2]
        assert weight_n == pytest.approx(-1.5 * 9.81, abs=1.0)  # the bias keeps gravity out
        sideways = (9.81, 0.0, 0.0)  # the tool rotated: gravity along +x of S
        load.wrench = tuple(gravity_wrench(tool, np.array(sideways)))
        ft.set_gravity(sideways)
        batch = (await samples(ft, 40))[5:]
    mean = forces(batch).mean(axis=0)
    np.testing.assert_allclose(mean[:3], 0.0, atol=0.2)
    np.testing.assert_allclose(mean[3:], 0.0, atol=0.02)


# The cell file


def test_the_example_cell_file_loads():
    config = load_section(EXAMPLE, "ft", FtConfig)
    assert config.bus.kwargs() == {
        "interface": "socketcand",
        "channel": "can0",
        "host": "127.0.0.1",
        "port": 29536,
        "tcp_tune": True,
    }
    assert config.reply_timeout_s == 0.1
    assert config.filter.kind == "low_pass"


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("base_id = 0x80", "ft.base_id"),
        ("calibration_slot = 16", "ft.calibration_slot"),
        ("poll_rate_hz = 0", "ft.poll_rate_hz"),
        ("reply_timeout = 100", "ft.reply_timeout"),
        ("mode = 'push'", "ft.mode"),
        ("[ft.bus]\nport = 0", "ft.bus.port"),
        ("[ft.gravity]\ntool_mass_kg = -1", "ft.gravity.tool_mass_kg"),
        ("[ft.filter]\nkind = 'kalman'", "ft.filter.kind"),
    ],
)
def test_bad_settings_name_their_key(tmp_path, text, key):
    cell = tmp_path / "cell.toml"
    cell.write_text(f"[ft]\n{text}\n")
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_section(cell, "ft", FtConfig)


def test_link_lost_comes_after_a_timeout():
    with pytest.raises(ValueError, match="link_lost_s"):
        FtConfig(reply_timeout_s=0.2, link_lost_s=0.1)


def test_the_stream_period_is_whole_milliseconds():
    assert FtConfig(stream_period_s=0.005).stream_wire_ms == 5
    with pytest.raises(ValueError, match="whole milliseconds"):
        FtConfig(stream_period_s=0.0025)


# Across processes' transports: the socketcand hub over TCP, slcan on a pty and socket://


@pytest.fixture
def hub(sensor: FakeFtSensor, no_leaks: None) -> Iterator[SocketcandHub]:
    with SocketcandHub(sensor) as hub:
        yield hub


def over_hub(hub: SocketcandHub, **fields: Any) -> FtConfig:
    bus = BusConfig(interface="socketcand", channel=hub.bus, host=hub.host, port=hub.port)
    return FtConfig(bus=bus, **{**FAST, **fields})


async def test_socketcand_polls_at_rate(hub):
    async with FtDriver(over_hub(hub)) as ft:
        sock = getattr(ft._bus, "_SocketCanDaemonBus__socket", None)
        assert sock is not None
        assert sock.gettimeout() == 0.0  # its sendall never waits on the event loop
        rate_hz = await achieved_rate_hz(ft)
        stats = ft.stats()
    assert 200 <= rate_hz <= 410  # 400 Hz configured
    assert stats.latency.p50_s < 0.01  # tcp_tune: about 0.7 ms, not the 40 ms of delayed ACKs
    assert stats.timeouts <= RARE_TIMEOUTS


@pytest.mark.parametrize("reset", [False, True], ids=["fin", "rst"])
async def test_hub_disconnect_is_link_lost_then_the_driver_reconnects(hub, reset):
    async with FtDriver(over_hub(hub)) as ft:
        await ft.next_sample()
        hub.disconnect_clients(reset=reset)
        lost = await wait_event(ft, FtEventKind.LINK_LOST)
        assert isinstance(lost.error, LinkLostError)
        await wait_event(ft, FtEventKind.LINK_RESTORED, timeout_s=3.0)
        await ft.next_sample()
        stats = ft.stats()
    assert stats.reconnects >= 1
    assert stats.link_losses == 1


async def test_a_hub_that_stops_and_comes_back_is_reconnected(sensor, no_leaks):
    first = SocketcandHub(sensor).start_in_thread()
    try:
        async with FtDriver(over_hub(first)) as ft:
            await ft.next_sample()
            first.close()  # the daemon stops: reconnects are refused meanwhile
            await wait_event(ft, FtEventKind.LINK_LOST)
            await asyncio.sleep(0.3)
            with SocketcandHub(sensor, port=first.port):
                await wait_event(ft, FtEventKind.LINK_RESTORED, timeout_s=3.0)
                assert ft.fresh().usable
    finally:
        first.close()


@pytest.mark.parametrize(
    "bus",
    [
        BusConfig(interface="socketcand", host="127.0.0.1", port=1),  # no hub there
        BusConfig(interface="no-such-interface", channel="can0"),
    ],
)
async def test_a_bus_that_does_not_open_is_a_device_error(bus, no_leaks):
    started = time.monotonic()
    with pytest.raises(DeviceError, match="cannot open the bus"):
        await FtDriver(FtConfig(bus=bus)).open()
    assert time.monotonic() - started < 2  # not python-can's 10 s of connect retries


@pytest.mark.parametrize("link", ["pty", "tcp"])
async def test_slcan_adapter(sensor, link, no_leaks):
    with SlcanAdapter(sensor, link=link) as adapter:
        bus = BusConfig(
            interface="slcan",
            channel=adapter.channel,
            bitrate=500_000,
            options={"sleep_after_open": 0},
        )
        async with FtDriver(FtConfig(bus=bus, **FAST)) as ft:
            await ft.tare(20)
            rate_hz = await achieved_rate_hz(ft)
            stats = ft.stats()
    assert 150 <= rate_hz <= 410  # 400 Hz configured; slcan's ASCII over a pty or TCP is slower
    assert stats.timeouts <= RARE_TIMEOUTS
    assert math.isfinite(stats.age_s)


async def test_slcan_unplugged_is_link_lost_and_replugged_is_restored(sensor, no_leaks):
    with SlcanAdapter(sensor, link="tcp") as adapter:
        bus = BusConfig(interface="slcan", channel=adapter.channel, options={"sleep_after_open": 0})
        async with FtDriver(FtConfig(bus=bus, **FAST)) as ft:
            await ft.next_sample()
            adapter.disconnect()
            await wait_event(ft, FtEventKind.LINK_LOST)
            await wait_event(ft, FtEventKind.LINK_RESTORED, timeout_s=3.0)


CELL_FAULTS = "ft.silent@1.0:0.5,ft.status=0x0800@2.0:0.3,ft.drop-second@2.6:0.2"


@pytest.fixture
def cell(no_leaks: None) -> Iterator[BusConfig]:
    """``python -m fakes.cell`` with CELL_FAULTS (scenario time); its F/T bus."""
    command = [
        sys.executable, "-m", "fakes.cell", "--scenario", "end-onto-face",
        "--rsi", "127.0.0.1:9", "--can", "socketcand:127.0.0.1:0", "--camera-port", "-1",
        "--faults", CELL_FAULTS, "--seconds", "3.2",
    ]  # fmt: skip
    process = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True
    )
    try:
        assert process.stdout is not None
        where = next(line for line in process.stdout if line.startswith("can: ")).split()[1]
        _, host, port = where.split(":")
        yield BusConfig(interface="socketcand", host=host, port=int(port))
    finally:
        process.terminate()
        process.wait(10)
        if process.stdout is not None:
            process.stdout.close()


async def test_the_whole_cell_in_another_process_with_its_sensor_faults(cell):
    async with FtDriver(FtConfig(bus=cell, **FAST)) as ft:
        for kind in (
            FtEventKind.TIMEOUT,
            FtEventKind.LINK_LOST,
            FtEventKind.LINK_RESTORED,
            FtEventKind.STATUS,  # bit 11 set
            FtEventKind.STATUS,  # and cleared
            FtEventKind.INCOMPLETE,
        ):
            await wait_event(ft, kind, timeout_s=3.0)
        assert ft.stats().received > 300


# The event loop is never blocked by the driver's threads


async def test_a_cancelled_blocking_call_leaves_the_loop_and_releases_its_result(no_leaks):
    release = threading.Event()
    discarded: list[object] = []
    produced = object()

    def slow() -> object:
        release.wait(1.0)
        return produced

    call = asyncio.ensure_future(ft_driver._in_thread(slow, "ft-test: slow", discarded.append))
    await asyncio.sleep(0.02)
    started = time.monotonic()
    call.cancel()
    with pytest.raises(asyncio.CancelledError):
        await call
    assert time.monotonic() - started < 0.05  # not the 1 s the call takes
    assert discarded == []  # still running in its thread
    release.set()
    for _ in range(100):
        if discarded:
            break
        await asyncio.sleep(0.01)
    assert discarded == [produced]  # the thread released it (no_leaks: and ended)


async def test_close_during_a_slow_reconnect_does_not_block_the_loop(
    served, channel, sensor, monkeypatch
):
    opened: list[can.BusABC] = []
    shut: list[can.BusABC] = []
    real_open, real_shutdown = ft_driver._open_bus, ft_driver._shutdown

    def slow_open(kwargs: dict[str, Any]) -> can.BusABC:
        if opened:
            time.sleep(0.6)  # a socket connect to a host that does not answer at once
        bus = real_open(kwargs)
        opened.append(bus)
        return bus

    def recorded_shutdown(bus: can.BusABC) -> None:
        real_shutdown(bus)
        shut.append(bus)

    monkeypatch.setattr(ft_driver, "_open_bus", slow_open)
    monkeypatch.setattr(ft_driver, "_shutdown", recorded_shutdown)
    ft = FtDriver(virtual(channel))
    await ft.open()
    await ft.next_sample()
    sensor.faults.silent = True
    await wait_event(ft, FtEventKind.LINK_LOST)
    await asyncio.sleep(0.2)  # the reconnect's interval is over: the slow open is running
    gaps: list[float] = []

    async def ticker() -> None:
        last = time.monotonic()
        while True:
            await asyncio.sleep(0.005)
            now = time.monotonic()
            gaps.append(now - last)
            last = now

    ticking = asyncio.create_task(ticker())
    started = time.monotonic()
    await ft.close()
    closed_s = time.monotonic() - started
    await asyncio.sleep(0.05)
    ticking.cancel()
    assert closed_s < 0.3  # the old join waited out the 0.6 s open
    assert max(gaps) < 0.2
    for _ in range(75):  # 1.5 s
        if len(shut) == 2:
            break
        await asyncio.sleep(0.02)
    assert len(opened) == 2  # the first bus and the late one of the cancelled reconnect
    assert shut == opened  # both shut down, the late one by its own thread


async def test_a_send_that_fails_is_an_event_and_polling_goes_on(served, channel):
    with can.Bus(interface="virtual", channel=channel) as bus:
        real_send = bus.send
        timeouts: list[float | None] = []
        failing = False

        def send(msg: can.Message, timeout: float | None = None) -> None:
            timeouts.append(timeout)
            if failing:
                raise can.CanOperationError("write buffer full")
            real_send(msg, timeout)

        bus.send = send  # type: ignore[method-assign]
        async with FtDriver(virtual(channel), bus=bus) as ft:
            await ft.next_sample()
            failing = True
            event = await wait_event(ft, FtEventKind.SEND_FAILED)
            assert isinstance(event.error, DeviceError)
            assert "READ_GAUGES request not sent: write buffer full" in event.message
            failing = False
            await ft.next_sample()
            stats = ft.stats()
        assert set(timeouts) == {0}  # never waits on the event loop
        assert stats.send_failures >= 1
        assert stats.as_dict()["send_failures"] == stats.send_failures


async def test_a_failure_handling_a_frame_is_an_internal_error_not_a_lost_link(ft, monkeypatch):
    await ft.next_sample()
    real = ft._on_gauge_frame
    failures = 2  # one reading: a timeout, the wait for a late reply, then readings again

    def failing(*args: Any) -> None:
        nonlocal failures
        if failures:
            failures -= 1
            raise RuntimeError("a bug")
        real(*args)

    monkeypatch.setattr(ft, "_on_gauge_frame", failing)
    event = await wait_event(ft, FtEventKind.INTERNAL)
    assert isinstance(event.error, DeviceError)
    assert "a bug" in event.message
    for _ in range(5):  # the reader goes on (the readings that lost frames time out first)
        await ft.next_sample(timeout_s=1.0)
    kinds = {e.kind for e in ft.pending_events()}
    assert FtEventKind.LINK_LOST not in kinds
    stats = ft.stats()
    assert stats.internal_errors == 2
    assert stats.link_losses == 0
    assert stats.link_up


async def test_a_failing_supervisor_reports_marks_the_link_down_and_polls_again(ft, monkeypatch):
    await ft.next_sample()
    real = ft._check_link
    failures = 1

    def failing() -> None:
        nonlocal failures
        if failures:
            failures -= 1
            raise RuntimeError("a bug in the poller")
        real()

    monkeypatch.setattr(ft, "_check_link", failing)
    event = await wait_event(ft, FtEventKind.INTERNAL)
    assert "a bug in the poller" in event.message
    lost = await wait_event(ft, FtEventKind.LINK_LOST)
    assert "internal error" in lost.message
    await wait_event(ft, FtEventKind.LINK_RESTORED)  # polling again after the interval
    assert ft.fresh().usable
    stats = ft.stats()
    assert stats.internal_errors == 1
    assert stats.link_up


async def test_a_late_reply_is_counted_and_not_taken_for_the_next_request(ft, sensor):
    await ft.next_sample()
    sensor.faults.reply_delay_s = 0.15  # reply timeout 100 ms
    late = await wait_event(ft, FtEventKind.LATE_REPLY)
    assert isinstance(late.error, DeviceTimeoutError)
    assert "ms after a request that timed out: dropped" in late.message
    before = ft.stats()
    await wait_event(ft, FtEventKind.LATE_REPLY)
    after = ft.stats()
    assert after.received == before.received  # each reply is late: none is the next one's
    assert after.late_replies >= 2
    assert after.timeouts > before.timeouts
    sensor.faults.reply_delay_s = 0.0
    await ft.next_sample(timeout_s=3.0)
    assert ft.stats().latency.max_s < 0.1


async def test_event_logging_is_rate_limited_per_kind_and_no_event_is_lost(
    ft, channel, monkeypatch, caplog
):
    monkeypatch.setattr(device_base, "LOG_INTERVAL_S", 0.3)
    caplog.set_level(logging.INFO, logger=ft_driver.__name__)
    bad = can.Message(arbitration_id=0x207, is_extended_id=False, data=b"\x00" * 5)
    with can.Bus(interface="virtual", channel=channel) as other:
        for _ in range(50):
            other.send(bad)
        for _ in range(100):
            if ft.stats().protocol_errors == 50:
                break
            await asyncio.sleep(0.01)
        lines = [r.getMessage() for r in caplog.records if "ft: protocol" in r.getMessage()]
        assert len(lines) == 1  # one line for a burst of 50
        await asyncio.sleep(0.35)
        other.send(bad)
        for _ in range(100):
            if ft.stats().protocol_errors == 51:
                break
            await asyncio.sleep(0.01)
    lines = [r.getMessage() for r in caplog.records if "ft: protocol" in r.getMessage()]
    assert len(lines) == 2
    assert lines[1].endswith("(49 more not logged)")
    assert ft.stats().protocol_errors == 51  # every event counted
    kinds = [e.kind for e in ft.pending_events()]
    assert kinds.count(FtEventKind.PROTOCOL) == 51  # and queued


async def test_next_sample_with_a_zero_timeout_does_not_wait(ft):
    await ft.next_sample()
    started = time.monotonic()
    with pytest.raises(DeviceTimeoutError, match="within 0 ms"):
        await ft.next_sample(timeout_s=0)
    assert time.monotonic() - started < 0.05  # not the default 100 ms + a period
