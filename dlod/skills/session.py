"""``dlod run`` and ``dlod demo``: a task file on a cell, checked first, recorded throughout.

The cell is the drivers of a real cell (``--config CELL.toml``: the RSI endpoint answering from
the motion sampler, the F/T driver feeding the feature stream, the vision worker when the task
watches vision features), or the simulated cell in process (``--sim``: ``fakes.sim.SimCell`` of
the task's ``cell.simulation``, in simulated time, faster than real time). Either way:

1. the task is checked (``dlod check``); with an error nothing opens or moves;
2. the devices open, the recording starts (MCAP in a child process);
3. the runner runs the steps on the 100 Hz control loop, reporting each as it ends;
4. Ctrl-C or SIGTERM cancels the run: the loop stops the robot with a ramp; a failed step,
   a limit or a lost device end it too. The recording is closed in every case, complete up
   to the end.

Exit codes: 0 the task succeeded, 1 it failed (a step, a limit, a lost device), 2 the task or
the cell file is invalid (nothing moved), 130 interrupted.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import sys
from collections.abc import AsyncIterator, Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TextIO

import numpy as np
from numpy.typing import NDArray

from dlod.config import load_section, read_toml
from dlod.control.clock import Clock, SimulatedClock, WallClock
from dlod.control.loop import CellIO, ControlLoop, TickListener
from dlod.control.safety import ControlConfig, SafetyMonitor
from dlod.control.sampler import MotionSampler
from dlod.errors import ConfigError, DlodError, MissingExtraError
from dlod.features.stream import FeatureStream
from dlod.record.loop import TickRecorder
from dlod.record.messages import detectors_metadata
from dlod.record.schema import DETECTORS_METADATA, LogLevel
from dlod.record.writer import Recorder
from dlod.service.realtime import DEFAULT_RT_PRIORITY, enter_realtime
from dlod.signals import EXIT_INTERRUPTED, on_signals
from dlod.skills.check import check_file
from dlod.skills.progress import Progress
from dlod.skills.runner import StepResult, TaskReport, TaskRunner
from dlod.skills.task import TaskFile, step_label

EXIT_OK, EXIT_FAILED = 0, 1  # 2 (invalid input) is the CLI's; 130 is dlod.signals'
LINK_UP_TIMEOUT_S = 10.0
"""How long ``dlod run --config`` waits for the robot's first packet."""
FRAME_JPEG_QUALITY = 85
"""The recorded camera frames' JPEG quality (about 50 kB a 640 x 480 frame, 1.2 MB/s at 25 Hz)."""


class Session(Protocol):
    """A cell to run on: its IO for the loop, its clock, the stream it feeds."""

    cell: CellIO
    clock: Clock
    stream: FeatureStream
    devices: tuple[str, ...]

    def truth(self, t_s: float) -> str | None:
        """The simulated contact state at ``t_s`` (None for a real cell)."""
        ...

    def truth_contacts(self, t_s: float) -> tuple[str, Sequence[str]]:
        """The simulated state and its named contacts (for the recording)."""
        ...

    def frame(self) -> tuple[float, NDArray[np.uint8] | bytes] | None:
        """The newest camera frame (capture stamp, BGR image or JPEG) to record, or None."""
        ...

    def wrenches(self) -> tuple[Sequence[float], Sequence[float]] | None:
        """The newest F/T sample, raw and tared (N, N·m), to record, or None."""
        ...

    def actual_pose_mm_deg(self) -> Sequence[float] | None:
        """The robot's newest actual TCP pose (RSI ``RIst``) to record, or None."""
        ...


@dataclass
class RunOptions:
    """What ``dlod run`` was asked."""

    task: Path
    config: Path | None = None  # the cell file (drivers, and the [control] limits)
    sim: bool = False
    simulation: str | None = None  # overrides the task's cell.simulation
    record: Path | None = None  # the MCAP file; None: next to nothing (not recorded)
    realtime: bool = False  # SCHED_FIFO and mlockall once the drivers are open (not with sim)


class SimSession:
    """The simulated cell of a scenario, in simulated time (imports ``fakes``)."""

    def __init__(self, simulation: str, control: ControlConfig, *, camera: bool = False) -> None:
        try:
            from fakes.scenarios.catalog import scenarios
            from fakes.sim import SimCell
        except ImportError as error:  # pragma: no cover - the sim extra is missing
            raise MissingExtraError("dlod run --sim", "sim", str(error.name)) from error
        found = scenarios()
        if simulation not in found:
            known = ", ".join(sorted(found))
            raise ConfigError(None, f"no simulated cell {simulation!r}; known: {known}")
        self.sim = SimCell(found[simulation], camera=camera)
        self.cell: CellIO = self.sim
        self.devices: tuple[str, ...] = ("robot", "ft", "camera") if camera else ("robot", "ft")
        self.stream = FeatureStream()
        self.sim.connect(self.stream)
        self.clock: Clock = SimulatedClock(
            control.period_s, start_s=self.sim.now_s(), on_advance=self.sim.advance_to
        )

    def frame(self) -> tuple[float, NDArray[np.uint8]] | None:
        return self.sim.frame()

    def wrenches(self) -> tuple[Sequence[float], Sequence[float]] | None:
        return self.sim.wrenches()

    def actual_pose_mm_deg(self) -> None:
        """None: the simulated robot's packets carry no ``RIst``."""

    def truth(self, t_s: float) -> str:
        """The simulated contacts, ``E/groove.E1 & E/groove.E3``, or ``N``."""
        return self.sim.truth_at(t_s).text()

    def truth_contacts(self, t_s: float) -> tuple[str, Sequence[str]]:
        found = self.sim.truth_at(t_s).to_dict()
        contacts = found["contacts"]
        return str(found["state"]), [str(c) for c in contacts] if isinstance(contacts, list) else []


class DriverCell:
    """The drivers as the control loop's cell: the sampler, the newest wrench, device ages."""

    def __init__(self, endpoint: Any, ft: Any, vision: Any | None) -> None:  # noqa: ANN401
        self._endpoint, self._ft, self._vision = endpoint, ft, vision
        self.sampler: MotionSampler = endpoint.command

    def wrench(self) -> Sequence[float] | None:
        sample = self._ft.latest
        return None if sample is None else list(sample.tared.as_array())

    def wrenches(self) -> tuple[Sequence[float], Sequence[float]] | None:
        """The newest sample's raw and tared wrench."""
        sample = self._ft.latest
        return None if sample is None else (sample.raw.as_array(), sample.tared.as_array())

    def actual_pose_mm_deg(self) -> Sequence[float] | None:
        """The newest ``<Rob>``'s ``RIst``, if it carries one."""
        state = self._endpoint.latest
        return None if state is None else state.rist_mm_deg

    def ages_s(self, now_s: float) -> Mapping[str, float]:
        ages = {"robot": self._endpoint.age_s(), "ft": self._ft.age_s()}
        if self._vision is not None:
            ages["camera"] = self._vision.age_s()
        return ages


@contextlib.asynccontextmanager
async def driver_session(
    config: Path, control: ControlConfig, *, vision: bool, frames: bool = False
) -> AsyncIterator[Session]:
    """Open the cell's drivers (robot, F/T, and with ``vision`` the vision worker) until the
    end; ``frames``: the vision worker also sends its frames as JPEG (to record them). What
    start-up allocated is frozen out of the garbage collector's scans (``gc.freeze``)."""
    from dlod.drivers.ft_sensor import FtConfig, FtDriver
    from dlod.drivers.kuka_rsi import RsiConfig, RsiEndpoint

    robot = load_section(config, "robot", RsiConfig)
    if robot.mode != "relative":
        raise ConfigError(config, "dlod run corrects in relative mode only", key="robot.mode")
    stream = FeatureStream()
    sampler = MotionSampler(robot.cycle_ms / 1000.0)
    async with contextlib.AsyncExitStack() as stack:
        endpoint = await stack.enter_async_context(RsiEndpoint(robot, command=sampler))
        await endpoint.wait_link_up(LINK_UP_TIMEOUT_S)
        ft = await stack.enter_async_context(FtDriver(load_section(config, "ft", FtConfig)))
        ft.add_callback(stream.push_ft)
        worker = None
        if vision:
            worker = await stack.enter_async_context(_vision_worker(config, frames))
            stack.push_async_callback(_forward_vision(worker, stream))
        cell = DriverCell(endpoint, ft, worker)
        gc.freeze()  # start-up's objects are never scanned again: the loop's collections are short
        yield _Drivers(cell, WallClock(control.period_s), stream, worker)


class _Drivers:
    def __init__(
        self,
        cell: DriverCell,
        clock: Clock,
        stream: FeatureStream,
        vision: Any | None,  # noqa: ANN401
    ) -> None:
        self.cell: CellIO = cell
        self._drivers = cell
        self.clock, self.stream, self._vision = clock, stream, vision
        self.devices: tuple[str, ...] = ("robot", "ft") + (("camera",) if vision else ())

    def wrenches(self) -> tuple[Sequence[float], Sequence[float]] | None:
        return self._drivers.wrenches()

    def actual_pose_mm_deg(self) -> Sequence[float] | None:
        return self._drivers.actual_pose_mm_deg()

    def truth(self, t_s: float) -> str | None:
        return None

    def truth_contacts(self, t_s: float) -> tuple[str, Sequence[str]]:
        return ("", ())

    def frame(self) -> tuple[float, bytes] | None:
        sample = None if self._vision is None else self._vision.latest
        return None if sample is None or sample.jpeg is None else (sample.capture_s, sample.jpeg)


def _vision_worker(config: Path, frames: bool) -> Any:  # noqa: ANN401 - a VisionWorker, lazily
    """The camera's vision worker, as the ``[camera]`` and ``[vision]`` sections say."""
    from dlod.drivers.camera import CameraConfig
    from dlod.features.vision import VisionConfig, VisionWorker

    camera = load_section(config, "camera", CameraConfig)
    has_vision = "vision" in read_toml(config)
    vision = load_section(config, "vision", VisionConfig) if has_vision else VisionConfig()
    reference = vision.reference_image
    image = None if reference is None else Path(config).parent / reference
    quality = FRAME_JPEG_QUALITY if frames else None
    return VisionWorker(
        camera, vision, mode=vision.mode, reference_image=image, frame_jpeg_quality=quality
    )


def _forward_vision(vision: Any, stream: FeatureStream) -> Callable[[], Any]:  # noqa: ANN401
    """Feed the worker's samples to the stream in a task; the callback ends it."""

    async def forward() -> None:
        async for sample in vision:
            stream.push_vision_features(sample.capture_s, sample.features)

    task = asyncio.ensure_future(forward())

    async def stop() -> None:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError, DlodError):
            await task

    return stop


def _features(task: TaskFile) -> list[str]:
    """Every feature a step of the task watches, in order."""
    found: dict[str, None] = {}
    for step in task.steps:
        detect = getattr(step, "detect", None)
        for feature in detect.features if detect is not None else ():
            found[feature] = None
        for feature in getattr(step, "max_peak_to_peak", {}):
            found[feature] = None
    return list(found)


def control_config(config: Path | None) -> ControlConfig:
    """The cell file's ``[control]`` section, or the defaults."""
    if config is None or "control" not in read_toml(config):
        return ControlConfig()
    return load_section(config, "control", ControlConfig)


async def run(options: RunOptions, out: TextIO | None = None) -> int:
    """Check the task, open the cell, run and record it; the exit code (module docstring).
    Progress and the report go to ``out`` (stdout by default)."""
    out = out or sys.stdout
    checked = check_file(options.task, options.config)
    for line, column, finding in checked.located(checked.warnings):
        out.write(f"{options.task}:{line}:{column}: warning: {finding.message}\n")
    checked.raise_for_errors()  # a TaskFileError: nothing has opened
    task = checked.task.model
    config = options.config
    if config is None and task.cell.config is not None:
        config = (options.task.parent / task.cell.config).resolve()
    control = control_config(config)
    async with _session(options, task, config, control) as session:
        if options.realtime:
            _enter_realtime(out)
        return await run_on(session, task, options, control, out)


def _enter_realtime(out: TextIO) -> None:
    """As the daemon does with ``[service] realtime``: refused, say so and run on."""
    for problem in enter_realtime(DEFAULT_RT_PRIORITY):
        out.write(f"warning: realtime: {problem}; running without it\n")


@contextlib.asynccontextmanager
async def _session(
    options: RunOptions, task: TaskFile, config: Path | None, control: ControlConfig
) -> AsyncIterator[Session]:
    if options.sim:
        if options.realtime:
            raise ConfigError(None, "--realtime is for a cell's drivers (--config), not --sim")
        simulation = options.simulation or task.cell.simulation
        if simulation is None:
            raise ConfigError(options.task, "no simulated cell: give --simulation NAME", "cell")
        yield SimSession(simulation, control, camera=watches_vision(task))
        return
    if config is None:
        raise ConfigError(None, "give --config CELL.toml (or --sim)", key="config")
    frames = options.record is not None
    async with driver_session(config, control, vision=watches_vision(task), frames=frames) as cell:
        yield cell


def watches_vision(task: TaskFile) -> bool:
    """Whether a step of the task watches a vision feature."""
    return any(f.startswith("vision.") for f in _features(task))


async def run_on(
    session: Session,
    task: TaskFile,
    options: RunOptions,
    control: ControlConfig,
    out: TextIO,
    *,
    signals: bool = True,
    listeners: Sequence[TickListener] = (),
    on_step: Callable[[int, str], None] | None = None,
) -> int:
    """Run a checked task on an open session; the exit code. ``signals``: Ctrl-C and SIGTERM
    cancel the run (a daemon handles them itself); ``listeners`` see every tick; ``on_step``
    is told each step's index and label as it starts."""
    vision = watches_vision(task)  # an open camera the task does not watch cannot stop it
    devices = [device for device in session.devices if device != "camera" or vision]
    loop = ControlLoop(
        session.clock, session.cell, session.stream, SafetyMonitor(control), devices=devices
    )
    for listener in listeners:
        loop.add_listener(listener)
    features = _features(task)
    sim = options.sim
    name = task.cell.simulation if sim else task.cell.name
    out.write(f"dlod run: {options.task}: {len(task.steps)} steps on {name}\n")
    out.flush()
    labels = [step_label(k, step) for k, step in enumerate(task.steps)]
    progress = Progress(out, title=f"{options.task.name} on {name}", steps=labels)
    loop.add_listener(progress)
    async with _recording(options.record, session, loop, features) as ticks:

        def step_ended(result: StepResult) -> None:
            progress.step_ended(result)
            if ticks is not None:
                motion = "stopped" if result.ok else "fault"
                now = session.clock.now_s()
                ticks.state(now, result.recognised, None, motion=motion, task_step=result.label)
                level = LogLevel.INFO if result.ok else LogLevel.ERROR
                ticks.log(now, level, result.line())

        def step_started(index: int, step: object, stream: FeatureStream) -> None:
            if on_step is not None:
                on_step(index, labels[index])
            if ticks is not None:
                detectors = detectors_metadata({f: stream.detectors(f) for f in features})
                if index == 0:  # dlod replay re-runs these
                    ticks.recorder.add_metadata(DETECTORS_METADATA, detectors)
                ticks.recorder.add_metadata(f"{DETECTORS_METADATA}.step{index + 1}", detectors)

        truth = session.truth if isinstance(session, SimSession) else None
        runner = TaskRunner(
            loop,
            material=task.workpiece.material,
            truth=truth,
            on_step=step_ended,
            on_start=step_started,
        )
        current = asyncio.current_task()
        cancel = current.cancel if current is not None else lambda: None
        with progress, on_signals(cancel) if signals else contextlib.nullcontext():
            try:
                report = await runner.run(task)
            except asyncio.CancelledError:
                if current is not None:
                    current.uncancel()  # handled here: the recording still closes cleanly
                if ticks is not None:
                    ticks.log(session.clock.now_s(), LogLevel.WARNING, "interrupted: stopped")
                out.write("dlod run: interrupted: the robot was stopped with a ramp\n")
                return EXIT_INTERRUPTED
    _summary(report, loop, out, options.record)
    return EXIT_OK if report.ok else EXIT_FAILED


@contextlib.asynccontextmanager
async def _recording(
    path: Path | None, session: Session, loop: ControlLoop, features: Sequence[str]
) -> AsyncIterator[TickRecorder | None]:
    if path is None:
        yield None
        return
    async with Recorder(path, clock=session.clock.now_s) as recorder:
        simulated = isinstance(session, SimSession)
        ticks = TickRecorder(
            recorder,
            features=features,
            wrench=session.wrenches,
            actual=session.actual_pose_mm_deg,
            truth=session.truth_contacts if simulated else None,
            frame=session.frame,
        )
        loop.add_listener(ticks)
        yield ticks


def _summary(report: TaskReport, loop: ControlLoop, out: TextIO, record: Path | None) -> None:
    out.write(report.table() + "\n")
    stats = loop.stats()
    cycle = stats.cycle
    out.write(
        f"control loop: {cycle.count} ticks, cycle p50 {cycle.p50_s * 1e3:.3f} ms, "
        f"p99 {cycle.p99_s * 1e3:.3f} ms, max {cycle.max_s * 1e3:.3f} ms, "
        f"overruns {stats.clock.overruns}\n"
    )
    if record is not None:
        out.write(f"recording: {record}\n")
    out.flush()
