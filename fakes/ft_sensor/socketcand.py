"""A socketcand-compatible hub on 127.0.0.1: one CAN bus shared by processes, no kernel vcan.

The text protocol of linux-can/socketcand as python-can's ``socketcand`` client speaks it
(protocols.md section 3). Server ``< hi >``; client ``< open BUS >``, server ``< ok >`` (or
``< error could not open bus >`` and close); client ``< rawmode >``, server ``< ok >``. Then
``< send 200 0  >`` from a client is a frame on the bus, and every frame reaches every other
raw-mode client as ``< frame 200 1700000000.000000 0102FF >`` (the space before ``>`` stays for
an empty frame), never the sender. ``< echo >`` is echoed, ``< bcmmode >`` leaves raw mode;
anything else gets ``< error unknown command >``, a malformed ``send`` is dropped, bytes
outside ``< >`` are discarded, and an element longer than MAX_ELEMENT_BYTES closes the
connection. Frames for a client that has just entered raw mode are held for JOIN_DELAY_S. BCM
mode's cyclic jobs and filters are not implemented.

The fake sensor, when given, is a participant of the bus: it sees every client's frame and its
replies go to every raw-mode client.
"""

from __future__ import annotations

import asyncio
import enum
import logging
import re
import socket
import struct
import time
from typing import cast

import can

from fakes.ft_sensor._loop import DueTimer, LoopServer, log_errors
from fakes.ft_sensor.device import Clock, FakeFtSensor

DEFAULT_PORT = 29536
MAX_ELEMENT_BYTES = 1024
"""An element ``< ... >`` this long is no protocol (the longest is about 40 bytes): hang up."""
MAX_BACKLOG_BYTES = 1 << 20
"""A client that leaves this much unread is dropped, as a stuck TCP peer would be."""
JOIN_DELAY_S = 0.005
"""Frames for a new raw-mode client are held this long after its ``< ok >`` (none is lost).

python-can reads the ``< ok >`` with a single ``recv`` and fails if a frame came with it; the
delay keeps a busy bus from merging the two. A client's first command proves it has read its
``< ok >`` and ends the hold at once.
"""

_log = logging.getLogger(__name__)
_ID = re.compile(r"[0-9A-Fa-f]{1,8}")
_DLC = re.compile(r"[0-8]")
_BYTE = re.compile(r"[0-9A-Fa-f]{1,2}")


class _Mode(enum.Enum):
    NO_BUS = enum.auto()  # greeted, waiting for ``< open BUS >``
    BCM = enum.auto()  # bus open, not receiving
    RAW = enum.auto()  # receiving every frame (once joined)


def format_frame(msg: can.Message, timestamp_s: float) -> bytes:
    """socketcand's ``< frame ID SECONDS.MICROS DATA >`` for one received frame."""
    ident = f"{msg.arbitration_id:08X}" if msg.is_extended_id else f"{msg.arbitration_id:03X}"
    seconds, micros = divmod(round(timestamp_s * 1e6), 1_000_000)
    return f"< frame {ident} {seconds}.{micros:06d} {msg.data.hex().upper()} >".encode()


def parse_send(element: str) -> can.Message | None:
    """The frame of a ``< send ID DLC B0 B1 ... >`` element; None if it is malformed."""
    tokens = element[1:-1].split()
    if len(tokens) < 3 or tokens[0] != "send":
        return None
    ident, dlc, *data = tokens[1:]
    if not (_ID.fullmatch(ident) and _DLC.fullmatch(dlc) and len(data) == int(dlc)):
        return None
    if not all(_BYTE.fullmatch(token) for token in data):
        return None
    extended = len(ident) == 8
    can_id = int(ident, 16)
    if can_id > (0x1FFFFFFF if extended else 0x7FF):
        return None
    return can.Message(
        arbitration_id=can_id, is_extended_id=extended, data=bytes(int(b, 16) for b in data)
    )


class SocketcandHub(LoopServer):
    """The hub: ``with SocketcandHub(sensor) as hub`` serves on a thread, ``async with`` here.

    Clients connect with ``can.Bus(interface="socketcand", host=hub.host, port=hub.port,
    channel=hub.bus, tcp_tune=True)``. Port 0 (the default) picks a free port. ``clock``
    stamps the frames (wall time, as socketcand's kernel time stamps); the sensor keeps its own.
    """

    def __init__(
        self,
        sensor: FakeFtSensor | None = None,
        *,
        host: str = "127.0.0.1",
        port: int = 0,
        bus: str = "can0",
        clock: Clock = time.time,
        join_delay_s: float = JOIN_DELAY_S,
    ) -> None:
        super().__init__(f"socketcand hub {host}:{port}")
        self.sensor = sensor
        self.bus = bus
        self._host = host
        self._port = port
        self._clock = clock
        self.join_delay_s = join_delay_s
        self._server: asyncio.Server | None = None
        self._timer: DueTimer | None = None
        self._connections: set[_Connection] = set()
        self._members: list[_Connection] = []  # raw-mode clients, in the order they joined

    @property
    def host(self) -> str:
        """The address clients connect to."""
        return self._host

    @property
    def port(self) -> int:
        """The TCP port, known once started."""
        return self._port

    @property
    def client_count(self) -> int:
        """Clients that currently receive the bus's frames."""
        return len(self._members)

    def disconnect_clients(self, *, reset: bool = False) -> None:
        """Hang up on every client (``reset``: with a TCP RST); the hub keeps accepting."""
        self._call(lambda: self._hang_up(reset=reset))

    def send(self, msg: can.Message) -> None:
        """Put a frame on the bus from the hub itself (the sensor sees it too)."""
        self._call(lambda: self._deliver(msg, sender=None))

    async def _open(self) -> None:
        loop = asyncio.get_running_loop()
        self._server = await loop.create_server(
            lambda: _Connection(self), self._host, self._port, reuse_address=True
        )
        self._port = self._server.sockets[0].getsockname()[1]
        if self.sensor is not None:
            self._timer = DueTimer(self.sensor, self._from_sensor, loop)

    def _shut(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
        if self._server is not None:
            self._server.close()
        self._hang_up(reset=False)

    def _hang_up(self, *, reset: bool) -> None:
        for connection in list(self._connections):
            connection.hang_up(reset=reset)
        self._members.clear()

    def _deliver(self, msg: can.Message, sender: _Connection | None) -> None:
        line = format_frame(msg, self._clock())
        for member in list(self._members):
            if member is not sender:
                member.deliver(line)
        if self.sensor is not None and self._timer is not None:
            with log_errors("a frame from a client"):
                self._from_sensor(self.sensor.receive(msg))
            self._timer.poke()

    def _from_sensor(self, frames: list[can.Message]) -> None:
        """The sensor's answer to every member in one write (one syscall, not one per frame)."""
        if not frames:
            return
        lines = b"".join(format_frame(msg, self._clock()) for msg in frames)
        for member in list(self._members):
            member.deliver(lines)

    def _add(self, connection: _Connection) -> None:
        self._connections.add(connection)

    def _join(self, connection: _Connection) -> None:
        if connection not in self._members:
            self._members.append(connection)

    def _leave(self, connection: _Connection) -> None:
        if connection in self._members:
            self._members.remove(connection)

    def _remove(self, connection: _Connection) -> None:
        self._connections.discard(connection)
        self._leave(connection)


class _Connection(asyncio.Protocol):
    """One client: the socketcand state machine of its TCP stream."""

    def __init__(self, hub: SocketcandHub) -> None:
        self._hub = hub
        self._transport: asyncio.Transport | None = None
        self._buffer = bytearray()
        self._mode = _Mode.NO_BUS
        self._held: list[bytes] | None = None  # frames waiting for the end of the join delay
        self._join_handle: asyncio.TimerHandle | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self._transport = cast("asyncio.Transport", transport)
        sock = transport.get_extra_info("socket")
        if sock is not None:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._hub._add(self)
        self.write(b"< hi >")

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_join()
        self._hub._remove(self)

    def data_received(self, data: bytes) -> None:
        self._buffer += data
        while self._transport is not None and not self._transport.is_closing():
            element = self._next_element()
            if element is None:
                return
            self._handle(element)

    def deliver(self, line: bytes) -> None:
        """Send a frame line now, or at the end of the join delay."""
        if self._held is None:
            self.write(line)
        elif sum(map(len, self._held)) < MAX_BACKLOG_BYTES:
            self._held.append(line)

    def write(self, data: bytes) -> None:
        """Send text to the client unless it is gone or far behind."""
        transport = self._transport
        if transport is None or transport.is_closing():
            return
        if transport.get_write_buffer_size() > MAX_BACKLOG_BYTES:
            _log.warning("socketcand hub: dropping a client that does not read")
            transport.abort()
            return
        transport.write(data)

    def hang_up(self, *, reset: bool) -> None:
        """Close the connection (flushing what is queued), or abort it with a TCP RST."""
        self._cancel_join()
        self._hub._leave(self)
        transport = self._transport
        if transport is None:
            return
        if reset:
            sock = transport.get_extra_info("socket")
            if sock is not None:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            transport.abort()
        else:
            transport.close()

    def _next_element(self) -> str | None:
        start = self._buffer.find(b"<")
        if start < 0:
            self._buffer.clear()
            return None
        del self._buffer[:start]
        end = self._buffer.find(b">")
        if end < 0:
            if len(self._buffer) > MAX_ELEMENT_BYTES:
                _log.warning("socketcand hub: element too long, closing the connection")
                self.hang_up(reset=False)
            return None
        element = bytes(self._buffer[: end + 1])
        del self._buffer[: end + 1]
        if len(element) > MAX_ELEMENT_BYTES:
            self.hang_up(reset=False)
            return None
        return element.decode("ascii", errors="replace")

    def _handle(self, element: str) -> None:
        tokens = element[1:-1].split()
        command = tokens[0] if tokens else ""
        if self._mode is _Mode.NO_BUS:
            self._handle_no_bus(command, tokens)
        elif command == "send":
            self._join_now()
            msg = parse_send(element)
            if msg is not None:
                self._hub._deliver(msg, sender=self)
        elif command == "rawmode" and len(tokens) == 1:
            self.write(b"< ok >")
            if self._mode is not _Mode.RAW:
                self._mode = _Mode.RAW
                self._join()
        elif command == "bcmmode" and len(tokens) == 1:
            self.write(b"< ok >")
            self._mode = _Mode.BCM
            self._cancel_join()
            self._held = None
            self._hub._leave(self)
        elif command == "echo" and len(tokens) == 1:
            self._join_now()
            self.write(b"< echo >")
        else:
            self.write(b"< error unknown command >")

    def _handle_no_bus(self, command: str, tokens: list[str]) -> None:
        if command != "open" or len(tokens) != 2:
            self.write(b"< error unknown command >")
        elif tokens[1] != self._hub.bus:
            self.write(b"< error could not open bus >")
            self.hang_up(reset=False)
        else:
            self.write(b"< ok >")
            self._mode = _Mode.BCM

    def _join(self) -> None:
        self._hub._join(self)
        if self._hub.join_delay_s > 0:
            self._held = []
            loop = asyncio.get_running_loop()
            self._join_handle = loop.call_later(self._hub.join_delay_s, self._join_now)

    def _join_now(self) -> None:
        """End the hold: send the held frames, then every frame as it comes."""
        self._cancel_join()
        held, self._held = self._held, None
        for line in held or ():
            self.write(line)

    def _cancel_join(self) -> None:
        if self._join_handle is not None:
            self._join_handle.cancel()
            self._join_handle = None
