"""``dlod serve``: the cell's drivers open for good, tasks submitted over a control socket.

::

    dlod serve --config /etc/dlod/cell.toml      # as systemd/dlod.service starts it
    dlod ctl submit /srv/tasks/hose.json --wait  # from the cell PC's shell or a line controller

**Life.** The drivers open (the robot's link up, the F/T board, and the vision worker when the
cell file has a ``[vision]`` section); the control socket listens; ``READY=1``. From then on the
100 Hz control loop never stops: idle it holds the robot still and checks the limits and the
links every tick (a change is logged); a submitted task runs on it, one at a time, exactly as
``dlod run --config`` runs it (checked first, recorded to ``record_dir``, stopped with a ramp on
any fault), and then the loop is idle again. A task that arrives while another runs is refused
("busy"): the cell has one robot, and the line controller decides what comes next.

**systemd.** ``READY=1`` once the devices are open; ``WATCHDOG=1`` from the control loop's own
ticks (every half of ``WatchdogSec``), so a loop that stalls is killed and restarted while a
loop that ticks is not; ``STATUS=`` every ``status_interval_s`` (state, task step, link ages);
``STOPPING=1`` on SIGTERM. Log lines go to stderr with syslog priorities (:mod:`.journal`).

**Stopping.** SIGTERM or SIGINT: ``STOPPING=1``, the running task is cancelled (the robot
stops with a ramp, its recording is closed, complete), the socket closes, the drivers close,
exit 0.
"""

from __future__ import annotations

import asyncio
import contextlib
import datetime
import itertools
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dlod.config import read_toml
from dlod.control.loop import ControlLoop, TickContext
from dlod.control.safety import ControlConfig, SafetyMonitor, Trip
from dlod.errors import DlodError, OutputError, ProtocolError, TaskFileError
from dlod.service.config import ServiceConfig
from dlod.service.journal import Journal, JournalOut, Priority
from dlod.service.notify import Notifier
from dlod.service.protocol import (
    MAX_LINE_BYTES,
    Abort,
    Status,
    Submit,
    decode_request,
    encode,
    refusal,
)
from dlod.service.realtime import enter_realtime
from dlod.signals import EXIT_INTERRUPTED, on_signals
from dlod.skills.check import check_file
from dlod.skills.session import (
    EXIT_FAILED,
    EXIT_OK,
    RunOptions,
    Session,
    control_config,
    driver_session,
    run_on,
    watches_vision,
)
from dlod.skills.task import TaskFile

OUTCOMES = {EXIT_OK: "succeeded", EXIT_FAILED: "failed", EXIT_INTERRUPTED: "aborted"}


@dataclass
class RunResult:
    """How a submitted task ended; ``lines`` are its progress and report."""

    run: int
    task: str
    exit_code: int
    recording: str | None
    lines: list[str]

    @property
    def outcome(self) -> str:
        """``succeeded``, ``failed`` or ``aborted``."""
        return OUTCOMES.get(self.exit_code, "failed")

    def as_dict(self) -> dict[str, Any]:
        """For the control socket."""
        return {
            "run": self.run,
            "task": self.task,
            "outcome": self.outcome,
            "exit_code": self.exit_code,
            "recording": self.recording,
            "lines": self.lines,
        }


@dataclass
class _Run:
    number: int
    path: Path
    task: TaskFile
    ended: asyncio.Event = field(default_factory=asyncio.Event)
    step: str | None = None  # "2: lay onto E1"
    result: RunResult | None = None

    def step_began(self, index: int, label: str) -> None:
        self.step = f"{index + 1}: {label}"


class Daemon:
    """The service behind ``dlod serve`` (see the module docstring).

    :param config: the cell file (the drivers' sections, ``[control]``, ``[vision]``).
    :param service: the socket, the recordings' folder, real-time scheduling.
    """

    def __init__(
        self,
        config: Path,
        service: ServiceConfig,
        *,
        notifier: Notifier | None = None,
        journal: Journal | None = None,
    ) -> None:
        self.config = config
        self.service = service
        self.notifier = notifier or Notifier()
        self.journal = journal or Journal()
        self._control: ControlConfig = control_config(config)
        self._vision = "vision" in read_toml(config)
        self._session: Session | None = None
        self._stopping = asyncio.Event()
        self._numbers = itertools.count(1)
        self._runs: dict[int, _Run] = {}
        self._pending: _Run | None = None
        self._running: _Run | None = None
        self._current: asyncio.Future[int] | None = None
        self._clients: set[asyncio.StreamWriter] = set()
        self._idle_trip: str | None = None
        self._idle_limit: str | None = None  # of the tick before
        self._next_watchdog_s = self._next_status_s = 0.0

    async def serve(self) -> int:
        """Open the cell, serve until SIGTERM or SIGINT (or :meth:`stop`); the exit code.

        :raises ~dlod.errors.DlodError: a device could not be opened, the socket not bound.
        """
        try:
            await self._serve()
        finally:
            self.notifier.close()
        self.journal.log(Priority.INFO, "stopped: the drivers are closed")
        return EXIT_OK

    async def _serve(self) -> None:
        self._prepare_record_dir()
        frames = self.service.record_dir is not None
        cell = driver_session(self.config, self._control, vision=self._vision, frames=frames)
        async with cell as session, self._listening():
            self._session = session
            idle = ControlLoop(
                session.clock,
                session.cell,
                session.stream,
                SafetyMonitor(self._control),
                devices=session.devices,
            )
            idle.add_listener(self._on_tick)
            self._realtime()  # driver_session froze start-up's objects out of the GC's scans
            self.journal.log(Priority.INFO, f"ready: {self.config}, socket {self.service.socket}")
            self.notifier.ready(self._status_line())
            with on_signals(self.stop):
                try:
                    await self._loop(idle, session)
                finally:
                    await self._end_current()

    def stop(self) -> None:
        """Stop serving: the running task is stopped with a ramp, then everything closes."""
        if self._stopping.is_set():
            return
        self._stopping.set()
        self.notifier.stopping("stopping")
        self.journal.log(Priority.NOTICE, "stopping")
        if self._current is not None:
            self._current.cancel()

    def status(self) -> dict[str, Any]:
        """The state (``idle``, ``running``, ``stopping``), the run, its step, the links, the
        last result."""
        running = self._running
        ended = [run.result for run in self._runs.values() if run.result is not None]
        state = "stopping" if self._stopping.is_set() else "running" if running else "idle"
        return {
            "state": state,
            "run": running.number if running else None,
            "task": str(running.path) if running else None,
            "step": running.step if running else None,
            "links": self._links(),
            "idle_trip": self._idle_trip,
            "last": ended[-1].as_dict() if ended else None,
        }

    # -- the loop ------------------------------------------------------------------------------

    async def _loop(self, idle: ControlLoop, session: Session) -> None:
        while not self._stopping.is_set():
            if self._pending is not None:
                await self._run(self._pending, session)
            else:
                self._note_idle(await idle.idle_tick())

    async def _run(self, run: _Run, session: Session) -> None:
        """Run a submitted task on the open cell, as ``dlod run`` would; keep its result."""
        self._pending, self._running = None, run
        record = self._recording_path(run)
        options = RunOptions(task=run.path, config=self.config, record=record)
        out = JournalOut(self.journal, prefix=f"run {run.number}: ")
        current = asyncio.ensure_future(
            run_on(
                session,
                run.task,
                options,
                self._control,
                out,
                signals=False,
                listeners=(self._on_tick,),
                on_step=run.step_began,
            )
        )
        self._current = current
        await asyncio.wait([current])
        code = self._exit_code(current, out)
        self._current, self._running = None, None
        recorded = str(record) if record is not None and record.is_file() else None
        run.result = RunResult(run.number, str(run.path), code, recorded, out.lines)
        run.ended.set()
        priority = {EXIT_OK: Priority.INFO, EXIT_INTERRUPTED: Priority.WARNING}
        line = f"run {run.number}: {run.result.outcome} (exit {code}): {run.path}"
        self.journal.log(priority.get(code, Priority.ERROR), line)

    def _exit_code(self, current: asyncio.Future[int], out: JournalOut) -> int:
        if current.cancelled():  # aborted before its first step began
            return EXIT_INTERRUPTED
        error = current.exception()
        if error is None:
            return current.result()
        if isinstance(error, DlodError):  # a device failed, the recording could not be written
            out.write(f"error: {error}\n")
            return EXIT_FAILED
        raise error

    async def _end_current(self) -> None:
        """Stop the running task (ramp) and end a submitted one that has not started."""
        if self._current is not None:
            self._current.cancel()
            with contextlib.suppress(asyncio.CancelledError, DlodError):
                await self._current
        self._abort()  # the one still pending, if any: its waiters get their answer

    def _on_tick(self, context: TickContext) -> None:
        now = time.monotonic()
        interval = self.notifier.watchdog_interval_s
        if interval is not None and now >= self._next_watchdog_s:
            self.notifier.watchdog()
            self._next_watchdog_s = now + interval
        if now >= self._next_status_s:
            self.notifier.status(self._status_line())
            self._next_status_s = now + self.service.status_interval_s

    def _note_idle(self, trip: Trip | None) -> None:
        """Log a limit or link that trips while idle on two ticks in a row, and its recovery,
        once each (one tick's trip is the wrench sampled just before the tare at start-up)."""
        limit = None if trip is None else trip.limit
        confirmed = limit == self._idle_limit
        self._idle_limit = limit
        reported = None if self._idle_trip is None else self._idle_trip.split(":")[0]
        if not confirmed or limit == reported:
            return
        if trip is None:
            self.journal.log(Priority.INFO, "idle: every limit and link is fine again")
        else:
            self.journal.log(Priority.WARNING, f"idle: {trip}")
        self._idle_trip = None if trip is None else str(trip)

    # -- the control socket --------------------------------------------------------------------

    @contextlib.asynccontextmanager
    async def _listening(self) -> Any:  # noqa: ANN401 - an async context manager
        path = self.service.socket
        with contextlib.suppress(FileNotFoundError):
            if path.is_socket():
                path.unlink()  # left by a daemon that was killed
        try:
            server = await asyncio.start_unix_server(
                self._client, path=str(path), limit=MAX_LINE_BYTES
            )
        except OSError as error:
            raise OutputError(path, f"cannot listen: {error.strerror or error}") from error
        os.chmod(path, 0o660)  # the service's group may submit
        try:
            yield
        finally:
            server.close()
            for writer in list(self._clients):
                writer.close()
            await server.wait_closed()
            with contextlib.suppress(FileNotFoundError):
                path.unlink()

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self._clients.add(writer)
        try:
            while line := await reader.readline():
                writer.write(encode(await self._answer(line)))
                await writer.drain()
        except ValueError:  # a line beyond the limit: say so, then hang up
            writer.write(encode(refusal(f"a request longer than {MAX_LINE_BYTES} bytes")))
        except ConnectionError:
            pass
        finally:
            self._clients.discard(writer)
            writer.close()

    async def _answer(self, line: bytes) -> dict[str, Any]:
        try:
            request = decode_request(line)
        except ProtocolError as error:
            return refusal(str(error))
        if isinstance(request, Submit):
            return self._submit(Path(request.task))
        if isinstance(request, Status):
            return {"ok": True, "status": self.status()}
        if isinstance(request, Abort):
            return {"ok": True, "run": self._abort()}
        return await self._wait(request.run)

    def _submit(self, path: Path) -> dict[str, Any]:
        busy = self._running or self._pending
        if self._stopping.is_set():
            return refusal("the daemon is stopping")
        if busy is not None:
            return refusal(f"busy: run {busy.number} ({busy.path}) is running", run=busy.number)
        if not path.is_absolute():
            return refusal(f"{path}: give the task's absolute path")
        try:
            checked = check_file(path, self.config)
            checked.raise_for_errors()
        except TaskFileError as error:
            lines = [f"{error.path}:{line}:{column}: {text}" for line, column, text in error.errors]
            return refusal("the task is invalid: nothing moved", errors=lines)
        except DlodError as error:  # the cell file changed under the daemon, say
            return refusal(str(error))
        task = checked.task.model
        if watches_vision(task) and not self._vision:
            return refusal(f"{path}: a step watches vision; {self.config} has no [vision]")
        run = _Run(next(self._numbers), path, task)
        self._runs[run.number] = run
        self._pending = run
        warnings = [
            f"{path}:{line}:{column}: warning: {finding.message}"
            for line, column, finding in checked.located(checked.warnings)
        ]
        self.journal.log(Priority.INFO, f"run {run.number}: submitted {path}")
        return {"ok": True, "run": run.number, "warnings": warnings}

    def _abort(self) -> int | None:
        run = self._running or self._pending
        if run is None:
            return None
        if run is self._pending:  # not started: it ends at once
            self._pending = None
            run.result = RunResult(run.number, str(run.path), EXIT_INTERRUPTED, None, [])
            run.ended.set()
        elif self._current is not None:
            self._current.cancel()
        self.journal.log(Priority.WARNING, f"run {run.number}: abort requested")
        return run.number

    async def _wait(self, number: int) -> dict[str, Any]:
        run = self._runs.get(number)
        if run is None:
            return refusal(f"no run {number}")
        await run.ended.wait()
        if run.result is None:  # ended is set only with a result
            return refusal(f"run {number} has no result")
        return {"ok": True, "result": run.result.as_dict()}

    # -- helpers -------------------------------------------------------------------------------

    def _links(self) -> dict[str, dict[str, Any]]:
        if self._session is None:
            return {}
        ages = self._session.cell.ages_s(self._session.clock.now_s())
        limits = {
            "robot": self._control.robot_max_age_s,
            "ft": self._control.ft_max_age_s,
            "camera": self._control.camera_max_age_s,
        }
        return {
            device: {"age_ms": round(age * 1e3, 1), "up": age <= limits.get(device, float("inf"))}
            for device, age in ages.items()
        }

    def _status_line(self) -> str:
        links = ", ".join(
            f"{device} {'ok' if link['up'] else 'LOST'}" for device, link in self._links().items()
        )
        running = self._running
        if self._stopping.is_set():
            doing = "stopping"
        elif running is not None:
            doing = f"run {running.number}, step {running.step or '-'}"
        else:
            doing = "idle"
        return f"{doing}; {links}" if links else doing

    def _recording_path(self, run: _Run) -> Path | None:
        folder = self.service.record_dir
        if folder is None:
            return None
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        return folder / f"{stamp}-run{run.number}-{run.path.stem}.mcap"

    def _prepare_record_dir(self) -> None:
        folder = self.service.record_dir
        if folder is None:
            return
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise OutputError(folder, f"cannot make the recordings' folder: {error}") from error

    def _realtime(self) -> None:
        if not self.service.realtime:
            return
        for problem in enter_realtime(self.service.rt_priority):
            self.journal.log(Priority.WARNING, f"realtime: {problem}; running without it")
