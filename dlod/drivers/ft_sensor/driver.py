"""The F/T sensor driver: NETCANOEM over any python-can bus, on asyncio.

::

    async with FtDriver(config) as ft:
        await ft.tare()
        sample = await ft.next_sample()
        sample.tared.force_n  # N, sensor frame S

Frames arrive through ``can.Notifier(bus, [listener], loop=loop)`` (a reader thread for
socketcand and virtual, the loop's selector for buses with a file descriptor such as slcan);
every frame is handled on the event loop and stamped there with ``time.monotonic()``.

Start-up (ATI manual 10.1): set the calibration slot and check the echo, read the six matrix
rows, CpF/CpT, unit codes, serial number and firmware; then poll at ``poll_rate_hz`` (one
request in flight, reply timeout ``reply_timeout_s``; after a timeout the next request waits
one more timeout for the late reply, which is counted and dropped, since the board's replies
carry no tag) or stream (not ATI, opcode 0xA).

What goes wrong is an :class:`FtEvent` (in :meth:`~dlod.drivers.base.Device.next_event`, to
the event listeners and in the log), never an exception in a task: reply timeouts
(:class:`~dlod.errors.DeviceTimeoutError`), a reading that lost a frame, critical status bits,
saturation, requests the bus did not take (``bus.send(msg, timeout=0)`` on the loop), frames
that are not the protocol (:class:`~dlod.errors.ProtocolError`), link lost
(:class:`~dlod.errors.LinkLostError`: silence for ``link_lost_s`` or a bus error; a bus the
driver opened is reopened and the start-up repeated every ``reconnect_interval_s``) and link
restored. :meth:`~dlod.drivers.base.Device.fresh` raises LinkLostError when the newest sample
is older than ``stale_max_age_s``.
"""

from __future__ import annotations

import asyncio
import contextlib
import enum
import logging
import math
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar

import can
import numpy as np

from dlod.detect.filters import MovingAverage
from dlod.drivers.base import Device, DeviceEvent
from dlod.drivers.ft_sensor import codec
from dlod.drivers.ft_sensor.codec import (
    DEVICE,
    Calibration,
    CalibrationEcho,
    CountsPerUnit,
    Firmware,
    FloatArray,
    GaugeAssembler,
    GaugeReading,
    Gauges,
    GaugesFirst,
    GaugesSecond,
    MatrixPart,
    MatrixRow,
    Reply,
    SerialNumber,
    Status,
    UnitCodes,
    Wrench,
)
from dlod.drivers.ft_sensor.config import FilterConfig, FtConfig, GravityConfig
from dlod.drivers.stats import DeviceStats, LatencyStats, RateMeter, age_s
from dlod.errors import DeviceError, DeviceTimeoutError, LinkLostError, ProtocolError

_log = logging.getLogger(__name__)
_T = TypeVar("_T")
_R = TypeVar("_R", bound=Reply)
NO_STATUS = Status(0)

STOP_TIMEOUT_S = 1.0
"""Longest wait for the notifier's reader thread at close (it wakes every 0.1 s)."""
RESET_SILENCE_S = 0.02
"""Wait after a reset before talking to the board (it is deaf for about 10 ms)."""
SERVER_CHECK_TIMEOUT_S = 1.0
"""Longest wait for a socketcand server to accept a connection before the bus is opened."""
NOTIFIER_TIMEOUT_S = 0.05
"""How often a notifier thread looks at its stop flag."""


class FtEventKind(enum.Enum):
    """What happened."""

    TIMEOUT = "timeout"  # no reading within the reply timeout
    INCOMPLETE = "incomplete"  # a reading lost one of its two frames
    STATUS = "status"  # the status word changed (error set when critical bits are set)
    SATURATED = "saturated"  # a gauge reads its limit: the samples are unusable
    JUMP = "jump"  # a gauge moved more than gauge_jump_counts between two readings
    PROTOCOL = "protocol"  # a frame with the sensor's id that is no reply
    SEND_FAILED = "send_failed"  # a request not put on the bus (buffer full, link down)
    INTERNAL = "internal"  # the driver failed handling a frame or in its supervisor (a bug)
    LATE_REPLY = "late_reply"  # a gauge reading after its request timed out (dropped)
    LINK_LOST = "link_lost"
    LINK_RESTORED = "link_restored"


@dataclass(frozen=True)
class FtEvent(DeviceEvent):
    """One event; ``error`` is set for every problem (not for LINK_RESTORED or a cleared status),
    ``status`` is the status word of a STATUS event."""

    status: Status = NO_STATUS


@dataclass(frozen=True)
class FtSample:
    """One reading, stamped with the monotonic time its last frame reached the event loop.

    All wrenches are in the sensor frame S, forces in N, moments in N·m, as the tool loads the
    sensor. ``raw`` is ``C · sg / Cp`` with the gauge offsets in it; ``tared`` is raw minus the
    bias and minus the tool's gravity (when configured); ``filtered`` is tared through the
    configured filter (equal to tared without one). ``bus_timestamp_s`` is the interface's
    own stamp (wall time for socketcand, slcan and virtual; the kernel's for socketcan).
    """

    stamp_s: float
    sequence: int
    status: Status
    gauges: Gauges
    saturated: tuple[int, ...]  # indices of saturated gauges
    raw: Wrench
    tared: Wrench
    filtered: Wrench
    bus_timestamp_s: float = 0.0  # the interface's stamp of the last frame (its own clock)

    @property
    def critical(self) -> Status:
        """Critical status bits set in this sample."""
        return self.status & codec.CRITICAL

    @property
    def usable(self) -> bool:
        """No critical status bit and no saturated gauge."""
        return not self.critical and not self.saturated


@dataclass(frozen=True)
class FtDeviceInfo:
    """What the start-up read from the board."""

    serial_number: str
    firmware: Firmware
    calibration_slot: int
    counts: CountsPerUnit
    units: UnitCodes | None  # None when the board does not answer 0x8 (firmware < 3.7)
    matrix: tuple[MatrixRow, ...]


@dataclass(frozen=True, kw_only=True)
class FtStats(DeviceStats):
    """Live statistics; times in seconds, ``age_s`` infinite before the first sample.

    ``received``: samples; ``interval``: between consecutive samples; ``latency``: poll mode,
    request sent to sample available; stream mode, the interface's stamp of the frame to the
    sample on the loop (wall clock: meaningful when the interface stamps on this machine).
    """

    requests: int
    timeouts: int
    incomplete: int
    protocol_errors: int
    status_changes: int
    saturated_samples: int
    saturations_per_gauge: tuple[int, ...]
    jumps: int
    reconnects: int
    status: Status
    send_failures: int  # requests the bus did not take (SEND_FAILED events)
    internal_errors: int  # the driver's own failures (INTERNAL events)
    late_replies: int  # poll mode: readings after their request timed out (dropped)

    def as_dict(self) -> dict[str, object]:
        """As :meth:`DeviceStats.as_dict`, with the status word's flags by name."""
        return super().as_dict() | {
            "status": int(self.status),
            "status_flags": status_names(self.status),
        }


def status_names(status: Status) -> list[str]:
    """The names of the bits set in ``status``."""
    return [flag.name or str(int(flag)) for flag in Status if flag in status]


def gravity_wrench(gravity: GravityConfig | None, gravity_s_m_s2: FloatArray) -> FloatArray:
    """The tool's weight as the sensor reads it: ``F = m·g_S``, ``T = c × F`` (frame S)."""
    if gravity is None:
        return np.zeros(6)
    force = gravity.tool_mass_kg * gravity_s_m_s2
    moment = np.cross(np.asarray(gravity.centre_of_mass_m, dtype=np.float64), force)
    return np.concatenate([force, moment])


class WrenchFilter:
    """The configured smoothing: a moving average over N samples or a first-order low pass."""

    def __init__(self, config: FilterConfig) -> None:
        self._config = config
        self._averages = [MovingAverage(config.window_samples) for _ in range(6)]
        self._state: FloatArray | None = None
        self._stamp_s = 0.0

    def step(self, wrench: FloatArray, stamp_s: float) -> FloatArray:
        """The filtered wrench after one more sample at ``stamp_s``."""
        if self._config.kind == "moving_average":
            return self._moving_average(wrench)
        if self._config.kind == "low_pass":
            return self._low_pass(wrench, stamp_s)
        return wrench

    def reset(self) -> None:
        """Forget the history (after a tare or a reconnect)."""
        for average in self._averages:
            average.reset()
        self._state = None

    def _moving_average(self, wrench: FloatArray) -> FloatArray:
        """Mean of the last window_samples wrenches (one O(1) average per component)."""
        return np.array([a.update(float(x)) for a, x in zip(self._averages, wrench, strict=True)])

    def _low_pass(self, wrench: FloatArray, stamp_s: float) -> FloatArray:
        """First order, time constant 1/(2π fc), exact for the actual sample interval."""
        if self._state is None:
            self._state, self._stamp_s = wrench, stamp_s
            return wrench
        dt_s = max(stamp_s - self._stamp_s, 0.0)
        alpha = 1.0 - math.exp(-2.0 * math.pi * self._config.cutoff_hz * dt_s)
        self._state = self._state + alpha * (wrench - self._state)
        self._stamp_s = stamp_s
        return self._state


class _LinkDownError(LinkLostError):
    """The link went while the driver used it; the supervisor takes over (a LinkLostError
    for callers of the public API, such as :meth:`FtDriver.reset_board`)."""

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(DEVICE, reason)


@dataclass
class _Waiter:
    """A start-up request waiting for ``count`` replies of one type."""

    kind: type[object]
    count: int
    future: asyncio.Future[list[Reply]]
    replies: list[Reply] = field(default_factory=list)


class _Notifier(can.Notifier):
    """can.Notifier that reports a failing bus once instead of raising in its reader.

    python-can 4.6.1 raises from the loop's reader callback every time a dead descriptor is
    readable (slcan unplugged: a busy loop of logged errors), and re-raises in its reader
    thread after handing the error to the listeners (an unhandled thread exception).
    """

    def _on_message_available(self, bus: can.BusABC) -> None:
        try:
            super()._on_message_available(bus)
        except Exception as error:  # noqa: BLE001 - handed to the listeners
            if self._loop is not None:
                with contextlib.suppress(Exception):
                    self._loop.remove_reader(bus.fileno())
            self._on_error(error)

    def _rx_thread(self, bus: can.BusABC) -> None:
        with contextlib.suppress(Exception):  # already handed to the listeners on the loop
            super()._rx_thread(bus)


class _Listener(can.Listener):
    """Hands every frame and bus error to the driver, on the event loop."""

    def __init__(self, driver: FtDriver) -> None:
        self._driver = driver

    def on_message_received(self, msg: can.Message) -> None:
        """Handle a frame; the driver's own failure is an INTERNAL event, not a bus error.

        Raised out of here, the notifier would take it for the bus failing (on slcan: the
        reader removed, the link reported lost) although the bus is fine.
        """
        try:
            self._driver._on_frame(msg, time.monotonic())
        except Exception as error:  # noqa: BLE001 - counted and reported; reading goes on
            self._driver._internal_error("handling a frame", error)

    def on_error(self, exc: Exception) -> None:
        self._driver._on_bus_error(exc)

    def stop(self) -> None:
        """Nothing to release."""


_REQUEST_OF: dict[type[Reply], int] = {
    MatrixPart: codec.Opcode.READ_MATRIX_ROW,
    SerialNumber: codec.Opcode.READ_SERIAL,
    CalibrationEcho: codec.Opcode.SET_CALIBRATION,
    CountsPerUnit: codec.Opcode.READ_COUNTS_PER_UNIT,
    UnitCodes: codec.Opcode.READ_UNIT_CODES,
    codec.Diagnostic: codec.Opcode.READ_DIAGNOSTIC,
    Firmware: codec.Opcode.READ_FIRMWARE,
}


class FtDriver(Device[FtSample]):
    """The F/T sensor of the cell over python-can; an async context manager.

    :param config: the ``[ft]`` section.
    :param bus: a bus to use instead of opening ``config.bus`` (the caller keeps it: it is not
        shut down at close and not reopened when the link is lost).
    """

    def __init__(self, config: FtConfig, *, bus: can.BusABC | None = None) -> None:
        super().__init__(DEVICE, _log)
        self.config = config
        self._given_bus = bus
        self._bus: can.BusABC | None = bus
        self._notifier: can.Notifier | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._task: asyncio.Task[None] | None = None
        self.info: FtDeviceInfo | None = None
        self._calibration: Calibration | None = None
        self._assembler = GaugeAssembler()
        self._waiters: dict[int, _Waiter] = {}
        self._reading: asyncio.Future[FtSample] | None = None  # poll: the request in flight
        self._late = asyncio.Event()  # poll: a late reply came (ends the wait for one)
        self._timed_out_s = 0.0  # poll: when the last request was sent that timed out
        self._sample_waiters: list[asyncio.Future[FtSample]] = []
        self._collectors: list[list[FtSample]] = []
        self._callbacks: list[Callable[[FtSample], None]] = []
        self._bias = np.zeros(6)
        self._gravity_s = np.asarray(
            config.gravity.gravity_s_m_s2 if config.gravity else (0.0, 0.0, -9.81),
            dtype=np.float64,
        )
        self._gravity = gravity_wrench(config.gravity, self._gravity_s)
        self._filter = WrenchFilter(config.filter)
        self._latest: FtSample | None = None
        self._sequence = 0
        self._status = Status(0)
        self._saturated = False
        self._link_up = True
        self._bus_error: Exception | None = None
        self._last_rx_s = time.monotonic()
        self._rate = RateMeter()
        self._latency = LatencyStats()
        self._interval = LatencyStats()
        self._counts = {
            "requests": 0,
            "timeouts": 0,
            "protocol_errors": 0,
            "status_changes": 0,
            "saturated_samples": 0,
            "jumps": 0,
            "link_losses": 0,
            "reconnects": 0,
            "incomplete": 0,
            "send_failures": 0,
            "internal_errors": 0,
            "late_replies": 0,
        }
        self._per_gauge = [0] * 6

    # Life cycle

    async def open(self) -> None:
        """Open the bus, run the start-up sequence, start polling or streaming, tare if asked.

        :raises ~dlod.errors.DeviceTimeoutError: the board does not answer a start-up request.
        :raises ~dlod.errors.DeviceError: the bus does not open, or the calibration echo or the
            unit codes are wrong.
        """
        await super().open()

    async def _open(self) -> None:
        self._loop = asyncio.get_running_loop()
        await self._connect()
        self._task = asyncio.create_task(self._run(), name="ft: poll/stream supervisor")
        if self.config.tare_on_start:
            await self.tare()

    async def _close(self) -> None:
        """Stop polling or streaming and release the bus."""
        task, self._task = self._task, None
        while task is not None and not task.done():
            task.cancel()  # again if 3.11's wait_for swallowed it (a reply came at that moment)
            await asyncio.wait([task], timeout=0.1)
        if self.config.mode == "stream" and self._bus is not None and self._link_up:
            self._send(codec.stop_stream(self.config.base_id), quiet=True)
        await self._disconnect()
        for future in self._sample_waiters:
            if not future.done():
                future.set_exception(LinkLostError(DEVICE, "driver closed"))
                future.exception()  # retrieved: nobody may be waiting
        self._sample_waiters.clear()
        self._waiters.clear()

    # Samples

    @property
    def max_age_s(self) -> float:
        """A sample older than ``stale_max_age_s`` is stale."""
        return self.config.stale_max_age_s

    def _newest(self) -> tuple[FtSample, float] | None:
        return None if self._latest is None else (self._latest, self._latest.stamp_s)

    async def next_sample(self, timeout_s: float | None = None) -> FtSample:
        """The next sample to arrive.

        :raises ~dlod.errors.DeviceTimeoutError: none within ``timeout_s`` (default: the reply
            timeout plus one sample period).
        """
        limit_s = timeout_s
        if limit_s is None:
            limit_s = self.config.reply_timeout_s + self.config.sample_period_s
        future: asyncio.Future[FtSample] = self._running_loop().create_future()
        self._sample_waiters.append(future)
        try:
            return await asyncio.wait_for(future, limit_s)
        except TimeoutError:
            raise DeviceTimeoutError(DEVICE, "next sample", limit_s) from None
        finally:
            with contextlib.suppress(ValueError):
                self._sample_waiters.remove(future)

    def add_callback(self, callback: Callable[[FtSample], None]) -> None:
        """Call ``callback(sample)`` on the event loop for every sample (keep it short)."""
        self._callbacks.append(callback)

    # Tare and gravity

    async def tare(self, samples: int | None = None) -> Wrench:
        """Take the bias as the mean of the next ``samples`` usable samples; returns the bias.

        With gravity compensation the tool's current weight is kept out of the bias, so the
        tared wrench stays zero when only the tool's orientation changes.

        :raises ~dlod.errors.DeviceTimeoutError: not enough usable samples in time.
        """
        count = samples or self.config.tare_samples
        limit_s = 2.0 * count * self.config.sample_period_s + 4 * self.config.reply_timeout_s
        collected: list[FtSample] = []
        self._collectors.append(collected)
        try:
            deadline = time.monotonic() + limit_s
            while len(collected) < count:
                if time.monotonic() > deadline:
                    raise DeviceTimeoutError(DEVICE, f"tare ({count} usable samples)", limit_s)
                await asyncio.sleep(self.config.sample_period_s)
        finally:
            self._collectors.remove(collected)
        raw = np.mean([s.raw.as_array() for s in collected[:count]], axis=0)
        self.set_bias(Wrench.from_array(raw - self._gravity))
        return self.bias

    @property
    def bias(self) -> Wrench:
        """The bias subtracted from the raw wrench (N, N·m, frame S)."""
        return Wrench.from_array(self._bias)

    def set_bias(self, bias: Wrench) -> None:
        """Use this bias from the next sample on (restores a tare taken earlier)."""
        self._bias = bias.as_array()
        self._filter.reset()

    def set_gravity(self, gravity_s_m_s2: tuple[float, float, float]) -> None:
        """Gravity in the sensor frame after the tool rotated (no effect without a tool mass)."""
        self._gravity_s = np.asarray(gravity_s_m_s2, dtype=np.float64)
        self._gravity = gravity_wrench(self.config.gravity, self._gravity_s)

    # Board commands

    async def read_diagnostic(self, index: int) -> int:
        """Diagnostic ADC ``index`` in counts (2 thermistor, 3 power; firmware >= 3.8).

        :raises ~dlod.errors.DeviceTimeoutError: no reply.
        """
        request = codec.read_diagnostic(index, self.config.base_id)
        return (await self._ask_one(request, codec.Diagnostic)).counts

    async def reset_board(self) -> FtDeviceInfo:
        """Reset the board (opcode 0xC), wait out its silence and repeat the start-up.

        The board forgets its calibration slot and stream on a reset; polling goes on, and the
        readings it misses meanwhile are reply timeouts.

        :raises ~dlod.errors.DeviceTimeoutError: the board does not come back.
        """
        self._send(codec.reset(self.config.base_id))
        await asyncio.sleep(RESET_SILENCE_S)
        self.info = await self._start_up()
        if self.config.mode == "stream":
            self._send(codec.start_stream(self.config.stream_wire_ms, self.config.base_id))
        return self.info

    # Events and statistics

    def stats(self) -> FtStats:
        """The statistics now."""
        c = self._counts
        return FtStats(
            device=self.name,
            link_up=self._link_up and self.is_open,
            received=self._rate.count,
            rate_hz=self._rate.rate_hz(),
            age_s=age_s(self._latest.stamp_s if self._latest else None),
            interval=self._interval.summary(),
            latency=self._latency.summary(),
            link_losses=c["link_losses"],
            dropped_events=self._dropped_events,
            requests=c["requests"],
            timeouts=c["timeouts"],
            incomplete=c["incomplete"],
            protocol_errors=c["protocol_errors"],
            status_changes=c["status_changes"],
            saturated_samples=c["saturated_samples"],
            saturations_per_gauge=tuple(self._per_gauge),
            jumps=c["jumps"],
            reconnects=c["reconnects"],
            status=self._status,
            send_failures=c["send_failures"],
            internal_errors=c["internal_errors"],
            late_replies=c["late_replies"],
        )

    # Connection and start-up

    async def _connect(self) -> None:
        """Open the bus (unless given), attach the notifier, run the start-up sequence."""
        if self._given_bus is None:
            kwargs = self.config.bus.kwargs()
            try:
                self._bus = await _in_thread(lambda: _open_bus(kwargs), "ft: open bus", _shutdown)
            except (can.CanError, OSError, ValueError) as error:
                raise DeviceError(DEVICE, f"cannot open the bus {kwargs}: {error}") from error
        if self._bus is None:
            raise DeviceError(DEVICE, "no bus")
        self._bus_error = None
        self._notifier = _Notifier(
            self._bus, [_Listener(self)], timeout=NOTIFIER_TIMEOUT_S, loop=self._running_loop()
        )
        self._assembler.reset()
        self.info = await self._start_up()
        self._last_rx_s = time.monotonic()

    async def _disconnect(self) -> None:
        """Detach the notifier; shut down the bus if the driver opened it."""
        notifier, self._notifier = self._notifier, None
        bus = None
        if self._given_bus is None and self._bus is not None:
            bus, self._bus = self._bus, None
        if notifier is not None:
            # The loop's readers (buses with a descriptor, such as slcan) go here, on the loop:
            # notifier.stop() would remove them from its thread, and a cancelled stop would
            # leave them reading a bus that is being shut down.
            for reader in getattr(notifier, "_readers", ()):
                if isinstance(reader, int):
                    with contextlib.suppress(Exception):
                        self._running_loop().remove_reader(reader)
        if notifier is not None or bus is not None:
            # One thread for both: cancelled (close() during a reconnect), it still shuts the
            # bus down after the notifier, while the event loop goes on.
            await _in_thread(lambda: _release(notifier, bus), "ft: release the bus")

    async def _start_up(self) -> FtDeviceInfo:
        """ATI's start-up: calibration (echo checked), rows, CpF/CpT, units, serial, firmware."""
        base, slot = self.config.base_id, self.config.calibration_slot
        if self.config.mode == "stream":
            self._send(codec.stop_stream(base))
        echo = await self._ask_one(codec.set_calibration(slot, base), CalibrationEcho)
        if echo.slot != slot:
            raise DeviceError(DEVICE, f"calibration echo is slot {echo.slot}, not {slot}")
        rows = []
        for row in range(6):
            parts = await self._ask(codec.read_matrix_row(row, base), MatrixPart, 3)
            rows.append(codec.join_matrix_row([p for p in parts if isinstance(p, MatrixPart)]))
        counts = await self._ask_one(codec.read_counts_per_unit(base), CountsPerUnit)
        units = await self._units()
        serial = await self._ask_one(codec.read_serial(base), SerialNumber)
        firmware = await self._ask_one(codec.read_firmware(base), Firmware)
        self._calibration = Calibration(rows, counts)
        return FtDeviceInfo(serial.text, firmware, slot, counts, units, tuple(rows))

    async def _units(self) -> UnitCodes | None:
        """The unit codes; N and N·m or a DeviceError; None from boards that do not answer."""
        try:
            units = await self._ask_one(codec.read_unit_codes(self.config.base_id), UnitCodes)
        except DeviceTimeoutError:
            _log.warning("ft: no unit codes (firmware < 3.7?): assuming N and N·m")
            return None
        if not units.si:
            raise DeviceError(DEVICE, f"units are codes {units.force}/{units.torque}, not N/N·m")
        return units

    async def _ask_one(self, request: codec.Request, kind: type[_R]) -> _R:
        """Send a request and wait for its one reply."""
        (reply,) = await self._ask(request, kind, 1)
        if not isinstance(reply, kind):  # _on_reply hands out only this kind
            raise ProtocolError(DEVICE, f"{reply!r} is no {kind.__name__}")
        return reply

    async def _ask(self, request: codec.Request, kind: type[object], count: int) -> list[Reply]:
        """Send a request and wait for its ``count`` replies, retrying on a timeout."""
        opcode = request.arbitration_id & 0xF
        for attempt in range(self.config.start_up_retries + 1):
            future: asyncio.Future[list[Reply]] = self._running_loop().create_future()
            self._waiters[opcode] = _Waiter(kind, count, future)
            try:
                self._send(request)
                return await asyncio.wait_for(future, self.config.reply_timeout_s)
            except TimeoutError:
                self._counts["timeouts"] += 1
                _log.info("ft: no reply to %s (attempt %d)", codec.Opcode(opcode).name, attempt + 1)
            finally:
                self._waiters.pop(opcode, None)
        raise DeviceTimeoutError(DEVICE, codec.Opcode(opcode).name, self.config.reply_timeout_s)

    def _send(self, request: codec.Request, *, quiet: bool = False) -> bool:
        """Put a request on the bus without waiting (on the event loop); False if it failed.

        ``send(msg, timeout=0)``: slcan writes without waiting for the port (a full one is
        a failure); a socketcand bus the driver opened has a non-blocking socket (see
        :func:`_open_bus`). A failure is a SEND_FAILED event, never an exception: polling
        goes on at its next deadline, a start-up request waits out its reply timeout, and a
        link that stays dead is lost by its silence or by the notifier's bus error.
        """
        if self._bus is None:
            raise _LinkDownError("no bus")
        msg = can.Message(
            arbitration_id=request.arbitration_id, is_extended_id=False, data=request.data
        )
        try:
            self._bus.send(msg, timeout=0)
        except (can.CanError, OSError) as error:  # CanOperationError is a CanError
            if not quiet:
                self._counts["send_failures"] += 1
                opcode = codec.Opcode(request.arbitration_id & 0xF).name
                failure = DeviceError(DEVICE, f"{opcode} request not sent: {error}")
                self._event(FtEventKind.SEND_FAILED, str(failure), failure)
            return False
        self._counts["requests"] += 1
        return True

    # Supervision

    async def _run(self) -> None:
        """Poll or stream; on a lost link reopen the bus (if the driver's own) and start again."""
        while not self._closed:
            try:
                try:
                    if self.config.mode == "stream":
                        await self._stream()
                    else:
                        await self._poll()
                except _LinkDownError as down:
                    self._lose_link(down.reason)
                    if self._given_bus is None:
                        await self._reconnect()
                    else:
                        await asyncio.sleep(self.config.reconnect_interval_s)
            except Exception as error:  # noqa: BLE001 - a bug must not end the polling silently
                self._internal_error("in the poll/stream supervisor", error)
                self._lose_link(f"internal error: {error!r}")
                await asyncio.sleep(self.config.reconnect_interval_s)

    async def _poll(self) -> None:
        """One gauge request in flight at a time, on absolute deadlines at poll_rate_hz."""
        period_s = 1.0 / self.config.poll_rate_hz
        timeout_s = self.config.reply_timeout_s
        deadline = time.monotonic()
        while not self._closed:
            self._check_link()
            self._reading = self._running_loop().create_future()
            self._late.clear()
            sent_s = time.monotonic()
            try:
                if self._send(codec.read_gauges(self.config.base_id)):
                    sample = await asyncio.wait_for(self._reading, timeout_s)
                    self._latency.add(sample.stamp_s - sent_s)
            except TimeoutError:
                self._reading = None  # a reading from now on is late, not the next one's
                self._timed_out_s = sent_s
                self._timeout(f"no gauge reading within {timeout_s * 1e3:.0f} ms", timeout_s)
                # The reply may still come: wait one more timeout for it before the next
                # request, so that it is not taken for the next one's (the board has no tags).
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(self._late.wait(), timeout_s)
            finally:
                self._reading = None
            deadline += period_s
            now = time.monotonic()
            if deadline < now - period_s:
                deadline = now  # far behind (a timeout): start the schedule again
            await asyncio.sleep(max(0.0, deadline - now))

    async def _stream(self) -> None:
        """Start the stream, then watch it: a silent reply timeout restarts it."""
        timeout_s = max(self.config.reply_timeout_s, 3 * self.config.sample_period_s)
        self._send(codec.start_stream(self.config.stream_wire_ms, self.config.base_id))
        while not self._closed:
            await asyncio.sleep(timeout_s / 2)
            self._check_link()
            if time.monotonic() - self._last_rx_s > timeout_s:
                self._timeout(f"stream silent for {timeout_s * 1e3:.0f} ms", timeout_s)
                self._send(codec.start_stream(self.config.stream_wire_ms, self.config.base_id))

    def _check_link(self) -> None:
        """Raise _LinkDownError on a bus error, or after link_lost_s without a reading."""
        if self._bus_error is not None:
            error, self._bus_error = self._bus_error, None
            if self._link_up:
                raise _LinkDownError(f"bus error: {error}")
        silence_s = time.monotonic() - self._last_rx_s
        if self._link_up and silence_s > self.config.link_lost_s:
            raise _LinkDownError(f"no reading for {silence_s * 1e3:.0f} ms")

    def _lose_link(self, reason: str) -> None:
        """Report the link lost (once until it is back)."""
        self._assembler.reset()
        if not self._link_up:
            return
        self._link_up = False
        self._counts["link_losses"] += 1
        silence_s = time.monotonic() - self._last_rx_s
        error = LinkLostError(DEVICE, f"link lost: {reason}", silence_s)
        self._event(FtEventKind.LINK_LOST, str(error), error)

    async def _reconnect(self) -> None:
        """Reopen the bus and redo the start-up every reconnect_interval_s until it works."""
        while not self._closed:
            await self._disconnect()
            await asyncio.sleep(self.config.reconnect_interval_s)
            try:
                await self._connect()
            except DeviceError as error:  # _LinkDownError included
                _log.info("ft: reconnect failed: %s", error)
                continue
            self._counts["reconnects"] += 1
            self._filter.reset()
            return

    def _timeout(self, message: str, timeout_s: float) -> None:
        """Count a reply timeout and report it."""
        self._counts["timeouts"] += 1
        error = DeviceTimeoutError(DEVICE, "gauge reading", timeout_s)
        if self._assembler.holding:
            self._assembler.reset()
            self._incomplete()
        self._event(FtEventKind.TIMEOUT, message, error)

    def _event(
        self,
        kind: FtEventKind,
        message: str,
        error: DeviceError | None = None,
        status: Status = NO_STATUS,
    ) -> None:
        """Record an event (the base class keeps, hands on and logs it)."""
        self._emit(FtEvent(DEVICE, kind, message, time.monotonic(), error, status))

    # Frames in (on the event loop)

    def _on_frame(self, msg: can.Message, stamp_s: float) -> None:
        """Decode one frame and dispatch it."""
        if self._closed:
            return
        try:
            reply = codec.decode_frame(
                self.config.base_id,
                msg.arbitration_id,
                bytes(msg.data),
                is_extended_id=msg.is_extended_id,
                is_remote_frame=msg.is_remote_frame or msg.is_error_frame,
            )
        except ProtocolError as error:
            self._counts["protocol_errors"] += 1
            self._event(FtEventKind.PROTOCOL, str(error), error)
            return
        if isinstance(reply, GaugesFirst | GaugesSecond):
            self._on_gauge_frame(reply, stamp_s, msg.timestamp)
        elif reply is not None:
            self._on_reply(reply)

    def _on_reply(self, reply: Reply) -> None:
        """Give a start-up reply to the request waiting for it."""
        waiter = self._waiters.get(_REQUEST_OF.get(type(reply), -1))
        if waiter is None or not isinstance(reply, waiter.kind) or waiter.future.done():
            return
        waiter.replies.append(reply)
        if len(waiter.replies) == waiter.count:
            waiter.future.set_result(waiter.replies)

    def _on_gauge_frame(
        self, reply: GaugesFirst | GaugesSecond, stamp_s: float, bus_timestamp_s: float
    ) -> None:
        """Assemble readings; a lost frame is an event."""
        before = self._assembler.incomplete
        reading = self._assembler.feed(reply)
        if self._assembler.incomplete != before:
            self._incomplete()
        if reading is not None and self._calibration is not None:
            self._on_reading(reading, self._calibration, stamp_s, bus_timestamp_s)

    def _late_reply(self, stamp_s: float) -> None:
        """Count, report and drop a reading that came when no request was in flight."""
        self._counts["late_replies"] += 1
        self._late.set()
        error = DeviceTimeoutError(DEVICE, "gauge reading", self.config.reply_timeout_s)
        message = "gauge reading with no request in flight: dropped"
        if self._timed_out_s:
            after_ms = (stamp_s - self._timed_out_s) * 1e3
            message = f"gauge reading {after_ms:.0f} ms after a request that timed out: dropped"
        self._event(FtEventKind.LATE_REPLY, message, error)

    def _incomplete(self) -> None:
        """Count and report a reading that lost one of its two frames."""
        self._counts["incomplete"] += 1
        error = ProtocolError(DEVICE, "gauge reading lost one of its two frames")
        self._event(FtEventKind.INCOMPLETE, str(error), error)

    def _on_reading(
        self,
        reading: GaugeReading,
        calibration: Calibration,
        stamp_s: float,
        bus_timestamp_s: float,
    ) -> None:
        """Convert, tare, filter and hand out one reading (poll mode: one that was asked for)."""
        if self.config.mode == "poll" and (self._reading is None or self._reading.done()):
            self._late_reply(stamp_s)
            return
        if self.config.mode == "stream" and bus_timestamp_s > 0.0:
            self._latency.add(max(0.0, time.time() - bus_timestamp_s))
        raw = calibration.wrench(reading.gauges)
        tared = raw - self._bias - self._gravity
        filtered = self._filter.step(tared, stamp_s)
        self._sequence += 1
        sample = FtSample(
            stamp_s,
            self._sequence,
            reading.status,
            reading.gauges,
            reading.saturated,
            Wrench.from_array(raw),
            Wrench.from_array(tared),
            Wrench.from_array(filtered),
            bus_timestamp_s,
        )
        self._account(sample)
        self._hand_out(sample)

    def _account(self, sample: FtSample) -> None:
        """Statistics, link state, status and saturation events for a new sample."""
        if self._latest is not None:
            self._interval.add(sample.stamp_s - self._latest.stamp_s)
            self._check_jump(self._latest.gauges, sample.gauges)
        self._latest = sample
        self._last_rx_s = sample.stamp_s
        self._rate.tick(sample.stamp_s)
        if not self._link_up:
            self._link_up = True
            self._event(FtEventKind.LINK_RESTORED, "link restored: readings again")
        if sample.status != self._status:
            self._status_changed(sample.status)
        if sample.saturated:
            self._counts["saturated_samples"] += 1
            for gauge in sample.saturated:
                self._per_gauge[gauge] += 1
        if bool(sample.saturated) != self._saturated:
            self._saturated = bool(sample.saturated)
            self._saturation_changed(sample.saturated)

    def _check_jump(self, before: Gauges, after: Gauges) -> None:
        """Report a gauge that moved more than gauge_jump_counts since the last reading."""
        limit = self.config.gauge_jump_counts
        if limit is None:
            return
        steps = [abs(b - a) for a, b in zip(before, after, strict=True)]
        gauge = max(range(6), key=steps.__getitem__)
        if steps[gauge] > limit:
            self._counts["jumps"] += 1
            error = DeviceError(DEVICE, f"sg{gauge} jumped {steps[gauge]} counts (limit {limit})")
            self._event(FtEventKind.JUMP, str(error), error)

    def _status_changed(self, status: Status) -> None:
        """Report a new status word; an error when critical bits are set."""
        self._status = status
        self._counts["status_changes"] += 1
        names = ", ".join(status_names(status)) or "none"
        error = None
        if status & codec.CRITICAL:
            critical = ", ".join(status_names(status & codec.CRITICAL))
            error = DeviceError(DEVICE, f"critical status bits: {critical}")
        self._event(FtEventKind.STATUS, f"status {int(status):#06x}: {names}", error, status)

    def _saturation_changed(self, gauges: tuple[int, ...]) -> None:
        """Report the start and the end of a saturation."""
        if gauges:
            which = ", ".join(f"sg{g}" for g in gauges)
            error = DeviceError(DEVICE, f"saturated gauges {which}: samples unusable")
            self._event(FtEventKind.SATURATED, str(error), error)
        else:
            self._event(FtEventKind.SATURATED, "saturation over")

    def _hand_out(self, sample: FtSample) -> None:
        """Wake the poller, the waiters, the tare and the callbacks."""
        if self._reading is not None and not self._reading.done():
            self._reading.set_result(sample)
        for future in self._sample_waiters:
            if not future.done():
                future.set_result(sample)
        self._sample_waiters.clear()
        if sample.usable:
            for collected in self._collectors:
                collected.append(sample)
        for callback in self._callbacks:
            try:
                callback(sample)
            except Exception:  # noqa: BLE001 - a consumer's bug must not stop the driver
                _log.exception("ft: a sample callback failed")

    def _internal_error(self, doing: str, error: Exception) -> None:
        """Count and report the driver's own failure (with its traceback in the log)."""
        self._counts["internal_errors"] += 1
        failure = DeviceError(DEVICE, f"internal error {doing}: {error!r}")
        _log.error("ft: %s", failure, exc_info=error)
        self._event(FtEventKind.INTERNAL, str(failure), failure)

    def _on_bus_error(self, error: Exception) -> None:
        """The notifier's reader met an error: the link is gone (seen by the next check)."""
        self._bus_error = error

    def _running_loop(self) -> asyncio.AbstractEventLoop:
        """The loop the driver started on."""
        if self._loop is None:
            raise self._not_open()
        return self._loop


def _open_bus(kwargs: dict[str, Any]) -> can.BusABC:
    """``can.Bus(**kwargs)``; a socketcand server is tried first with one quick connect.

    python-can 4.6.1's socketcand client retries a refused connect in a busy loop for 10 s,
    logging a warning each time; a missing server is found here in one attempt instead.
    """
    if kwargs["interface"] == "socketcand":
        address = (kwargs["host"], kwargs["port"])
        socket.create_connection(address, timeout=SERVER_CHECK_TIMEOUT_S).close()
    bus = can.Bus(**kwargs)
    sock = getattr(bus, "_SocketCanDaemonBus__socket", None)
    if isinstance(sock, socket.socket):
        # python-can 4.6.1's socketcand send ignores its timeout and sendall()s on a blocking
        # socket (waiting for TCP buffer space, on the event loop). Non-blocking, a full buffer
        # is an error instead; its reader select()s before every recv, so it is unaffected.
        sock.settimeout(0.0)
    return bus


def _release(notifier: can.Notifier | None, bus: can.BusABC | None) -> None:
    """Stop the notifier, then shut the bus down (blocking; either may be None)."""
    try:
        if notifier is not None:
            notifier.stop(STOP_TIMEOUT_S)
    except Exception as error:  # noqa: BLE001 - the bus is shut down all the same
        _log.info("ft: notifier stop failed: %s", error)
    finally:
        if bus is not None:
            _shutdown(bus)


def _shutdown(bus: can.BusABC) -> None:
    """Shut a bus down even when its link is dead (blocking: pyserial sleeps 0.3 s).

    python-can 4.6.1's slcan bus writes ``C`` before closing its port: on an unplugged adapter
    the write fails and the port stays open. pyserial 3.5's ``socket://`` port skips closing
    its socket when ``shutdown()`` fails on a connection the peer dropped. Both are closed here.
    """
    port = getattr(bus, "serialPortOrig", None)
    sock = getattr(port, "_socket", None)
    try:
        bus.shutdown()
    except (can.CanError, OSError) as error:
        _log.info("ft: bus shutdown failed: %s", error)
        with contextlib.suppress(Exception):
            port.close()  # type: ignore[union-attr]
    if sock is not None:
        sock.close()


async def _in_thread(
    function: Callable[[], _T], name: str, discard: Callable[[_T], None] | None = None
) -> _T:
    """Run a blocking call in a short-lived named daemon thread and await its result.

    The event loop never waits for the thread: when the await is cancelled the call goes on
    in its thread, which ends by itself when the call returns; ``discard(result)`` then
    releases what the call produced (in that thread), since nobody takes the result.
    """
    loop = asyncio.get_running_loop()
    future: asyncio.Future[_T] = loop.create_future()
    lock = threading.Lock()
    returned: list[_T] = []  # the result once the call returned and the await still waits
    abandoned = False  # the await was cancelled

    def target() -> None:
        try:
            result = function()
        except BaseException as error:  # noqa: BLE001 - handed to the awaiting task
            with lock:
                if abandoned:
                    _log.info("ft: %s failed after it was cancelled: %s", name, error)
                    return
            with contextlib.suppress(RuntimeError):  # the loop closed meanwhile
                loop.call_soon_threadsafe(_settle, future, None, error)
            return
        with lock:
            left = abandoned
            if not left:
                returned.append(result)
        if not left:
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(_settle, future, result, None)
        elif discard is not None:
            discard(result)

    thread = threading.Thread(target=target, name=name, daemon=True)
    thread.start()
    try:
        result = await future
    except asyncio.CancelledError:
        with lock:
            abandoned = True
            late = list(returned)  # returned just before the cancel: its settle comes too late
        if late and discard is not None:
            threading.Thread(target=discard, args=(late[0],), name=name, daemon=True).start()
        raise
    thread.join()  # at once: the thread ends right after handing the result over
    return result


def _settle(future: asyncio.Future[_T], result: _T | None, error: BaseException | None) -> None:
    """Complete a future unless it was cancelled."""
    if future.done():
        return
    if error is not None:
        future.set_exception(error)
    else:
        future.set_result(result)  # type: ignore[arg-type]
