"""The RSI endpoint: an asyncio UDP socket that answers every robot cycle from a motion command.

::

    async with RsiEndpoint(config, command) as robot:
        await robot.wait_link_up(timeout_s=5.0)
        ...
        state = robot.fresh()  # the newest <Rob>; LinkLostError once the robot went silent

**Timing.** The robot's packets are the robot's clock: each ``<Rob>`` is answered inside
``datagram_received``, with no await, from ``command(state)``, a callable of the control layer
evaluated for that packet's cycle (precompute the trajectory; it must return in microseconds).
If several datagrams are queued when the loop gets to them, only the newest (highest IPOC) is
answered; the others are too late already. While the link is up, a datagram whose IPOC is not
newer than the last answered one is stale (a duplicate or reordered copy, however late): dropped
and counted, never taken for an RSI restart. A new run (new reference, totals from zero) starts
only after the link was lost: ``link_lost_s`` without an accepted packet.

**Corrections** (:class:`Corrector`, pure). ``mode = "relative"``: ``command`` returns this
cycle's increment; None (stalled) sends 0, i.e. holds still. ``mode = "absolute"``: it returns
the offset from the reference, the first full packet's setpoint (ASPos/RSol) or actual position
(AIPos/RIst); the first reply is 0; None repeats the last value (0 would send the robot back to
its start pose). Before a reply leaves, a command that raises or does not give six numbers, and
NaN/inf commands, are refused (the reply holds: relative 0, absolute the last value),
and the total correction, the workspace box and the per-cycle step are clamped, in that order;
each refusal or clamp is an :class:`RsiEvent`, never a silent change.

**Workspace box** (Cartesian only). It is checked against the start TCP (the first full
packet's) plus the correction sent: that assumes the robot moves by the correction only, i.e.
the KRL program holds still while RSI corrects (RSI_MOVECORR, or a WAIT). If the ``<Rob>``
carries RIst, RIst plus this cycle's step is kept inside the box as well, so a program motion
toward a wall is not pushed further; it cannot stop the program's own motion.

**Security.** Only datagrams from ``robot_host`` are answered; without one, the endpoint locks
onto the first sender (address and port) until the link is declared lost. Other senders are
dropped and counted.

**Supervision.** Inter-arrival times, receive-to-send latency, growth of ``Delay D`` (late
answers the robot counted), link lost after ``link_lost_s`` of silence (only a well-formed, new
``<Rob>`` from the robot breaks a silence: garbage and stale copies do not), an explicit
:meth:`RsiEndpoint.stop` (``Stop`` = 1 when a stop tag is configured). Events go to the
listeners, to the queue of :meth:`~dlod.drivers.base.Device.next_event` and to the log (at
most one line per kind and second, see :mod:`dlod.drivers.base`); counters and percentiles come
from :meth:`RsiEndpoint.stats`.
"""

from __future__ import annotations

import asyncio
import contextlib
import enum
import ipaddress
import itertools
import logging
import math
import socket
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from dlod.drivers.base import EVENTS_KEPT, Device, DeviceEvent
from dlod.drivers.kuka_rsi.codec import DEVICE, RobState, SenFormat, Values6, parse_rob
from dlod.drivers.kuka_rsi.config import RsiConfig, Triple
from dlod.drivers.stats import DeviceStats, LatencyStats, RateMeter, age_s
from dlod.errors import (
    DeviceError,
    DeviceTimeoutError,
    LinkLostError,
    ProtocolError,
    SafetyLimitError,
)

logger = logging.getLogger("dlod.robot")

MotionCommand = Callable[[RobState], Sequence[float] | None]
"""``command(state) -> correction``: six values (mm/deg, or deg per axis), or None if stalled.

Relative mode: this cycle's increment. Absolute mode: the offset from the reference."""

Address = tuple[str, int]

RECEIVE_BYTES = 65535
"""Whole datagrams are read, so an oversize one is seen as such (and refused)."""

MAX_DRAIN = 64
"""Datagrams read per wake-up at most; a flood cannot hold the event loop."""

LONG_GAP_CYCLES = 1.5
"""An inter-arrival time above this many cycles means robot packets were lost or late."""

CLAMP_TOLERANCE = 1e-9
"""Changes smaller than this (mm or deg) are rounding, not a clamp."""

STOP_WAIT_CYCLES = 3
"""close() waits this many cycles for a packet to answer with Stop = 1."""

CLOSE_TIMEOUT_S = 1.0
"""close() waits this long for the transport to release its socket."""


class EventKind(enum.Enum):
    """What happened on the link."""

    LINK_UP = "link up"  # the first packet of a run (after opening or a lost link)
    LINK_LOST = "link lost"  # the robot was silent for link_lost_s: act on it
    CLAMPED = "clamped"  # a limit changed the command before it was sent
    NOT_FINITE = "not finite"  # the command held NaN or inf; the last value was held
    COMMAND_FAILED = "command failed"  # the command raised or returned not six numbers
    LATE = "late"  # Delay D grew: the robot counted late answers
    FOREIGN = "foreign sender"  # a datagram from a sender that is not the robot, dropped
    MALFORMED = "malformed"  # a datagram from the robot that is not a <Rob>, dropped
    SLOW_REPLY = "slow reply"  # receive to send took longer than reply_warn_ms
    STOP = "stop"  # stop() was asked (Stop = 1, hold still) or resume() undid it


_NOT_A_PROBLEM = {EventKind.LINK_UP, EventKind.STOP}
_SAFETY = {EventKind.CLAMPED, EventKind.NOT_FINITE}


@dataclass(frozen=True)
class RsiEvent(DeviceEvent):
    """One event of the endpoint; ``ipoc``: the packet it concerns, if any."""

    ipoc: str | None = None


@dataclass(frozen=True, kw_only=True)
class RsiStats(DeviceStats):
    """Live statistics of the endpoint; times in seconds.

    ``received``: well-formed ``<Rob>`` from the robot (stale ones included; malformed not);
    ``rate_hz``: replies in the last second; ``interval``: between answered packets;
    ``latency``: receive to send, in process.
    """

    answered: int  # replies sent
    slow_replies: int  # replies slower than reply_warn_ms
    delay: int | None  # the robot's last Delay D
    late: int  # growth of Delay D: late answers the robot counted
    foreign: int  # datagrams from other senders, dropped
    malformed: int  # robot datagrams that did not parse
    stale: int  # duplicates and reordered copies, not answered
    superseded: int  # queued behind a newer one, not answered
    long_gaps: int  # inter-arrival above LONG_GAP_CYCLES cycles: robot packets missed
    empty_frames: int  # RSI 2 first frames (IPOC only), answered with zeros
    clamps: int  # replies a limit changed
    not_finite: int  # commands refused for NaN or inf
    command_errors: int  # commands that raised or did not return six numbers
    send_errors: int  # sendto failures reported by the OS
    internal_errors: int  # datagrams whose handling raised (a bug; logged with a traceback)


class Corrector:
    """The correction each reply carries: mode, reference, stall rule and limits; pure.

    ``reply(state, command)`` returns the values to send (the increment in relative mode, the
    offset in absolute mode) and the events it raised as (kind, message) pairs.
    """

    def __init__(self, config: RsiConfig) -> None:
        self._config = config
        self._relative = config.mode == "relative"
        self._max_step = config.max_step
        self._max_total = config.max_total
        self._zero: Values6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self.stopped = False  # stop() asked: hold still from now on (survives a new run)
        self.reset()

    def reset(self) -> None:
        """Forget the run: a new RSI_ON captures a new reference."""
        self.reference: Values6 | None = None  # absolute mode's zero (mm/deg, or deg)
        self.start_tcp_mm: tuple[float, float, float] | None = None  # for the workspace box
        self.total: list[float] = [0.0] * 6  # correction from the start pose, as sent
        self.last_sent: tuple[float, ...] = self._zero

    def reply(
        self, state: RobState, command: MotionCommand | None
    ) -> tuple[Sequence[float], list[tuple[EventKind, str]]]:
        """The values to send for ``state`` and the events raised on the way."""
        events: list[tuple[EventKind, str]] = []
        if not state.has_positions:
            return self._zero, events  # RSI 2 first frame: nothing to correct yet
        if self.start_tcp_mm is None:
            self._capture(state)
            if not self._relative:
                return self._zero, events  # absolute: the first reply is 0
        wanted = None if self.stopped or command is None else self._ask(command, state, events)
        target = self._target(wanted)
        total = self._limit(target, state, events)
        if self._relative:
            sent = [t - s for t, s in zip(total, self.total, strict=True)]
        else:
            sent = list(total)
        self.total = total
        self.last_sent = tuple(sent)
        return sent, events

    def _capture(self, state: RobState) -> None:
        """Take the reference and the start TCP from the first full packet."""
        setpoint = self._config.absolute_reference == "setpoint"
        if self._config.correction == "cartesian":
            pair = (state.rsol_mm_deg, state.rist_mm_deg)
        else:
            pair = (state.aspos_deg, state.aipos_deg)
        first, second = pair if setpoint else pair[::-1]
        self.reference = first if first is not None else second
        tcp = state.rsol_mm_deg if setpoint else state.rist_mm_deg
        tcp = tcp or state.rist_mm_deg or state.rsol_mm_deg
        self.start_tcp_mm = (tcp[0], tcp[1], tcp[2]) if tcp is not None else (0.0, 0.0, 0.0)

    def _ask(
        self, command: MotionCommand, state: RobState, events: list[tuple[EventKind, str]]
    ) -> Values6 | None:
        """The command's value as six floats, or None when it fails (reported): the reply holds."""
        try:
            values = command(state)
            if values is None:
                return None
            taken = _floats(values)
        except Exception as error:  # noqa: BLE001 (a failing command holds still, reported)
            events.append((EventKind.COMMAND_FAILED, f"command failed: {error!r}"))
            return None
        if len(taken) != 6:
            many = "more than 6" if len(taken) > 6 else str(len(taken))
            events.append((EventKind.COMMAND_FAILED, f"command gave {many} values, not 6"))
            return None
        if not all(math.isfinite(v) for v in taken):
            events.append((EventKind.NOT_FINITE, f"command {taken} refused"))
            return None
        return taken  # six, checked above

    def _target(self, wanted: Values6 | None) -> list[float]:
        """The total correction asked for; a stall holds (relative 0, absolute the last)."""
        if wanted is None:
            return list(self.total)
        if self._relative:
            return [t + w for t, w in zip(self.total, wanted, strict=True)]
        return list(wanted)

    def _limit(
        self, target: list[float], state: RobState, events: list[tuple[EventKind, str]]
    ) -> list[float]:
        """Total limit, workspace box, the step from the last total, then the box at RIst."""
        limited = [max(-m, min(m, t)) for t, m in zip(target, self._max_total, strict=True)]
        limited = self._box(limited)
        stepped = [
            last + max(-m, min(m, t - last))
            for t, last, m in zip(limited, self.total, self._max_step, strict=True)
        ]
        actual = self._box_at_actual(stepped, state)
        if any(abs(a - b) > CLAMP_TOLERANCE for a, b in zip(actual, target, strict=True)):
            events.append((EventKind.CLAMPED, _clamp_message(target, limited, stepped, actual)))
        return actual

    def _box_limits(self) -> tuple[Triple, Triple] | None:
        """The workspace box's corners, if one is set and the correction is Cartesian."""
        config = self._config
        low, high = config.workspace_min_mm, config.workspace_max_mm
        if low is None or high is None or config.correction != "cartesian":
            return None
        return low, high

    def _box(self, total: list[float]) -> list[float]:
        """Keep start TCP + total inside the workspace box; holding still is allowed.

        This assumes the TCP moves by the correction only (the KRL program holds still while
        RSI corrects, e.g. RSI_MOVECORR); :meth:`_box_at_actual` covers what RIst shows.
        """
        box, start = self._box_limits(), self.start_tcp_mm
        if box is None or start is None:
            return total
        low, high = box
        for i in range(3):
            lower, upper = min(low[i] - start[i], 0.0), max(high[i] - start[i], 0.0)
            total[i] = max(lower, min(upper, total[i]))
        return total

    def _box_at_actual(self, total: list[float], state: RobState) -> list[float]:
        """If the <Rob> carries RIst, keep RIst + this cycle's step inside the box too.

        A step toward the box (or none) is always allowed, so a TCP outside can come back.
        """
        box, actual = self._box_limits(), state.rist_mm_deg
        if box is None or actual is None:
            return total
        low, high = box
        kept = list(total)
        for i in range(3):
            step = total[i] - self.total[i]
            lower, upper = min(low[i] - actual[i], 0.0), max(high[i] - actual[i], 0.0)
            kept[i] = self.total[i] + max(lower, min(upper, step))
        return kept


def _floats(values: object) -> tuple[float, ...]:
    """Up to seven of ``values`` as floats (an endless iterable stops there).

    :raises TypeError: for a string, a non-iterable or a non-number; ValueError from float().
    """
    if isinstance(values, str | bytes):
        raise TypeError(f"{type(values).__name__} is not six values")
    return tuple(float(v) for v in itertools.islice(values, 7))  # type: ignore[call-overload]


def _clamp_message(
    target: Sequence[float],
    limited: Sequence[float],
    stepped: Sequence[float],
    sent: Sequence[float],
) -> str:
    """Which limits changed which component (its total from the start pose)."""
    parts = []
    for i, (t, lim, step, s) in enumerate(zip(target, limited, stepped, sent, strict=True)):
        limits = []
        if abs(t - lim) > CLAMP_TOLERANCE:
            limits.append(f"total/workspace limit {lim:.6g}")
        if abs(lim - step) > CLAMP_TOLERANCE:
            limits.append("step limit")
        if abs(step - s) > CLAMP_TOLERANCE:
            limits.append("workspace limit at the actual position (RIst)")
        if limits:
            parts.append(f"component {i}: {t:.6g} -> {s:.6g} by {' and '.join(limits)}")
    return "; ".join(parts)


class _Protocol(asyncio.DatagramProtocol):
    """Hands each datagram to the endpoint; remembers when the transport let go."""

    def __init__(self, endpoint: RsiEndpoint) -> None:
        self._endpoint = endpoint
        self.closed: asyncio.Future[None] = asyncio.get_running_loop().create_future()

    def datagram_received(self, data: bytes, addr: tuple[str | Any, int]) -> None:
        try:
            self._endpoint._on_datagram(data, (str(addr[0]), int(addr[1])))
        except Exception:  # a bug here must not end the replies: counted and logged
            self._endpoint._internal_errors += 1
            logger.exception("robot: handling a datagram failed")

    def error_received(self, exc: Exception) -> None:
        self._endpoint._send_errors += 1

    def connection_lost(self, exc: Exception | None) -> None:
        if not self.closed.done():
            self.closed.set_result(None)


class RsiEndpoint(Device[RobState]):
    """The PC side of RSI Ethernet XML on one UDP port; an async context manager.

    Its value (:meth:`fresh`, :attr:`latest`) is the newest accepted ``<Rob>``; event
    listeners are called inside the packet handler: keep them short (put it on a queue).

    :param config: the ``[robot]`` section.
    :param command: the motion command (see :data:`MotionCommand`); None holds still.
    :raises ~dlod.errors.DeviceError: from :meth:`open` if the address cannot be bound.
    """

    def __init__(self, config: RsiConfig, command: MotionCommand | None = None) -> None:
        super().__init__(DEVICE, logger)
        self.config = config
        self.command = command
        self._format: SenFormat = config.sen_format()
        self._corrector = Corrector(config)
        self._robot_host = _normal_host(config.robot_host)
        self._cycle_s = config.cycle_ms / 1e3
        self._sock: socket.socket | None = None
        self._address: Address | None = None
        self._transport: asyncio.DatagramTransport | None = None
        self._protocol: _Protocol | None = None
        self._watchdog: asyncio.Task[None] | None = None
        self._link_up = asyncio.Event()
        self._answering = True  # until close() has had its last word
        self._foreign_seen: set[tuple[str, int]] = set()
        self._last_rx_s: float | None = None
        self._newest_state: RobState | None = None
        self._peer: tuple[str, int] | None = None
        self._last_ipoc: int | None = None
        self._last_answer_rx_s = -math.inf
        self._rate = RateMeter(window_s=1.0)
        self._interarrival = LatencyStats()
        self._latency = LatencyStats()
        self._packets = self._answered = self._slow = self._late = self._foreign = 0
        self._malformed = self._stale = self._superseded = self._empty = self._clamps = 0
        self._long_gaps = self._internal_errors = 0
        self._not_finite = self._command_errors = self._send_errors = self._link_losses = 0
        self._delay: int | None = None

    # -- public API ---------------------------------------------------------------------------

    async def _open(self) -> None:
        """Bind the socket and start the link watchdog."""
        loop = asyncio.get_running_loop()
        self._sock = self._bind()
        try:
            transport, protocol = await loop.create_datagram_endpoint(
                lambda: _Protocol(self), sock=self._sock
            )
        except BaseException:
            self._sock.close()
            raise
        self._transport, self._protocol = transport, protocol
        host, port = self._sock.getsockname()[:2]
        self._address = (str(host), int(port))
        host, port = self.local_address
        self._watchdog = asyncio.create_task(self._watch(), name=f"rsi watchdog {host}:{port}")
        logger.info("robot: RSI endpoint listening on %s:%d", host, port)

    async def _close(self) -> None:
        """Answer once more with Stop (when configured), then stop answering, release the
        socket and end the watchdog."""
        if self.config.send_stop_on_close and self.config.stop_tag is not None and self.link_up:
            await self._last_word()
        self._answering = False
        if self._watchdog is not None:
            self._watchdog.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._watchdog
        if self._transport is not None and self._protocol is not None:
            self._transport.close()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(asyncio.shield(self._protocol.closed), CLOSE_TIMEOUT_S)
        elif self._sock is not None:
            self._sock.close()
        self._link_up.clear()

    @property
    def local_address(self) -> tuple[str, int]:
        """Where the endpoint listens (the bound port when 0 was asked); kept after close."""
        if self._address is None:
            raise self._not_open()
        return self._address

    @property
    def link_up(self) -> bool:
        """Whether the robot is sending (since the first packet, until a silence)."""
        return self._link_up.is_set()

    @property
    def robot_address(self) -> tuple[str, int] | None:
        """The sender the endpoint answers (the locked one), once known."""
        return self._peer

    @property
    def reference(self) -> Values6 | None:
        """Absolute mode's reference (the first full packet's setpoint or actual position)."""
        return self._corrector.reference

    @property
    def total_correction(self) -> tuple[float, ...]:
        """The correction sent so far, from the start pose (mm/deg, or deg)."""
        return tuple(self._corrector.total)

    async def wait_link_up(self, timeout_s: float) -> None:
        """Return once the robot sends.

        :raises ~dlod.errors.DeviceTimeoutError: if it does not within ``timeout_s``.
        """
        try:
            await asyncio.wait_for(self._link_up.wait(), timeout_s)
        except TimeoutError:
            raise DeviceTimeoutError(DEVICE, "a first <Rob> packet", timeout_s) from None

    @property
    def max_age_s(self) -> float:
        """The robot counts as silent after ``link_lost_s``."""
        return self.config.link_lost_s

    def stop(self) -> None:
        """End the correction: every later reply holds still and carries ``Stop`` = 1.

        The stop outlasts the run: a robot that starts RSI again is answered with ``Stop`` = 1
        until :meth:`resume`.
        """
        if not self._corrector.stopped:
            self._corrector.stopped = True
            self._event(EventKind.STOP, "stop asked: holding still, Stop = 1")

    def resume(self) -> None:
        """Undo :meth:`stop`: replies follow the motion command again (``Stop`` = 0)."""
        if self._corrector.stopped:
            self._corrector.stopped = False
            self._event(EventKind.STOP, "resumed: following the command, Stop = 0")

    def stats(self) -> RsiStats:
        """A snapshot of the live statistics."""
        return RsiStats(
            device=self.name,
            link_up=self.link_up,
            received=self._packets,
            rate_hz=self._rate.rate_hz(),
            age_s=age_s(self._last_rx_s),
            interval=self._interarrival.summary(),
            latency=self._latency.summary(),
            link_losses=self._link_losses,
            dropped_events=self._dropped_events,
            answered=self._answered,
            slow_replies=self._slow,
            delay=self._delay,
            late=self._late,
            foreign=self._foreign,
            malformed=self._malformed,
            stale=self._stale,
            superseded=self._superseded,
            long_gaps=self._long_gaps,
            empty_frames=self._empty,
            clamps=self._clamps,
            not_finite=self._not_finite,
            command_errors=self._command_errors,
            send_errors=self._send_errors,
            internal_errors=self._internal_errors,
        )

    # -- the packet path (no await from here on) ----------------------------------------------

    def _on_datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        """Answer the newest robot datagram among this one and those queued behind it."""
        rx_s = time.monotonic()
        silence_s = age_s(self._last_rx_s)
        if self._link_up.is_set() and silence_s > self.config.link_lost_s:
            self._lose_link(silence_s)  # before the watchdog sees it: this packet starts a run
        newest: tuple[RobState, tuple[str, int]] | None = None
        for payload, source in self._with_queued(data, addr):
            state = self._accept(payload, source)
            if state is None:
                continue
            if newest is not None:
                self._superseded += 1
                if state.ipoc_number <= newest[0].ipoc_number:
                    continue
            newest = (state, source)
        if newest is not None and self._answering:
            self._answer(newest[0], newest[1], rx_s)

    def _with_queued(self, data: bytes, addr: Address) -> list[tuple[bytes, Address]]:
        """This datagram and those already waiting in the socket."""
        batch = [(data, addr)]
        sock = self._sock
        while sock is not None and len(batch) < MAX_DRAIN:
            try:
                payload, source = sock.recvfrom(RECEIVE_BYTES)
            except OSError:  # BlockingIOError: nothing more; others are the transport's
                break
            batch.append((payload, (str(source[0]), int(source[1]))))
        return batch

    def _accept(self, data: bytes, source: tuple[str, int]) -> RobState | None:
        """The datagram's state if it is the robot's, new and well formed; else counted."""
        if not self._from_robot(source):
            return None
        try:
            state = parse_rob(data)
        except ProtocolError as error:
            self._malformed += 1  # not a packet: neither counted as one nor keeping the link up
            self._event(EventKind.MALFORMED, str(error), error=error)
            return None
        self._packets += 1
        last = self._last_ipoc
        if last is not None and state.ipoc_number <= last:
            # a duplicate or a reordered copy, however late: its cycle is gone. Never a restart
            # (that would reset the reference and the totals): a new run starts only after the
            # link was lost, i.e. link_lost_s without an accepted packet.
            self._stale += 1
            return None
        self._last_rx_s = time.monotonic()  # only accepted packets keep the link up
        self._newest_state = state
        return state

    def _from_robot(self, source: tuple[str, int]) -> bool:
        """The security rule: the configured robot, or the sender locked onto."""
        if source == self._peer:
            return True
        host = _normal_host(source[0])
        if self._robot_host is not None:
            ok = host == self._robot_host
            if ok and self._peer is None:
                self._peer = source
        elif self._peer is None:
            self._peer = source
            ok = True
        else:
            ok = source == self._peer
        if not ok:
            self._foreign += 1
            if source not in self._foreign_seen and len(self._foreign_seen) < EVENTS_KEPT:
                self._foreign_seen.add(source)
                self._event(EventKind.FOREIGN, f"dropped datagrams from {source[0]}:{source[1]}")
        return ok

    def _answer(self, state: RobState, addr: tuple[str, int], rx_s: float) -> None:
        """Compute, check and send the reply to ``state``, then do the bookkeeping."""
        if not self._link_up.is_set():
            self._link_up.set()
            self._event(EventKind.LINK_UP, f"robot at {addr[0]}:{addr[1]}", state.ipoc)
        values, events = self._corrector.reply(state, self.command)
        reply = self._format.build(state.ipoc, values, stop=self._corrector.stopped)
        if self._transport is not None:
            self._transport.sendto(reply, addr)
        tx_s = time.monotonic()
        self._count(state, rx_s, tx_s, events)

    def _count(
        self, state: RobState, rx_s: float, tx_s: float, events: list[tuple[EventKind, str]]
    ) -> None:
        """Statistics and events of one answered packet."""
        self._answered += 1
        self._rate.tick(tx_s)
        if self._last_ipoc is not None:
            gap_s = rx_s - self._last_answer_rx_s
            self._interarrival.add(gap_s)
            self._long_gaps += gap_s > LONG_GAP_CYCLES * self._cycle_s
        self._last_ipoc, self._last_answer_rx_s = state.ipoc_number, rx_s
        latency_s = tx_s - rx_s
        self._latency.add(latency_s)
        if latency_s * 1e3 > self.config.reply_warn_ms:
            self._slow += 1
            self._event(EventKind.SLOW_REPLY, f"reply took {latency_s * 1e3:.2f} ms", state.ipoc)
        if not state.has_positions:
            self._empty += 1
        self._delay_growth(state)
        for kind, message in events:
            self._clamps += kind is EventKind.CLAMPED
            self._not_finite += kind is EventKind.NOT_FINITE
            self._command_errors += kind is EventKind.COMMAND_FAILED
            self._event(kind, message, state.ipoc)

    def _delay_growth(self, state: RobState) -> None:
        """Late answers the robot counted since the last packet (Delay D may reset to 0)."""
        delay = state.delay
        if delay is None:
            return
        if self._delay is not None and delay > self._delay:
            self._late += delay - self._delay
            self._event(EventKind.LATE, f"Delay D {self._delay} -> {delay}", state.ipoc)
        self._delay = delay

    def _event(
        self,
        kind: EventKind,
        message: str,
        ipoc: str | None = None,
        error: DeviceError | None = None,
    ) -> None:
        """Record an event; every kind but LINK_UP and STOP is a problem and carries an error."""
        if error is None and kind not in _NOT_A_PROBLEM:
            error = _event_error(kind, message)
        self._emit(RsiEvent(DEVICE, kind, message, time.monotonic(), error, ipoc))

    def _newest(self) -> tuple[RobState, float] | None:
        if self._newest_state is None or self._last_rx_s is None:
            return None
        return self._newest_state, self._last_rx_s

    # -- the rest -----------------------------------------------------------------------------

    def _bind(self) -> socket.socket:
        """A non-blocking UDP socket bound to the configured address."""
        host, port = self.config.listen_host, self.config.listen_port
        family = socket.AF_INET6 if ipaddress.ip_address(host).version == 6 else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            sock.setblocking(False)
            sock.bind((host, port))
        except OSError as error:
            sock.close()
            raise DeviceError(DEVICE, f"cannot listen on {host}:{port}: {error}") from error
        return sock

    async def _last_word(self) -> None:
        """Answer one more packet with Stop = 1 (a few cycles at most)."""
        self.stop()
        answered = self._answered
        for _ in range(4 * STOP_WAIT_CYCLES):
            if self._answered > answered:
                return
            await asyncio.sleep(self._cycle_s / 4)

    async def _watch(self) -> None:
        """Declare the link lost after link_lost_s of silence."""
        period_s = min(self.config.link_lost_s / 5, 0.1)
        while True:
            await asyncio.sleep(period_s)
            silence_s = age_s(self._last_rx_s)
            if self._link_up.is_set() and silence_s > self.config.link_lost_s:
                self._lose_link(silence_s)

    def _lose_link(self, silence_s: float) -> None:
        """The robot went silent: unlock, forget the run, tell the control layer."""
        self._link_up.clear()
        self._link_losses += 1
        peer = self._peer
        self._reset_run()
        message = f"no <Rob> from {peer} for {silence_s:.3f} s"
        self._event(EventKind.LINK_LOST, message, error=LinkLostError(DEVICE, message, silence_s))

    def _reset_run(self) -> None:
        """Forget the run's reference and IPOCs and the locked sender; a new run starts."""
        self._corrector.reset()
        self._peer = None
        self._last_ipoc = None
        self._last_answer_rx_s = -math.inf
        self._delay = None


def _event_error(kind: EventKind, message: str) -> DeviceError:
    """The error an event of ``kind`` carries."""
    if kind in _SAFETY:
        return SafetyLimitError(DEVICE, kind.value, None, message)
    return DeviceError(DEVICE, message)


def _normal_host(host: str | None) -> str | None:
    """An address in canonical form (IPv4-mapped IPv6 as IPv4), to compare senders."""
    if host is None:
        return None
    try:
        address = ipaddress.ip_address(host)
    except ValueError:
        return host
    if isinstance(address, ipaddress.IPv6Address) and address.ipv4_mapped is not None:
        return str(address.ipv4_mapped)
    return str(address)
