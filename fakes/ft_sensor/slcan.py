"""An slcan (Lawicel ASCII) USB-CAN adapter with the fake sensor on its CAN side.

Served on a pty (``can.Bus(interface="slcan", channel=adapter.channel)`` with the pty's path) or
on a TCP port (``channel="socket://127.0.0.1:PORT"``, which pyserial opens as a serial port);
pass ``sleep_after_open=0``. Point to point: one host at a time.

Commands, each ending in CR; the answer is CR for done and BELL for refused, as on a CANUSB:
``S0``-``S9`` and ``sXXYY`` set the bit rate (channel closed); ``O`` opens, ``L`` opens listen
only, ``C`` closes; ``tIIILDD..`` / ``TIIIIIIIILDD..`` / ``rIIIL`` / ``RIIIIIIIIL`` send a frame
(answered ``z`` / ``Z`` + CR; open and not listen only); ``V`` -> ``V1013``, ``N`` -> ``NFT01``,
``F`` -> ``F00`` (status flags); ``Z0``/``Z1`` turn a 4-hex-digit millisecond timestamp on
received frames off/on; ``M``, ``m`` (acceptance code and mask, not applied), ``X``, ``W``,
``U``, ``Q`` are accepted; an empty command (python-can sends one for "no CAN FD data rate") is
accepted. CAN FD (``d``, ``D``, ``b``, ``B``, ``Y``) is refused: a classic adapter.
"""

from __future__ import annotations

import asyncio
import logging
import os
import re
import socket
import time
import tty
from collections.abc import Callable
from typing import Literal, cast

import can

from fakes.ft_sensor._loop import DueTimer, LoopServer, log_errors
from fakes.ft_sensor.device import Clock, FakeFtSensor

OK = b"\r"
ERROR = b"\a"
MAX_LINE_BYTES = 64
"""The longest command is about 30 characters; a longer line is refused as a whole."""
MAX_BACKLOG_BYTES = 1 << 16
"""Output the host leaves unread beyond this is dropped, as an adapter's buffer overflows."""

_log = logging.getLogger(__name__)
_HEX = re.compile(r"[0-9A-Fa-f]*")
_NEEDS_CLOSED = frozenset("SsZMm")
_ACCEPTED = frozenset("XWUQ")

Answer = tuple[bytes, can.Message | None]
"""What one command makes the adapter do: the bytes it answers and the frame it puts on the bus."""


class SlcanSession:
    """The adapter's command interpreter for one host: bytes in, answers and frames out."""

    def __init__(
        self,
        clock: Clock = time.monotonic,
        version: str = "1013",
        serial_number: str = "FT01",
    ) -> None:
        self.is_open = False
        self.listen_only = False
        self.timestamps = False
        self.bitrate_command = "S5"  # 250 kbit/s, the sensor's default
        self._clock = clock
        self._version = version
        self._serial_number = serial_number
        self._line = bytearray()
        self._discarding = False

    def feed(self, data: bytes) -> list[Answer]:
        """Answers to the commands completed by ``data``, in order."""
        answers: list[Answer] = []
        self._line += data.replace(b"\n", b"")
        while (end := self._line.find(OK)) >= 0:
            line = bytes(self._line[:end])
            del self._line[: end + 1]
            if self._discarding:
                self._discarding = False
                answers.append((ERROR, None))
            else:
                answers.append(self._command(line))
        if len(self._line) > MAX_LINE_BYTES:
            self._line.clear()
            self._discarding = True
        return answers

    def encode(self, msg: can.Message) -> bytes | None:
        """A frame from the bus as the host receives it; None while the channel is closed."""
        if not self.is_open:
            return None
        letter = "r" if msg.is_remote_frame else "t"
        if msg.is_extended_id:
            text = f"{letter.upper()}{msg.arbitration_id:08X}{msg.dlc:d}"
        else:
            text = f"{letter}{msg.arbitration_id:03X}{msg.dlc:d}"
        if not msg.is_remote_frame:
            text += msg.data.hex().upper()
        if self.timestamps:
            text += f"{round(self._clock() * 1000) % 60_000:04X}"
        return text.encode() + OK

    def _command(self, line: bytes) -> Answer:
        if not line:
            return OK, None
        try:
            text = line.decode("ascii")
        except UnicodeDecodeError:
            return ERROR, None
        kind, argument = text[0], text[1:]
        if kind in "tTrR":
            return self._transmit(kind, argument)
        if kind in _NEEDS_CLOSED and self.is_open:
            return ERROR, None
        return self._setting(kind, argument), None

    def _setting(self, kind: str, argument: str) -> bytes:
        match kind:
            case "S" if re.fullmatch(r"[0-9]", argument):
                self.bitrate_command = kind + argument
            case "s" if re.fullmatch(r"[0-9A-Fa-f]{4}", argument):
                self.bitrate_command = kind + argument
            case "O" | "L" if not argument and not self.is_open:
                self.is_open, self.listen_only = True, kind == "L"
            case "C" if not argument and self.is_open:
                self.is_open = self.listen_only = False
            case "V" if not argument:
                return f"V{self._version}".encode() + OK
            case "N" if not argument:
                return f"N{self._serial_number}".encode() + OK
            case "F" if not argument and self.is_open:
                return b"F00" + OK
            case "Z" if argument in ("0", "1"):
                self.timestamps = argument == "1"
            case "M" | "m" if re.fullmatch(r"[0-9A-Fa-f]{8}", argument):
                pass
            case _ if kind in _ACCEPTED:
                pass
            case _:
                return ERROR
        return OK

    def _transmit(self, kind: str, argument: str) -> Answer:
        id_digits = 3 if kind in "tr" else 8
        remote = kind in "rR"
        ident, dlc_text, data = (
            argument[:id_digits],
            argument[id_digits:][:1],
            argument[id_digits + 1 :],
        )
        valid = (
            len(ident) == id_digits
            and _HEX.fullmatch(ident) is not None
            and dlc_text.isdigit()
            and int(dlc_text) <= 8
            and _HEX.fullmatch(data) is not None
            and len(data) == (0 if remote else 2 * int(dlc_text))
        )
        if not valid or not self.is_open or self.listen_only:
            return ERROR, None
        can_id = int(ident, 16)
        if (id_digits == 3 and can_id > 0x7FF) or can_id > 0x1FFFFFFF:
            return ERROR, None
        msg = can.Message(
            arbitration_id=can_id,
            is_extended_id=id_digits == 8,
            is_remote_frame=remote,
            dlc=int(dlc_text),
            data=None if remote else bytes.fromhex(data),
            timestamp=self._clock(),
        )
        return (b"z" if id_digits == 3 else b"Z") + OK, msg


class SlcanAdapter(LoopServer):
    """The adapter; ``with SlcanAdapter(sensor) as adapter`` serves on a thread of its own.

    ``link="pty"`` (the default) makes a pseudo-terminal; ``link="tcp"`` listens on
    ``host:port`` (0: a free port). :attr:`channel` is what python-can's slcan bus opens.
    """

    def __init__(
        self,
        sensor: FakeFtSensor | None = None,
        *,
        link: Literal["pty", "tcp"] = "pty",
        host: str = "127.0.0.1",
        port: int = 0,
        clock: Clock = time.monotonic,
    ) -> None:
        super().__init__(f"slcan adapter ({link})")
        self.sensor = sensor
        self._link = link
        self._host = host
        self._port = port
        self._clock = clock
        self._channel = ""
        self._timer: DueTimer | None = None
        self._session: SlcanSession | None = None
        self._write: Callable[[bytes], None] = _discard
        self._pty: _Pty | None = None
        self._server: asyncio.Server | None = None
        self._connection: _TcpConnection | None = None

    @property
    def channel(self) -> str:
        """The pty's path, or ``socket://HOST:PORT``; known once started."""
        return self._channel

    @property
    def session(self) -> SlcanSession | None:
        """The host's session (for a TCP link, of the connected host only)."""
        return self._session

    def disconnect(self) -> None:
        """Drop the TCP host (a pulled USB cable); on a pty, close the channel."""
        self._call(self._disconnect)

    async def _open(self) -> None:
        loop = asyncio.get_running_loop()
        if self.sensor is not None:
            self._timer = DueTimer(self.sensor, self._from_sensor, loop)
        if self._link == "pty":
            self._pty = _Pty(loop, self._from_host)
            self._channel = self._pty.path
            self._session = SlcanSession(self._clock)
            self._write = self._pty.write
        else:
            self._server = await loop.create_server(
                lambda: _TcpConnection(self), self._host, self._port, reuse_address=True
            )
            self._port = self._server.sockets[0].getsockname()[1]
            self._channel = f"socket://{self._host}:{self._port}"

    def _shut(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
        if self._server is not None:
            self._server.close()
        self._disconnect()
        if self._pty is not None:
            self._pty.close()

    def _disconnect(self) -> None:
        if self._connection is not None:
            self._connection.close()
        elif self._session is not None:
            self._session.is_open = False

    def _attach(self, connection: _TcpConnection) -> bool:
        if self._connection is not None:
            return False
        self._connection = connection
        self._session = SlcanSession(self._clock)
        self._write = connection.write
        return True

    def _detach(self, connection: _TcpConnection) -> None:
        if self._connection is connection:
            self._connection = None
            self._session = None
            self._write = _discard

    def _from_host(self, data: bytes) -> None:
        session = self._session
        if session is None:
            return
        for answer, frame in session.feed(data):
            self._write(answer)
            if frame is not None and self.sensor is not None and self._timer is not None:
                with log_errors("a frame from the host"):
                    self._from_sensor(self.sensor.receive(frame))
                self._timer.poke()

    def _from_sensor(self, frames: list[can.Message]) -> None:
        session = self._session
        for msg in frames:
            line = session.encode(msg) if session is not None else None
            if line is not None:
                self._write(line)


def _discard(data: bytes) -> None:
    """Where output goes while no host is attached."""


class _Pty:
    """The adapter's end of a pseudo-terminal; the host opens :attr:`path`."""

    def __init__(self, loop: asyncio.AbstractEventLoop, on_data: Callable[[bytes], None]) -> None:
        self._loop = loop
        self._on_data = on_data
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no CR -> LF: bytes pass unchanged both ways
        os.set_blocking(self._master, False)
        self.path = os.ttyname(self._slave)
        self._out = bytearray()
        self._closed = False
        loop.add_reader(self._master, self._read)

    def write(self, data: bytes) -> None:
        """Queue bytes for the host; drops them if the host has left too much unread."""
        if self._closed:
            return
        if len(self._out) + len(data) > MAX_BACKLOG_BYTES:
            _log.warning("slcan adapter: host does not read, output dropped")
            return
        waiting = bool(self._out)
        self._out += data
        if not waiting:
            self._flush()

    def close(self) -> None:
        """Close both ends; a host still attached gets EIO."""
        if self._closed:
            return
        self._closed = True
        self._loop.remove_reader(self._master)
        self._loop.remove_writer(self._master)
        os.close(self._master)
        os.close(self._slave)

    def _read(self) -> None:
        try:
            data = os.read(self._master, 4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:  # EIO: no host end open (cannot happen while we hold the slave)
            return
        self._on_data(data)

    def _flush(self) -> None:
        try:
            written = os.write(self._master, self._out)
        except (BlockingIOError, InterruptedError):
            written = 0
        del self._out[:written]
        if self._out:
            self._loop.add_writer(self._master, self._flush)
        else:
            self._loop.remove_writer(self._master)


class _TcpConnection(asyncio.Protocol):
    """One host on the TCP link; a second one is hung up on at once."""

    def __init__(self, adapter: SlcanAdapter) -> None:
        self._adapter = adapter
        self._transport: asyncio.Transport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self._transport = cast("asyncio.Transport", transport)
        sock = transport.get_extra_info("socket")
        if sock is not None:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        if not self._adapter._attach(self):
            _log.warning("slcan adapter: a second host connected, hanging up on it")
            transport.close()

    def connection_lost(self, exc: Exception | None) -> None:
        self._adapter._detach(self)

    def data_received(self, data: bytes) -> None:
        if self._adapter._connection is self:
            self._adapter._from_host(data)

    def write(self, data: bytes) -> None:
        """Send bytes to the host unless it is gone or far behind."""
        transport = self._transport
        if transport is None or transport.is_closing():
            return
        if transport.get_write_buffer_size() > MAX_BACKLOG_BYTES:
            _log.warning("slcan adapter: host does not read, output dropped")
            return
        transport.write(data)

    def close(self) -> None:
        """Hang up."""
        if self._transport is not None:
            self._transport.close()
