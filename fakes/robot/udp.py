"""The fake controller on a UDP socket: one ``<Rob>`` per cycle, answers judged, in a thread.

Per cycle k, starting at ``t_k = start + k * cycle`` on the clock: the cycle's datagram leaves
(when the send faults let it), the TCP callback gets the pose that datagram reports, answers
are read until the cycle ends, then the controller applies them.

- PACED: the cycle ends at ``t_{k+1}`` (absolute deadlines, no drift). The fake's own lateness
  is not blamed on the PC: if its datagram left late by up to a cycle, the answer window is
  that much longer; if the fake fell more than a cycle behind (a pause of its process), the
  missed ticks are skipped and counted in ``overruns``.
- LOCKSTEP: simulated time. The cycle ends as soon as a datagram decides it (see
  :mod:`fakes.robot.controller`), or after ``answer_timeout_s`` of wall time; the clock then
  advances by exactly one cycle. A cycle whose datagram never left ends at once.
"""

from __future__ import annotations

import asyncio
import heapq
import logging
import math
import select
import socket
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import TracebackType

import numpy as np
from numpy.typing import NDArray

from fakes.robot.clock import Clock, MonotonicClock, SimulatedClock
from fakes.robot.config import Pose6, RobotConfig, TimeMode
from fakes.robot.controller import LateReason, RsiController, RsiState, RunEnd, StopCause
from fakes.robot.faults import SendPlan

logger = logging.getLogger("fakes.robot")

TcpCallback = Callable[[float, NDArray[np.float64]], None]
"""``on_tcp(time_s, tcp_pose_base)``: once a cycle, right after its datagram left, the cycle's
start on the robot's clock and the actual TCP pose (6,) in the base frame that the datagram
reports: X, Y, Z in mm, A, B, C in degrees (RIst; A turns about the base Z axis)."""

RECEIVE_BYTES = 65535
"""Whole datagrams are read, so an over-long answer is seen as such (and refused)."""

JOIN_TIMEOUT_S = 5.0
"""close() waits this long for the thread; it wakes within one select call."""


@dataclass(frozen=True)
class RobotStats:
    """Counters of one run."""

    cycles: int  # cycles started, the RSI 2 empty frame included
    sent: int  # datagrams that left
    answers: int  # cycles answered in time
    late: int  # late cycles, all reasons
    late_by_reason: Mapping[LateReason, int]
    stale: int  # answers to an earlier cycle (they came too late)
    extra: int  # datagrams after the cycle was decided
    lost: int  # datagrams that arrived while the link was down (SILENCE)
    overruns: int  # PACED: ticks the fake itself missed; not counted late
    send_errors: int  # sendto failed (the OS refused; the controller carries on)


@dataclass(frozen=True)
class RobotStatus:
    """A snapshot of the fake controller."""

    state: RsiState
    ended: RunEnd | None  # how the run ended, with the pendant message
    cycle: int
    delay: int  # the late counter, as in Delay D
    actual_pose: Pose6  # RIst, base frame, mm and deg
    commanded_pose: Pose6  # RSol
    stats: RobotStats

    @property
    def fault(self) -> RunEnd | None:
        """How the run ended if it ended in a fault."""
        return self.ended if self.state is RsiState.FAULTED else None


class FakeRobot:
    """A fake KUKA controller speaking RSI Ethernet XML over UDP.

    ``with FakeRobot(config, on_tcp=plant.set_flange) as robot:`` binds its socket and runs in
    a thread; ``run()`` runs it in the calling thread instead. ``clock`` defaults to the
    monotonic clock (PACED) or a new :class:`SimulatedClock` (LOCKSTEP); a PACED clock must run
    at wall-clock rate. The run ends at a fault, the Stop element, ``stop()``, after
    ``max_cycles``, or at ``close()``.

    :raises ValueError: for a :class:`SimulatedClock` in PACED mode.
    """

    def __init__(
        self,
        config: RobotConfig | None = None,
        on_tcp: TcpCallback | None = None,
        clock: Clock | None = None,
        max_cycles: int | None = None,
        name: str = "fake-robot",
    ) -> None:
        self.config = config or RobotConfig()
        lockstep = self.config.time_mode is TimeMode.LOCKSTEP
        if not lockstep and isinstance(clock, SimulatedClock):
            raise ValueError("PACED needs a clock that runs at wall-clock rate")
        self.clock: Clock = clock or (SimulatedClock() if lockstep else MonotonicClock())
        self.name = name
        self._on_tcp = on_tcp
        self._max_cycles = max_cycles
        self._controller = RsiController(self.config)
        self._plan = SendPlan(self.config.faults, self.config.cycle_s, self.config.fault_seed)
        self._lock = threading.Lock()
        self._sock: socket.socket | None = None
        self._wake_r: socket.socket | None = None
        self._wake_w: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._target: tuple[str, int] = self.config.address
        self._queue: list[tuple[float, int, int, bytes]] = []  # (time, seq, cycle, datagram)
        self._seq = 0
        self._start_s = 0.0
        self._window_end_s = -math.inf
        self._request: tuple[StopCause, str] | None = None
        self._error: BaseException | None = None
        self._closed = False
        self._sent = self._lost = self._overruns = self._send_errors = 0

    def start(self) -> FakeRobot:
        """Bind the socket and run in a thread named after the robot."""
        self.open()
        if self._thread is None:
            self._thread = threading.Thread(target=self._run_logged, name=self.name, daemon=True)
            self._thread.start()
        return self

    def open(self) -> None:
        """Bind the socket (``start`` and ``run`` do it if needed)."""
        if self._closed:
            raise RuntimeError(f"{self.name} is closed")
        if self._sock is not None:
            return
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setblocking(False)
            sock.bind(self.config.local_address)
            host, port = self.config.address
            self._target = (socket.gethostbyname(host), port)
        except BaseException:
            sock.close()
            raise
        self._sock = sock
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)

    @property
    def local_address(self) -> tuple[str, int]:
        """Where the controller's datagrams come from."""
        if self._sock is None:
            raise RuntimeError(f"{self.name} is not open")
        host, port = self._sock.getsockname()
        return host, port

    def run(self) -> RunEnd | None:
        """Run in the calling thread until the run ends; how it ended.

        Another thread may call ``stop`` or ``inject_fault``; ``close`` after ``run`` returns.
        """
        self.open()
        controller = self._controller
        with self._lock:
            controller.activate()
        self._start_s = self.clock.now_s()
        while True:
            self._take_request()
            if not controller.running:
                break
            self._cycle()
            if self._max_cycles is not None and controller.cycle >= self._max_cycles:
                self._request = (StopCause.OPERATOR, f"RSI_OFF after {controller.cycle} cycles")
        return controller.ended

    def status(self) -> RobotStatus:
        """A consistent snapshot; safe from any thread."""
        with self._lock:
            c = self._controller
            stats = RobotStats(
                cycles=c.cycle,
                sent=self._sent,
                answers=c.answers,
                late=c.late,
                late_by_reason=dict(c.late_by_reason),
                stale=c.stale,
                extra=c.extra,
                lost=self._lost,
                overruns=self._overruns,
                send_errors=self._send_errors,
            )
            actual, commanded = c.actual_pose, c.commanded_pose
            return RobotStatus(
                c.state, c.ended, c.cycle, c.delay, _pose(actual), _pose(commanded), stats
            )

    @property
    def state(self) -> RsiState:
        """Where the run is."""
        return self._controller.state

    @property
    def fault(self) -> RunEnd | None:
        """How the run ended if it ended in a fault."""
        return self._controller.fault

    @property
    def pendant(self) -> list[str]:
        """The pendant's message window, oldest first."""
        with self._lock:
            return list(self._controller.pendant)

    @property
    def tcp_base_mm(self) -> NDArray[np.float64]:
        """The actual TCP position (3,) in the base frame."""
        with self._lock:
            return self._controller.actual_pose[:3]

    def stop(self) -> None:
        """RSI_OFF at the next cycle: the run ends without a fault."""
        self._ask(StopCause.OPERATOR, "RSI_OFF")

    def inject_fault(self, message: str) -> None:
        """End the run at the next cycle with a fault (an emergency stop, a drive error)."""
        self._ask(StopCause.EXTERNAL, message)

    def wait(self, timeout_s: float | None = None) -> bool:
        """Wait for the thread's run to end; re-raise what killed it, if anything did."""
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                return False
        if self._error is not None:
            raise self._error
        return self._controller.state in (RsiState.STOPPED, RsiState.FAULTED)

    def close(self) -> None:
        """Stop the run, join the thread, close the sockets; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        self.stop()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(JOIN_TIMEOUT_S)
        for sock in (self._sock, self._wake_r, self._wake_w):
            if sock is not None:
                sock.close()

    async def aclose(self) -> None:
        """``close`` off the event loop (joining the thread blocks)."""
        await asyncio.to_thread(self.close)

    def __enter__(self) -> FakeRobot:
        return self.start()

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    async def __aenter__(self) -> FakeRobot:
        return self.start()

    async def __aexit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        await self.aclose()

    def _run_logged(self) -> None:
        try:
            self.run()
        except BaseException as error:
            self._error = error
            logger.exception("%s: the run failed", self.name)
            with self._lock:
                self._controller.stop(StopCause.ERROR, f"internal error: {error!r}")

    def _ask(self, cause: StopCause, message: str) -> None:
        if self._request is None:
            self._request = (cause, message)
        if self._wake_w is not None and not self._closed_socket(self._wake_w):
            self._wake_w.send(b"\0")

    def _take_request(self) -> None:
        if self._request is not None:
            with self._lock:
                self._controller.stop(*self._request)

    def _cycle(self) -> None:
        controller, cycle_s = self._controller, self.config.cycle_s
        if self.config.time_mode is TimeMode.PACED:
            self._skip_missed_ticks()
        start_s = self._start_s + controller.cycle * cycle_s
        self.clock.sleep_until(start_s)
        with self._lock:
            datagram = controller.rob()
            pose = controller.actual_pose
        for offset in self._plan.offsets_s(controller.cycle):
            self._push(start_s + offset, controller.cycle, datagram)
        if self.config.time_mode is TimeMode.PACED:
            self._exchange_paced(start_s, pose)
        else:
            self._exchange_lockstep(start_s, pose)
        if self._request is not None and not controller.decided:
            return  # interrupted by stop() or a fault from outside: not judged
        with self._lock:
            controller.finish_cycle()

    def _exchange_paced(self, start_s: float, pose: NDArray[np.float64]) -> None:
        cycle_s = self.config.cycle_s
        not_before_s = max(start_s, self._window_end_s)  # the last window may have run over
        lag_s = self._send_due(not_before_s)
        end_s = start_s + cycle_s + min(lag_s, cycle_s)
        self._tcp(start_s, pose)
        while self._request is None:
            now_s = self.clock.now_s()
            next_send_s = self._queue[0][0] if self._queue else math.inf
            self._receive(max(0.0, min(next_send_s, end_s) - now_s))
            lag_s = max(lag_s, self._send_due(not_before_s))
            end_s = start_s + cycle_s + min(lag_s, cycle_s)
            if self.clock.now_s() >= end_s:
                break
        self._receive(0.0)
        self._window_end_s = end_s

    def _exchange_lockstep(self, start_s: float, pose: NDArray[np.float64]) -> None:
        end_s = start_s + self.config.cycle_s
        sent_own = False
        while self._queue and self._queue[0][0] < end_s:
            self.clock.sleep_until(self._queue[0][0])
            sent_own |= self._send_next()
        self._tcp(start_s, pose)
        waiting = sent_own and not self.config.only_send
        give_up_s = time.monotonic() + self.config.answer_timeout_s
        while waiting and not self._controller.decided and self._request is None:
            remaining_s = give_up_s - time.monotonic()
            if remaining_s <= 0:
                break
            self._receive(remaining_s)
        self._receive(0.0)

    def _skip_missed_ticks(self) -> None:
        behind_s = self.clock.now_s() - (
            self._start_s + self._controller.cycle * self.config.cycle_s
        )
        if behind_s > self.config.cycle_s:
            missed = math.floor(behind_s / self.config.cycle_s)
            self._start_s += missed * self.config.cycle_s
            self._overruns += missed
            logger.warning(
                "%s: fell %.1f ms behind, %d ticks skipped", self.name, behind_s * 1e3, missed
            )

    def _push(self, t_s: float, cycle: int, datagram: bytes) -> None:
        heapq.heappush(self._queue, (t_s, self._seq, cycle, datagram))
        self._seq += 1

    def _send_due(self, not_before_s: float) -> float:
        """Send what is due; how late the current cycle's datagram left (0 if it did not).

        Lateness counts from the scheduled time, or from ``not_before_s`` if that is later.
        """
        now_s = self.clock.now_s()
        lag_s = 0.0
        while self._queue and self._queue[0][0] <= now_s:
            t_s = max(self._queue[0][0], not_before_s)
            if self._send_next():
                lag_s = max(lag_s, now_s - t_s)
        return lag_s

    def _send_next(self) -> bool:
        """Send the queue's first datagram; whether it was the current cycle's and left."""
        _, _, cycle, datagram = heapq.heappop(self._queue)
        if self._plan.silent(self._controller.cycle) or self._sock is None:
            return False
        try:
            self._sock.sendto(datagram, self._target)
        except OSError as error:
            self._send_errors += 1
            logger.debug("%s: sendto failed: %s", self.name, error)
            return False
        self._sent += 1
        return cycle == self._controller.cycle

    def _receive(self, timeout_s: float) -> None:
        sock, wake = self._sock, self._wake_r
        if sock is None or wake is None:
            return
        readable, _, _ = select.select([sock, wake], [], [], timeout_s)
        if wake in readable:
            wake.recv(64)
        if sock not in readable:
            return
        while True:
            try:
                data = sock.recv(RECEIVE_BYTES)
            except BlockingIOError:
                return
            self._take(data)

    def _take(self, data: bytes) -> None:
        controller = self._controller
        if self._plan.silent(controller.cycle):
            self._lost += 1
        elif not self.config.only_send:
            with self._lock:
                controller.judge(data)

    def _tcp(self, t_s: float, pose: NDArray[np.float64]) -> None:
        if self._on_tcp is not None:
            self._on_tcp(t_s, pose.copy())

    @staticmethod
    def _closed_socket(sock: socket.socket) -> bool:
        return sock.fileno() == -1


def _pose(values: NDArray[np.float64]) -> Pose6:
    x, y, z, a, b, c = (float(v) for v in values)
    return (x, y, z, a, b, c)
