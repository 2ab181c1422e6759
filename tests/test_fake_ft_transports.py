"""The fake F/T sensor through python-can's own clients: virtual, socketcand and slcan.

Replies are decoded here with struct, from protocols.md section 2. Waits for frames that must
come are generous (they return as soon as the frame is there); waits that must stay empty are
short, and the fakes never depend on them.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import re
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

import can
import numpy as np
import pytest
from can.interfaces.slcan import slcanBus
from numpy.typing import NDArray

from fakes.ft_sensor import (
    FakeFtSensor,
    Opcode,
    SlcanAdapter,
    SlcanSession,
    SocketcandHub,
    Status,
    VirtualBusSensor,
)
from tests.ft_doubles import Clock, Load

COME_S = 2.0  # a frame that must arrive arrives long before this
QUIET_S = 0.05  # how long a bus must stay silent to count as silent


def request(opcode: int, data: bytes = b"", base: int = 0x20) -> can.Message:
    return can.Message(arbitration_id=(base << 4) | opcode, is_extended_id=False, data=data)


def recv_n(bus: can.BusABC, n: int) -> list[can.Message]:
    frames: list[can.Message] = []
    for _ in range(n):
        msg = bus.recv(COME_S)
        assert msg is not None, f"got {len(frames)} of {n} frames: {frames}"
        frames.append(msg)
    return frames


def ids(frames: list[can.Message]) -> list[tuple[int, int]]:
    return [(m.arbitration_id, m.dlc) for m in frames]


def ask(bus: can.BusABC, opcode: int, data: bytes = b"", replies: int = 1) -> list[can.Message]:
    bus.send(request(opcode, data))
    return recv_n(bus, replies)


def gauges(bus: can.BusABC) -> tuple[int, NDArray[np.float64]]:
    first, second = ask(bus, Opcode.READ_GAUGES, replies=2)
    assert ids([first, second]) == [(0x200, 8), (0x201, 6)]
    status, sg0, sg2, sg4 = struct.unpack(">Hhhh", first.data)
    sg1, sg3, sg5 = struct.unpack(">hhh", second.data)
    return status, np.array([sg0, sg1, sg2, sg3, sg4, sg5], dtype=np.float64)


def eventually(condition: Callable[[], bool]) -> None:
    deadline = time.monotonic() + COME_S
    while not condition():
        assert time.monotonic() < deadline, "condition never became true"
        time.sleep(0.001)


def assert_quiet(bus: can.BusABC) -> None:
    assert bus.recv(QUIET_S) is None


def drain(bus: can.BusABC) -> None:
    """Read until the bus has been silent for QUIET_S (bounded)."""
    for _ in range(10_000):
        if bus.recv(QUIET_S) is None:
            return
    pytest.fail("the bus never fell silent")


@pytest.fixture(autouse=True)
def no_leaked_threads_or_files():
    open_before = len(os.listdir("/proc/self/fd"))
    yield
    prefixes = ("socketcand hub", "slcan adapter", "fake F/T sensor")
    assert [t.name for t in threading.enumerate() if t.name.startswith(prefixes)] == []
    assert len(os.listdir("/proc/self/fd")) <= open_before


@pytest.fixture
def load():
    return Load()


@pytest.fixture
def sensor(load):
    return FakeFtSensor(load)


# python-can virtual


@pytest.fixture
def channel(request):
    return f"ft-{request.node.name}"


def test_virtual_bus_answers_in_a_thread(sensor, channel):
    with (
        VirtualBusSensor(sensor, channel),
        can.Bus(interface="virtual", channel=channel) as bus,
    ):
        assert ids(ask(bus, Opcode.READ_FIRMWARE)) == [(0x20F, 4)]
        assert gauges(bus)[0] == 0
        bus.send(request(Opcode.START_STREAM, struct.pack(">H", 2)))
        assert {m.arbitration_id for m in recv_n(bus, 6)} == {0x200, 0x201}
        bus.send(request(Opcode.STOP_STREAM))
        drain(bus)


def test_virtual_bus_served_by_hand_is_deterministic(load, channel):
    clock = Clock(start_s=50.0)
    sensor = FakeFtSensor(load, clock=clock)
    with (
        VirtualBusSensor(sensor, channel, background=False) as served,
        can.Bus(interface="virtual", channel=channel) as bus,
    ):
        bus.send(request(Opcode.START_STREAM, struct.pack(">H", 10)))
        assert served.serve_pending() == 1
        assert ids(recv_n(bus, 2)) == [(0x200, 8), (0x201, 6)]
        clock.advance(0.009)
        served.serve_pending()
        assert bus.recv(0) is None
        clock.advance(0.001)
        served.serve_pending()
        assert ids(recv_n(bus, 2)) == [(0x200, 8), (0x201, 6)]


# socketcand hub


@pytest.fixture
def hub(sensor):
    with SocketcandHub(sensor) as hub:
        yield hub


def client(hub: SocketcandHub) -> can.BusABC:
    return can.Bus(
        interface="socketcand", host=hub.host, port=hub.port, channel=hub.bus, tcp_tune=True
    )


class RawClient:
    """A plain TCP socket speaking (or not) socketcand's text."""

    def __init__(self, hub: SocketcandHub) -> None:
        self.sock = socket.create_connection((hub.host, hub.port), timeout=COME_S)
        self._buffer = b""

    def send(self, data: bytes) -> None:
        self.sock.sendall(data)

    def element(self) -> bytes:
        while b">" not in self._buffer:
            chunk = self.sock.recv(4096)
            assert chunk, f"connection closed; unread: {self._buffer!r}"
            self._buffer += chunk
        end = self._buffer.index(b">") + 1
        element, self._buffer = self._buffer[:end], self._buffer[end:]
        return element

    def handshake(self, bus: str = "can0") -> None:
        assert self.element() == b"< hi >"
        self.send(f"< open {bus} >".encode())
        assert self.element() == b"< ok >"
        self.send(b"< rawmode >")
        assert self.element() == b"< ok >"

    def wait_for_hang_up(self) -> None:
        """Return once the hub has closed the connection (FIN or RST); time out otherwise."""
        with contextlib.suppress(ConnectionResetError):
            while chunk := self.sock.recv(4096):
                self._buffer += chunk

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def raw(hub):
    connection = RawClient(hub)
    yield connection
    connection.close()


def test_handshake_and_frame_text_are_socketcand_s(sensor):
    with SocketcandHub(sensor, clock=lambda: 1_700_000_000.25) as hub:
        raw = RawClient(hub)
        try:
            raw.handshake()
            with client(hub) as bus:
                bus.send(request(Opcode.READ_COUNTS_PER_UNIT))
                assert raw.element() == b"< frame 207 1700000000.250000  >"
                assert raw.element() == b"< frame 207 1700000000.250000 000F4240000F4240 >"
                raw.send(b"< send 20F 0  >")
                assert raw.element() == b"< frame 20F 1700000000.250000 03080001 >"
                own_reply, request_20f, reply_20f = recv_n(bus, 3)
                assert ids([own_reply, request_20f]) == [(0x207, 8), (0x20F, 0)]
                assert request_20f.data == b""  # python-can parses the empty frame
                assert bytes(reply_20f.data) == bytes([3, 8, 0, 1])
                raw.send(b"< send 1FFFFFFF 2 a b >")
                (extended,) = recv_n(bus, 1)
                assert (extended.arbitration_id, extended.is_extended_id) == (0x1FFFFFFF, True)
                assert bytes(extended.data) == b"\x0a\x0b"
                raw.send(b"< echo >")
                assert raw.element() == b"< echo >"
        finally:
            raw.close()


def test_every_opcode_through_python_can(hub):
    expected = [
        (Opcode.READ_GAUGES, b"", [(0x200, 8), (0x201, 6)]),
        (Opcode.READ_MATRIX_ROW, b"\x05", [(0x202, 8), (0x203, 8), (0x204, 8)]),
        (Opcode.READ_SERIAL, b"", [(0x205, 8)]),
        (Opcode.SET_CALIBRATION, b"\x00", [(0x206, 1)]),
        (Opcode.READ_COUNTS_PER_UNIT, b"", [(0x207, 8)]),
        (Opcode.READ_UNIT_CODES, b"", [(0x208, 2)]),
        (Opcode.READ_DIAGNOSTIC, b"\x02", [(0x209, 2)]),
        (Opcode.READ_FIRMWARE, b"", [(0x20F, 4)]),
    ]
    with client(hub) as bus:
        for opcode, data, frames in expected:
            assert ids(ask(bus, opcode, data, len(frames))) == frames, opcode
        row = ask(bus, Opcode.READ_MATRIX_ROW, b"\x05", 3)
        values = [x for m in row for x in struct.unpack(">ff", m.data)]
        assert values == hub.sensor.calibration.matrix[5].tolist()
        assert ask(bus, Opcode.READ_SERIAL)[0].data == b"FTSIM001"
        bus.send(request(Opcode.RESET))
        assert_quiet(bus)


def test_host_start_up_and_conversion_over_the_hub(load, hub):
    with client(hub) as bus:
        assert ask(bus, Opcode.SET_CALIBRATION, b"\x00")[0].data == b"\x00"
        matrix = np.array(
            [
                [x for m in ask(bus, Opcode.READ_MATRIX_ROW, bytes([r]), 3) for x in
                 struct.unpack(">ff", m.data)]
                for r in range(6)
            ]
        )  # fmt: skip
        cpf, cpt = struct.unpack(">II", ask(bus, Opcode.READ_COUNTS_PER_UNIT)[0].data)
        bias = np.mean([gauges(bus)[1] for _ in range(100)], axis=0)
        load.wrench = (-20.0, 4.0, 150.0, -0.5, 2.0, 0.1)
        loaded = np.mean([gauges(bus)[1] for _ in range(50)], axis=0)
    wrench = matrix @ (loaded - bias) / np.array([cpf] * 3 + [cpt] * 3)
    assert wrench == pytest.approx(load.wrench, abs=0.15)


def test_two_clients_see_the_replies_and_never_their_own_frames(hub):
    with client(hub) as first, client(hub) as second:
        first.send(request(Opcode.READ_GAUGES))
        assert ids(recv_n(first, 2)) == [(0x200, 8), (0x201, 6)]
        assert ids(recv_n(second, 3)) == [(0x200, 0), (0x200, 8), (0x201, 6)]
        second.send(request(Opcode.READ_FIRMWARE))
        assert ids(recv_n(second, 1)) == [(0x20F, 4)]
        assert ids(recv_n(first, 2)) == [(0x20F, 0), (0x20F, 4)]
        assert_quiet(first)
        assert_quiet(second)
        assert hub.client_count == 2


def test_a_new_client_gets_the_frames_of_its_first_milliseconds(sensor):
    with SocketcandHub(sensor, join_delay_s=0.2) as hub, client(hub) as asker:
        with client(hub) as listener:
            asker.send(request(Opcode.READ_FIRMWARE))  # while the listener is still held
            assert ids(recv_n(listener, 2)) == [(0x20F, 0), (0x20F, 4)]
        assert ids(recv_n(asker, 1)) == [(0x20F, 4)]


GARBAGE = [
    bytes(range(256)) * 3,
    b"\xff\xfe<\x00\x01\xc3>",
    b"< >",
    b"<>",
    b"< frame 200 1.0 00 >",
    b"< send >",
    b"< send 200 >",
    b"< send 200 9 1 2 3 4 5 6 7 8 9 >",
    b"< send 200 2 1 >",
    b"< send 200 1 100 >",
    b"< send zz 0 >",
    b"< send 800 0 >",
    b"< send 200 -1 >",
    b"< send 200 1 \xff >",
    b"< open can0 >",
    b"< rawmode extra >",
    b"no brackets at all\r\n",
    b"<<<< send 20F 0 >",
]


def test_malformed_client_input_is_ignored_and_the_hub_keeps_serving(hub, raw):
    raw.send(b"\x00\x01 garbage before the handshake >>>")
    raw.handshake()
    with client(hub) as bus:
        for chunk in GARBAGE:
            raw.send(chunk)
        raw.send(b"< echo >")
        elements = []
        while (element := raw.element()) != b"< echo >":
            elements.append(element)
        assert set(elements) <= {b"< error unknown command >"}
        assert_quiet(bus)  # no malformed send reached the bus
        assert ids(ask(bus, Opcode.READ_FIRMWARE)) == [(0x20F, 4)]


def test_overlong_element_closes_the_connection(hub, raw):
    raw.handshake()
    raw.send(b"< send " + b"0" * 5000)
    raw.wait_for_hang_up()
    with client(hub) as bus:
        assert ids(ask(bus, Opcode.READ_FIRMWARE)) == [(0x20F, 4)]


def test_unknown_bus_is_refused(hub, raw):
    assert raw.element() == b"< hi >"
    raw.send(b"< open vcan7 >")
    assert raw.element() == b"< error could not open bus >"
    raw.wait_for_hang_up()


def test_hub_disconnect_hangs_up_and_clients_can_reconnect(hub, raw):
    raw.handshake()
    bus = client(hub)
    try:
        hub.disconnect_clients(reset=True)
        with pytest.raises(can.CanError):
            bus.recv(COME_S)
    finally:
        bus.shutdown()
    raw.wait_for_hang_up()
    assert hub.client_count == 0
    with client(hub) as again:
        assert ids(ask(again, Opcode.READ_FIRMWARE)) == [(0x20F, 4)]
        hub.disconnect_clients()
    raw = RawClient(hub)
    try:
        raw.handshake()
        hub.disconnect_clients()
        raw.wait_for_hang_up()  # an orderly close (FIN) this time
    finally:
        raw.close()


def test_streaming_through_the_hub(hub):
    with client(hub) as bus:
        bus.send(request(Opcode.START_STREAM, struct.pack(">H", 2)))
        frames = recv_n(bus, 8)
        assert {m.arbitration_id for m in frames} == {0x200, 0x201}
        bus.send(request(Opcode.STOP_STREAM))
        drain(bus)
        assert hub.sensor.streaming_period_s is None


def test_reset_silence_over_the_hub_on_a_held_clock(load):
    clock = Clock(start_s=50.0)
    with SocketcandHub(FakeFtSensor(load, clock=clock)) as hub, client(hub) as bus:
        bus.send(request(Opcode.RESET))
        bus.send(request(Opcode.READ_FIRMWARE))
        assert_quiet(bus)
        clock.advance(0.0101)
        assert ids(ask(bus, Opcode.READ_FIRMWARE)) == [(0x20F, 4)]


def test_faults_over_the_hub(hub):
    sensor = hub.sensor
    with client(hub) as bus:
        sensor.faults.drop_second_gauge_frame = True
        assert ids(ask(bus, Opcode.READ_GAUGES)) == [(0x200, 8)]
        assert_quiet(bus)
        sensor.faults.drop_second_gauge_frame = False
        sensor.faults.status_bits = Status.SUPPLY_LOW
        assert gauges(bus)[0] == 0x8020
        sensor.faults.status_bits = 0
        before = np.mean([gauges(bus)[1] for _ in range(20)], axis=0)
        sensor.step_bias([1000.0, 0, 0, 0, 0, -1000.0])
        after = np.mean([gauges(bus)[1] for _ in range(20)], axis=0)
        assert after - before == pytest.approx([1000, 0, 0, 0, 0, -1000], abs=10)
        sensor.faults.silent = True
        bus.send(request(Opcode.READ_GAUGES))
        assert_quiet(bus)
        sensor.faults.silent = False
        sensor.faults.reply_delay_s = 0.02
        assert ids(ask(bus, Opcode.READ_FIRMWARE)) == [(0x20F, 4)]  # sent by the hub's timer


async def test_hub_on_the_running_loop(sensor):
    async with SocketcandHub(sensor) as hub:
        bus = await asyncio.to_thread(client, hub)
        try:
            await asyncio.to_thread(bus.send, request(Opcode.READ_FIRMWARE))
            reply = await asyncio.to_thread(bus.recv, COME_S)
            assert reply is not None
            assert bytes(reply.data) == bytes([3, 8, 0, 1])
        finally:
            await asyncio.to_thread(bus.shutdown)
        hub.close()
        await hub.aclose()  # twice is fine


def test_hub_in_its_own_process():
    command = [sys.executable, "-m", "fakes.ft_sensor", "socketcand", "--port", "0"]
    command += ["--wrench", "0,0,10,0,0,0"]
    with subprocess.Popen(command, stdout=subprocess.PIPE, text=True) as process:
        try:
            assert process.stdout is not None
            line = process.stdout.readline()
            match = re.fullmatch(
                r"fake F/T sensor: socketcand hub on (\S+):(\d+), bus can0\n", line
            )
            assert match, line
            host, port = match[1], int(match[2])
            with can.Bus(
                interface="socketcand", host=host, port=port, channel="can0", tcp_tune=True
            ) as bus:
                assert gauges(bus)[0] == 0
        finally:
            process.send_signal(signal.SIGTERM)
            assert process.wait(COME_S) == 0


def test_close_twice_and_hub_without_sensor():
    with SocketcandHub() as hub, client(hub) as first, client(hub) as second:
        first.send(request(Opcode.READ_GAUGES))
        assert ids(recv_n(second, 1)) == [(0x200, 0)]
        assert_quiet(first)
        hub.close()
    hub.close()


def test_every_transport_closes_twice(sensor):
    hub = SocketcandHub(sensor).start_in_thread()
    adapter = SlcanAdapter(sensor).start_in_thread()
    virtual = VirtualBusSensor(sensor, "ft-closes-twice")
    for server in (hub, adapter, virtual):
        server.close()
        server.close()
    SocketcandHub().close()  # never started


async def test_adapter_on_the_running_loop(sensor):
    async with SlcanAdapter(sensor, link="tcp") as adapter:
        bus = await asyncio.to_thread(slcan, adapter)
        try:
            await asyncio.to_thread(bus.send, request(Opcode.READ_UNIT_CODES))
            reply = await asyncio.to_thread(bus.recv, COME_S)
            assert reply is not None
            assert bytes(reply.data) == b"\x02\x03"
        finally:
            await asyncio.to_thread(bus.shutdown)


# slcan adapter


@pytest.fixture(params=["pty", "tcp"])
def adapter(request, sensor):
    with SlcanAdapter(sensor, link=request.param) as adapter:
        yield adapter


def slcan(adapter: SlcanAdapter, **kwargs: Any) -> slcanBus:
    bus = can.Bus(interface="slcan", channel=adapter.channel, sleep_after_open=0, **kwargs)
    assert isinstance(bus, slcanBus)
    return bus


def test_python_can_slcan_opens_queries_and_talks_to_the_sensor(adapter):
    with slcan(adapter, bitrate=500_000) as bus:
        assert bus.get_version(COME_S) == (10, 13)  # answered after python-can's C, S6, O
        assert bus.get_serial_number(COME_S) == "FT01"
        assert adapter.session is not None
        assert adapter.session.is_open
        assert adapter.session.bitrate_command == "S6"
        assert ids(ask(bus, Opcode.READ_FIRMWARE)) == [(0x20F, 4)]
        status, _ = gauges(bus)
        assert status == 0
        bus.send(request(Opcode.START_STREAM, struct.pack(">H", 2)))
        assert {m.arbitration_id for m in recv_n(bus, 6)} == {0x200, 0x201}
        bus.send(request(Opcode.STOP_STREAM))
        drain(bus)
    # pty: the session lives on, closed by python-can's C; tcp: it ends with the connection
    eventually(lambda: adapter.session is None or not adapter.session.is_open)


def test_slcan_reopens_without_bitrate(adapter):
    for _ in range(2):
        with slcan(adapter) as bus:
            assert ids(ask(bus, Opcode.READ_UNIT_CODES)) == [(0x208, 2)]


def test_slcan_listen_only_does_not_transmit(adapter):
    with slcan(adapter, listen_only=True) as bus:
        eventually(lambda: adapter.session is not None and adapter.session.listen_only)
        bus.send(request(Opcode.READ_FIRMWARE))
        assert_quiet(bus)


def test_slcan_tcp_is_point_to_point_and_can_be_unplugged(sensor):
    with SlcanAdapter(sensor, link="tcp") as adapter:
        port = int(adapter.channel.rsplit(":", 1)[1])
        with socket.create_connection(("127.0.0.1", port), timeout=COME_S) as host:
            host.sendall(b"O\rt20F0\r")
            expected = b"\rz\rt20F403080001\r"
            received = b""
            while len(received) < len(expected):
                received += host.recv(100)
            assert received == expected
            with socket.create_connection(("127.0.0.1", port), timeout=COME_S) as second:
                assert second.recv(100) == b""  # hung up on at once
            adapter.disconnect()  # the USB cable pulled
            assert host.recv(100) == b""
        with slcan(adapter) as bus:  # the next host gets a fresh, working adapter
            assert ids(ask(bus, Opcode.READ_FIRMWARE)) == [(0x20F, 4)]


def test_slcan_pty_streams_reach_nobody_while_closed(sensor):
    with SlcanAdapter(sensor) as adapter:
        with slcan(adapter) as bus:
            bus.send(request(Opcode.START_STREAM, struct.pack(">H", 1)))
            recv_n(bus, 2)
        time.sleep(0.02)  # the stream runs on while no host listens
        with slcan(adapter) as bus:
            bus.send(request(Opcode.STOP_STREAM))
            drain(bus)
            assert ids(ask(bus, Opcode.READ_FIRMWARE)) == [(0x20F, 4)]


@pytest.mark.parametrize(
    ("commands", "answers"),
    [
        (b"S6\rO\r", [b"\r", b"\r"]),
        (b"O\rO\rS6\r", [b"\r", b"\a", b"\a"]),
        (b"C\r", [b"\a"]),
        (b"O\rC\rC\r", [b"\r", b"\r", b"\a"]),
        (b"t2000\r", [b"\a"]),  # closed
        (b"O\rt2000\rt20F0\r", [b"\r", b"z\r", b"z\r"]),
        (b"O\rt20\rt2009\rt20011\rt200112X\rt8000\rt20g0\r", [b"\r"] + [b"\a"] * 6),
        (b"O\rT000002001AB\rr2000\r", [b"\r", b"Z\r", b"z\r"]),
        (b"O\rd2000\rb2000\rY2\r", [b"\r", b"\a", b"\a", b"\a"]),
        (b"V\rN\rF\rO\rF\r", [b"V1013\r", b"NFT01\r", b"\a", b"\r", b"F00\r"]),
        (b"s031C\rZ1\rM00000000\rm00000000\rX\rW\rU\rQ\r\r", [b"\r"] * 9),
        (b"S\rS10\rZ2\rK\r", [b"\a"] * 4),
        (b"\xff\xfe\r" + b"t" * 100 + b"\rV\r", [b"\a", b"\a", b"V1013\r"]),
        (b"O\r\nt2000\r\n", [b"\r", b"z\r"]),
    ],
)
def test_slcan_session_answers_like_a_lawicel_adapter(commands, answers):
    whole = SlcanSession().feed(commands)
    assert [answer for answer, _ in whole] == answers
    one_by_one = SlcanSession()
    assert [a for byte in commands for a, _ in one_by_one.feed(bytes([byte]))] == answers


def test_slcan_session_frames_both_ways():
    session = SlcanSession(clock=lambda: 12.3456)
    assert session.encode(request(Opcode.READ_FIRMWARE)) is None  # closed
    session.feed(b"Z1\rO\r")
    ((answer, frame),) = session.feed(b"t2022AB01\r")
    assert answer == b"z\r"
    assert frame is not None
    assert (frame.arbitration_id, frame.is_extended_id, bytes(frame.data)) == (
        0x202,
        False,
        b"\xab\x01",
    )
    reply = can.Message(arbitration_id=0x20F, is_extended_id=False, data=bytes([3, 8, 0, 1]))
    assert session.encode(reply) == b"t20F403080001" + f"{12346:04X}".encode() + b"\r"
    ((_, remote),) = session.feed(b"R1234ABCD0\r")
    assert remote is not None
    assert (remote.arbitration_id, remote.is_extended_id, remote.is_remote_frame) == (
        0x1234ABCD,
        True,
        True,
    )
    assert re.fullmatch(rb"R1234ABCD0[0-9A-F]{4}\r", session.encode(remote) or b"")
