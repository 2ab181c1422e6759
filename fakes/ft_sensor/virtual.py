"""The fake sensor on a python-can ``virtual`` bus of this process."""

from __future__ import annotations

import threading
from types import TracebackType
from typing import Self

import can

from fakes.ft_sensor._loop import log_errors
from fakes.ft_sensor.device import FakeFtSensor

POLL_S = 0.02
"""Longest the serving thread waits for a frame before it looks at the clock and stop flag."""


class VirtualBusSensor:
    """Answers every frame on ``can.Bus(interface="virtual", channel=channel)``.

    With ``background=True`` (the default) a thread serves the bus; otherwise the caller calls
    :meth:`serve_pending`, which makes a run fully deterministic (simulated time, one thread).
    """

    def __init__(
        self, sensor: FakeFtSensor, channel: str = "ft", *, background: bool = True
    ) -> None:
        self.sensor = sensor
        self.channel = channel
        self._bus = can.Bus(interface="virtual", channel=channel)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        if background:
            self._thread = threading.Thread(
                target=self._serve, name=f"fake F/T sensor on virtual {channel}", daemon=True
            )
            self._thread.start()

    def serve_pending(self) -> int:
        """Answer the frames already on the bus and send what is due; the frames answered."""
        with self._lock:
            count = 0
            while (msg := self._bus.recv(timeout=0)) is not None:
                self._answer(msg)
                count += 1
            self._send_due()
            return count

    def close(self) -> None:
        """Stop serving and leave the bus; safe to call twice."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        self._bus.shutdown()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def _serve(self) -> None:
        while not self._stop.is_set():
            msg = self._bus.recv(timeout=self._wait_s())
            with self._lock:
                if msg is not None:
                    self._answer(msg)
                self._send_due()

    def _wait_s(self) -> float:
        due_s = self.sensor.next_due_s()
        if due_s is None:
            return POLL_S
        return min(POLL_S, max(0.0, due_s - self.sensor.clock()))

    def _answer(self, msg: can.Message) -> None:
        with log_errors("a frame on the virtual bus"):
            for reply in self.sensor.receive(msg):
                self._bus.send(reply)

    def _send_due(self) -> None:
        with log_errors("the sensor's timed frames"):
            for frame in self.sensor.due():
                self._bus.send(frame)
