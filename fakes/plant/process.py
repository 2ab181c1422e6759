"""A scenario's plant and its drives in a child process, stepped in time with the wall clock.

A real-time fake cell runs the physics, the fake robot, the CAN link and the camera server. In
one Python process they share one GIL: once the hose slides in a groove's channel MuJoCo takes
about 0.5 ms of every 1 ms step, the robot's and the sensor's threads wait for it, and on a
2-core machine the robot skipped up to 96 cycles in one run (``README.md``, hardware in the
loop). Here the physics has a process of its own. The cell's process talks to it through

- a shared array, written under its lock after every step: the plant time, how far the steps
  are behind the wall clock (now and at most), a step's cost, and the wrench on the sensor;
- a pipe of robot cycles (each cycle's targets and its start on the robot's clock, cell to
  child; the drives take each up ``DRIVE_DELAY_S`` after its start);
- a pipe for the camera's scene requests, answered between two steps;
- a pipe of events (ready with the start values, every change of contacts, an error; child
  to cell).

Nothing here holds the GIL of the cell's process longer than a pipe write or an array copy,
and the child sends its events from a thread of its own, so a cell slow to read them never
holds the physics up (:class:`_EventSender`).
The child runs at the usual priority, or with ``fifo_priority`` at SCHED_FIFO
(:mod:`fakes.priority`). At niceness -10 it took the CPU from the controller under test, whose
F/T samples then went stale (``ft_max_age_s``); with the controller at SCHED_FIFO (``dlod run
--realtime``) it took it from the cell's robot thread instead, which fell behind 63 times in a
groove run.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import queue
import signal
import threading
import time
import traceback
from collections import deque
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from multiprocessing.context import SpawnProcess
from multiprocessing.sharedctypes import SynchronizedArray
from typing import Any

import numpy as np

from fakes.plant.drives import Drives
from fakes.plant.plant import Plant
from fakes.plant.truth import GroundTruth
from fakes.priority import enter_fifo
from fakes.scenarios.scenario import Scenario, start
from fakes.scene import Points, SceneSnapshot

logger = logging.getLogger(__name__)
START_TIMEOUT_S = 60.0  # spawning, importing MuJoCo, building the model and letting it rest
STOP_TIMEOUT_S = 5.0
DRAIN_TIMEOUT_S = 0.5  # at the end, for the events still queued (the cell has stopped reading)
DRIVE_DELAY_S = 0.004
"""How long after its start on the robot's clock a cycle's targets reach the drives: longer
than a cycle's message takes to come here, so every cycle's line starts on time and the servos
follow the robot's path exactly, whatever the jitter of the robot's thread and the pipe."""
STEP_COST_SMOOTHING = 0.001  # of the step's cost's moving average: about a second of steps
_TIME, _BEHIND, _LATE, _COST, _WRENCH = 0, 1, 2, 3, slice(4, 10)  # the shared array's fields
_SHARED_LENGTH = 10


class PhysicsError(RuntimeError):
    """The physics process failed or ended (the message says how)."""


@dataclass(frozen=True)
class PlantStart:
    """The plant's servo targets and contacts when its steps begin."""

    flange_target_w_m: tuple[float, float, float]
    yaw_target_rad: float
    tilt_target_rad: float
    yaw_joint: bool
    tilt_joint: bool
    truth: GroundTruth

    @classmethod
    def of(cls, plant: Plant) -> PlantStart:
        """The plant's start values now."""
        x, y, z = plant.flange_target_w_m().tolist()
        return cls(
            (x, y, z),
            plant.yaw_target_rad(),
            plant.tilt_target_rad(),
            plant.config.yaw_joint,
            plant.config.tilt_joint,
            plant.ground_truth(),
        )


@dataclass(frozen=True)
class PhysicsPace:
    """How the physics keeps up with the wall clock."""

    behind_s: float  # the newest step's start after its wall-clock time
    late_s: float  # the most it was behind so far
    step_cost_s: float  # a step's wall time, averaged over about the last second


@dataclass(frozen=True)
class TruthChange:
    """The contacts changed at ``t_s`` (plant time since the start); a real-time plant also
    says when on ``time.monotonic``, the clock a controller on this machine stamps with."""

    t_s: float
    truth: GroundTruth
    monotonic_s: float | None = None


class PlantProcess:
    """The plant stepping in a child process at the wall clock's pace, until closed.

    ``start()`` spawns it and returns the start values; ``now_s()`` and ``wrench()`` read the
    newest step; ``new_cycle()`` hands it a robot cycle's targets; ``next_event()`` gives the
    changes of contacts as they come.
    """

    def __init__(
        self, scenario: Scenario, cycle_s: float, fifo_priority: int | None = None
    ) -> None:
        self._context = multiprocessing.get_context("spawn")
        self._shared: SynchronizedArray[float] = self._context.Array("d", _SHARED_LENGTH)
        cycles_in, self._cycles = self._context.Pipe(duplex=False)
        self._scenes, scenes_child = self._context.Pipe(duplex=True)
        self._events, events_out = self._context.Pipe(duplex=False)
        self._child_ends = (cycles_in, scenes_child, events_out)  # closed here once it runs
        self._process: SpawnProcess = self._context.Process(
            target=_child_main,
            args=(scenario, cycle_s, fifo_priority, self._shared, *self._child_ends),
            name=f"fake cell physics: {scenario.name}",
            daemon=True,
        )
        self._fifo_priority = fifo_priority
        self._cycle_lock = threading.Lock()  # the robot's thread and close()
        self._scene_lock = threading.Lock()  # the camera's thread and write_reference()

    def start(self) -> PlantStart:
        """Spawn the child and wait until its plant rests and steps.

        :raises PhysicsError: it failed or did not start within ``START_TIMEOUT_S``.
        """
        self._process.start()
        for connection in self._child_ends:
            connection.close()  # so the child's end shows here as the pipes' end
        if not self._events.poll(START_TIMEOUT_S):
            self.close()
            raise PhysicsError(f"the physics process did not start in {START_TIMEOUT_S:.0f} s")
        kind, payload = self._receive()
        if kind != "ready":
            self.close()
            raise PhysicsError(f"the physics process failed to start: {payload}")
        started: PlantStart = payload
        pid = self._process.pid
        if self._fifo_priority is not None and pid and os.sched_getscheduler(pid) != os.SCHED_FIFO:
            logger.warning(
                "fake cell physics: SCHED_FIFO %d refused; it runs at the usual priority",
                self._fifo_priority,
            )
        return started

    @property
    def pid(self) -> int | None:
        """The child's process id."""
        return self._process.pid

    def now_s(self) -> float:
        """Plant time of the newest step, from the start."""
        with self._shared.get_lock():
            return float(self._shared.get_obj()[_TIME])

    @property
    def late_s(self) -> float:
        """How far the steps fell behind the wall clock so far, at most."""
        return self.pace().late_s

    def pace(self) -> PhysicsPace:
        """How the steps keep up with the wall clock now."""
        with self._shared.get_lock():
            values = self._shared.get_obj()
            return PhysicsPace(float(values[_BEHIND]), float(values[_LATE]), float(values[_COST]))

    def wrench(self) -> tuple[float, ...]:
        """Fx, Fy, Fz (N), Tx, Ty, Tz (N·m) on the sensor after the newest step, frame S."""
        with self._shared.get_lock():
            return tuple(float(v) for v in self._shared.get_obj()[_WRENCH])

    def new_cycle(
        self, target_w_m: Points, yaw_rad: float, tilt_rad: float, start_monotonic_s: float
    ) -> None:
        """A robot cycle's targets and its start on ``time.monotonic``: the drives go there
        over the cycle from that instant of plant time, however late the message comes."""
        x, y, z = (float(v) for v in target_w_m)
        with self._cycle_lock, contextlib.suppress(OSError):  # a closed child: nothing to drive
            self._cycles.send((x, y, z, yaw_rad, tilt_rad, start_monotonic_s))

    def scene(self) -> SceneSnapshot:
        """The geometry the fake camera draws, between two steps.

        :raises PhysicsError: the child has ended.
        """
        with self._scene_lock:
            try:
                self._scenes.send(None)
                snapshot: SceneSnapshot = self._scenes.recv()
            except (EOFError, OSError) as error:
                raise PhysicsError("the physics process has ended") from error
        return snapshot

    def next_event(self, timeout_s: float) -> TruthChange | None:
        """The next change of contacts, or None if none came within ``timeout_s``.

        :raises PhysicsError: the child failed or ended.
        """
        if not self._events.poll(timeout_s):
            return None
        kind, payload = self._receive()
        if kind == "truth":
            change: TruthChange = payload
            return change
        raise PhysicsError(f"the physics process failed: {payload}")

    def close(self) -> None:
        """Stop the child and wait for it; safe to call twice."""
        with self._cycle_lock, contextlib.suppress(OSError):
            self._cycles.send(None)
        if self._process.pid is not None:
            self._process.join(STOP_TIMEOUT_S)
            if self._process.is_alive():
                self._process.kill()
                self._process.join(STOP_TIMEOUT_S)
        for connection in (self._cycles, self._scenes, self._events, *self._child_ends):
            connection.close()  # closing twice does nothing

    def _receive(self) -> tuple[str, Any]:
        try:
            message: tuple[str, Any] = self._events.recv()
        except (EOFError, OSError):
            self._process.join(STOP_TIMEOUT_S)  # its pipe closes just before it can be waited for
            return ("ended", f"it ended (exit code {self._process.exitcode})")
        return message


def _child_main(
    scenario: Scenario,
    cycle_s: float,
    fifo_priority: int | None,
    shared: SynchronizedArray[float],
    cycles: Connection,
    scenes: Connection,
    events: Connection,
) -> None:
    """The child: rest the plant, say ready, then step (at SCHED_FIFO ``fifo_priority``, if
    given and granted: :meth:`PlantProcess.start` warns when it is not) until told to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C in a terminal is the cell's to handle
    sender: _EventSender | None = None
    try:
        plant = start(scenario)
        if fifo_priority is not None:
            enter_fifo(fifo_priority)
        begun = PlantStart.of(plant)
        sender = _EventSender(events)
        stepper = _Stepper(Drives(plant, cycle_s), shared, sender, begun.truth)
        stepper.publish()
        sender.send(("ready", begun))
        stepper.run(cycles, scenes)
    except Exception:  # noqa: BLE001 - reported to the cell, which stops; the child ends
        error = ("error", traceback.format_exc(limit=5))
        if sender is None:
            with contextlib.suppress(OSError):
                events.send(error)
        else:  # after the events queued before it, and the pipe keeps one writer
            sender.send(error)
            sender.close()
        return
    sender.close()
    os._exit(0)  # told to stop: nothing to flush, and tearing down MuJoCo's model takes 0.2 s


class _EventSender:
    """The child's events, sent from a thread of its own: a cell slow to read them (its pipe
    holds about 64 kB) never holds the physics up. In a CI run the cell's reader was starved,
    the pipe filled, and the physics, which sent them itself, waited until 1.2 s behind."""

    def __init__(self, events: Connection) -> None:
        self._events = events
        self._queue: queue.SimpleQueue[tuple[str, Any] | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name="physics events", daemon=True)
        self._thread.start()

    def send(self, message: tuple[str, Any]) -> None:
        """Queue ``message``; it goes out after those queued before it."""
        self._queue.put(message)

    def close(self) -> None:
        """Send what is queued, waiting at most ``DRAIN_TIMEOUT_S``, then stop."""
        self._queue.put(None)
        self._thread.join(DRAIN_TIMEOUT_S)

    def _run(self) -> None:
        while (message := self._queue.get()) is not None:
            try:
                self._events.send(message)
            except OSError:  # the cell has closed its end
                return


class _Stepper:
    """The child's loop: each step at its wall-clock time (back to back while behind), each
    robot cycle applied at its start, scene requests answered between steps."""

    def __init__(
        self,
        drives: Drives,
        shared: SynchronizedArray[float],
        events: _EventSender,
        truth: GroundTruth,
    ) -> None:
        self._drives = drives
        self._shared = shared
        self._events = events
        self._truth = truth
        self._offset_s = time.monotonic() - drives.now_s()  # monotonic = plant time + offset
        self._pending: deque[tuple[float, Points, float, float]] = deque()  # by start
        self._behind_s = 0.0
        self._late_s = 0.0
        self._step_cost_s = 0.0

    def run(self, cycles: Connection, scenes: Connection) -> None:
        """Until the cell says stop (or its end of the cycles pipe closes)."""
        while True:
            ahead_s = self._drives.now_s() + self._offset_s - time.monotonic()
            for connection in wait([cycles, scenes], timeout=max(0.0, ahead_s)):
                if connection is scenes:
                    scenes.recv()
                    scenes.send(self._drives.plant.scene())
                elif not self._take_cycle(cycles):
                    return
            self._behind_s = time.monotonic() - (self._drives.now_s() + self._offset_s)
            if self._behind_s >= 0.0:  # not woken early by a message
                self._step()

    def _take_cycle(self, cycles: Connection) -> bool:
        try:
            cycle = cycles.recv()
        except EOFError:
            return False
        if cycle is None:
            return False
        x, y, z, yaw, tilt, start_monotonic_s = cycle
        start_s = start_monotonic_s - self._offset_s + DRIVE_DELAY_S
        self._pending.append((start_s, np.array([x, y, z]), yaw, tilt))
        return True

    def _step(self) -> None:
        began = time.perf_counter()
        drives = self._drives
        while self._pending and self._pending[0][0] <= drives.now_s():
            start_s, target, yaw, tilt = self._pending.popleft()
            drives.new_cycle(target, yaw, tilt, start_s)
        drives.step()
        self._late_s = max(self._late_s, self._behind_s)
        truth = drives.plant.ground_truth()
        if truth.contacts != self._truth.contacts:
            self._truth = truth
            change = TruthChange(round(drives.now_s(), 6), truth, round(time.monotonic(), 6))
            self._events.send(("truth", change))
        cost_s = time.perf_counter() - began
        self._step_cost_s += STEP_COST_SMOOTHING * (cost_s - self._step_cost_s)
        self.publish()

    def publish(self) -> None:
        """The newest step's time, lag, cost and wrench, for the cell to read."""
        wrench = self._drives.plant.wrench_sensor()
        with self._shared.get_lock():
            values = self._shared.get_obj()
            values[_TIME] = self._drives.now_s()
            values[_BEHIND] = self._behind_s
            values[_LATE] = self._late_s
            values[_COST] = self._step_cost_s
            values[_WRENCH] = wrench.tolist()
