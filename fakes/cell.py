"""The whole simulated cell: the plant with the fake robot, F/T sensor and camera around it.

``python -m fakes.cell --scenario NAME [--rsi HOST:PORT] [--can LINK] [--camera-port PORT]
[--realtime | --fast] [--priority PRIO] [--physics-priority PRIO] [--faults SPEC] [--truth FILE]
[--seconds S] [--yaw]``

The scenario gives the cell (material, obstacles, the DLO at rest); its scripted moves are not
played: the flange follows the fake robot, and the robot follows the RSI corrections of whoever
answers at ``--rsi`` (the dlod daemon). The robot's base frame is the world frame in mm; its
TCP is the flange (the sensor's face), starting where the scenario starts. When the scenario's
plant has a yaw joint (``--yaw`` gives it one), RSI's A (the turn about the base Z axis) turns
the tool: the cell opens the A correction to +-``YAW_CORRECTION_DEG`` and the plant's yaw
follows the robot's A. When it has a tilt joint (``groove-insertion-tilt``), RSI's B (about the
base Y axis) tilts the tool the same way, within +-``TILT_CORRECTION_DEG``.

- ``--realtime`` (default): the physics runs in its own process paced to the wall clock
  (:mod:`fakes.plant.process`), the robot on absolute 12 ms deadlines; F/T sensor and camera on
  the monotonic clock. ``--priority PRIO`` runs the cell's threads at SCHED_FIFO PRIO,
  ``--physics-priority PRIO`` its physics, to keep pace on a busy machine (:mod:`fakes.priority`).
- ``--fast``: simulated time. The robot runs in lockstep (a cycle ends when its answer has come)
  and each cycle advances the physics to the cycle's time; F/T sensor and camera run on
  simulated time.

An RSI run ends at a fault, a Stop, or after ``Timeout`` cycles without answers (so at once when
nobody answers); the cell logs the pendant message and starts RSI again after ``RESTART_S``, as
a KRL program looping over RSI_ON and RSI_OFF does. The robot's send faults apply to the first
run that was answered. ``--can`` is ``socketcand:HOST:PORT``, ``slcan:pty``, ``slcan:tcp:PORT``
or ``virtual:CHANNEL`` (python-can's in-process bus, for tests that build a :class:`Cell`
themselves).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from types import FrameType, TracebackType
from typing import TextIO

import numpy as np
from numpy.typing import NDArray

from fakes.camera import FakeCamera, MjpegServer, Renderer
from fakes.faults import CellFaults, FaultSchedule, FtFault, FtFaultKind, parse_cell_faults
from fakes.ft_sensor.device import FakeFtSensor, FtSensorConfig
from fakes.ft_sensor.slcan import SlcanAdapter
from fakes.ft_sensor.socketcand import SocketcandHub
from fakes.ft_sensor.virtual import VirtualBusSensor
from fakes.plant.drives import Drives
from fakes.plant.plant import Plant
from fakes.plant.process import PlantProcess, PlantStart, TruthChange
from fakes.plant.truth import GroundTruth
from fakes.priority import enter_fifo, threads_at_fifo
from fakes.robot import FakeRobot, RobotConfig, SimulatedClock, TimeMode
from fakes.robot.config import Pose6
from fakes.scenarios.catalog import scenarios
from fakes.scenarios.frames import cell_camera
from fakes.scenarios.scenario import Scenario, start
from fakes.scene import SceneSnapshot

logger = logging.getLogger("fakes.cell")

PAPER_RESOLUTION = FtSensorConfig(torque_scale=0.01)
"""An F/T board with torque noise of about 2e-5 N·m, the paper's sensor (sigma 4e-5 N·m)
rather than the Mini45's 3e-3; it saturates near 0.2 N·m, ten times the hose's moments."""

YAW_CORRECTION_DEG = 45.0
"""POSCORR of A with a yaw plant, from each run's start (the monitor 5 degrees more): room for
the groove task's turns."""
TILT_CORRECTION_DEG = 45.0
"""POSCORR of B with a tilt plant, the same way: the groove task tilts about 30 degrees. C stays
fixed: no plant rolls."""

RESTART_S = 1.0  # wall time between an RSI run's end and the next RSI_ON
WAIT_POLL_S = 0.001
FOLLOW_POLL_S = 0.05  # realtime: how often the physics' pace is looked at
BEHIND_WARNING_S = 0.02  # realtime: physics this far behind the wall clock is logged
WARN_EVERY_S = 5.0  # at most one such warning in this long
GIL_SWITCH_INTERVAL_S = 0.0005
"""How long one of the cell's threads may hold the GIL while another waits for it (Python's
default is 5 ms): the robot's and the sensor's threads wake for a datagram or a poll and must
answer within a fraction of the robot's cycle, while the camera's renders for milliseconds."""
FOLLOWER = "fake cell: truth, faults"  # realtime: the thread that follows the physics' events


@dataclass(frozen=True)
class CanLink:
    """Where the F/T sensor's CAN bus is served."""

    kind: str  # "socketcand", "slcan-pty", "slcan-tcp" or "virtual"
    host: str = "127.0.0.1"
    port: int = 0
    channel: str = "ft"

    @classmethod
    def parse(cls, text: str) -> CanLink:
        """``socketcand:HOST:PORT``, ``slcan:pty``, ``slcan:tcp:PORT`` or ``virtual:CHANNEL``.

        :raises ValueError: for anything else.
        """
        parts = text.split(":")
        try:
            if parts[0] == "socketcand" and len(parts) == 3:
                return cls("socketcand", parts[1], int(parts[2]))
            if parts == ["slcan", "pty"]:
                return cls("slcan-pty")
            if parts[:2] == ["slcan", "tcp"] and len(parts) == 3:
                return cls("slcan-tcp", port=int(parts[2]))
            if parts[0] == "virtual" and len(parts) == 2 and parts[1]:
                return cls("virtual", channel=parts[1])
        except ValueError:
            pass
        raise ValueError(
            f"CAN link {text!r} is not socketcand:HOST:PORT, slcan:pty, slcan:tcp:PORT "
            "or virtual:CHANNEL"
        )


@dataclass(frozen=True)
class CellConfig:
    """One simulated cell; the defaults are the endpoints a dlod cell config expects."""

    scenario: Scenario
    rsi_address: tuple[str, int] = ("127.0.0.1", 49152)  # where the robot sends (the PC)
    can: CanLink = field(default_factory=lambda: CanLink("socketcand", "127.0.0.1", 29536))
    camera_port: int | None = 8081  # None: no camera; 0: any free port
    realtime: bool = True
    fifo_priority: int | None = None  # realtime: SCHED_FIFO for its threads (fakes.priority)
    physics_priority: int | None = None  # realtime: SCHED_FIFO for its physics process
    faults: CellFaults = field(default_factory=CellFaults)
    ft: FtSensorConfig = PAPER_RESOLUTION
    robot: RobotConfig = field(default_factory=RobotConfig)  # address and start pose are set

    def __post_init__(self) -> None:
        if (self.fifo_priority, self.physics_priority) != (None, None) and not self.realtime:
            raise ValueError("a real-time priority is for a cell paced to the wall clock")


class Cell:
    """Plant, robot, sensor and camera of one scenario, running until closed.

    ``with Cell(config) as cell:`` starts everything; ``cell.endpoints`` says where each device
    listens; ``cell.truth`` holds every change of contacts with its scenario time.

    A real-time cell's plant steps in a child process (:class:`~fakes.plant.process.
    PlantProcess`), which the cell's threads only read and command; a lockstep cell's steps in
    the robot's thread, each cycle up to the cycle's time, and :attr:`plant` is open to look at.
    """

    def __init__(self, config: CellConfig, truth_out: TextIO | None = None) -> None:
        self.config = config
        self.truth_out = truth_out  # every change of contacts as a JSON line, if given
        self._stop = threading.Event()
        cycle_s = config.robot.cycle_s
        self._process: PlantProcess | None = None  # realtime
        self._lockstep: _LockstepPlant | None = None
        self._physics: PlantProcess | _LockstepPlant  # the one of them, for what both do
        if config.realtime:
            self._physics = self._process = PlantProcess(
                config.scenario, cycle_s, config.physics_priority
            )
        else:
            self._physics = self._lockstep = _LockstepPlant(config.scenario, cycle_s)
        begun = self._physics.start()
        self._target = np.array(begun.flange_target_w_m)
        self._yaw_rad = begun.yaw_target_rad
        self._yaw_joint = begun.yaw_joint
        self._start_a_deg = config.robot.start_pose[3]  # the robot's A at plant yaw 0
        self._tilt_rad = begun.tilt_target_rad
        self._tilt_joint = begun.tilt_joint
        self._start_b_deg = config.robot.start_pose[4]  # the robot's B at plant tilt 0
        self._schedule = FaultSchedule(config.faults.ft)
        self.truth: list[tuple[float, GroundTruth]] = []
        self.robot_runs: list[list[str]] = []  # the pendant of every RSI run that ended
        clock = time.monotonic if config.realtime else self.now_s
        self.sensor = FakeFtSensor(self.wrench, config.ft, clock=clock)
        self._link: SocketcandHub | SlcanAdapter | VirtualBusSensor | None = None
        self._camera: FakeCamera | None = None
        self._server: MjpegServer | None = None
        self._robot: FakeRobot | None = None
        self._threads: list[threading.Thread] = []
        self._record(0.0, begun.truth)

    @property
    def plant(self) -> Plant:
        """The plant of a lockstep cell (``realtime=False``), to look at between cycles.

        :raises RuntimeError: for a real-time cell, whose plant runs in its own process.
        """
        if self._lockstep is None:
            raise RuntimeError("a real-time cell's plant runs in its own process")
        return self._lockstep.plant

    @property
    def physics_pid(self) -> int | None:
        """The process id of a real-time cell's physics (None for a lockstep cell)."""
        return None if self._process is None else self._process.pid

    @property
    def late_s(self) -> float:
        """Realtime: how far the physics fell behind the wall clock so far, at most."""
        return self._physics.late_s

    def now_s(self) -> float:
        """Scenario time: simulated seconds since the cell started."""
        return self._physics.now_s()

    @property
    def endpoints(self) -> dict[str, str]:
        """Where each fake device can be reached."""
        found = {"rsi": f"robot sends to {self.config.rsi_address[0]}:{self.config.rsi_address[1]}"}
        link = self._link
        if isinstance(link, SocketcandHub):
            found["can"] = f"socketcand:{link.host}:{link.port} bus {link.bus}"
        elif isinstance(link, SlcanAdapter):
            found["can"] = f"slcan {link.channel}"
        elif isinstance(link, VirtualBusSensor):
            found["can"] = f"virtual:{link.channel}"
        if self._server is not None:
            found["camera"] = self._server.url
        return found

    def start(self) -> Cell:
        """Start serving every device and running the physics."""
        with threads_at_fifo(self.config.fifo_priority):  # each thread they start inherits it
            self._link = self._open_link()
            if self.config.camera_port is not None:
                camera_clock = None if self.config.realtime else _ScenarioClock(self)
                renderer = Renderer(cell_camera())
                self._camera = FakeCamera(self._scene, renderer, clock=camera_clock).start()
                self._server = MjpegServer(self._camera, port=self.config.camera_port).start()
            if self._process is not None:
                self._spawn(partial(self._follow_physics, self._process), FOLLOWER)
            self._spawn(self._run_robot, "fake cell: RSI runs")
        return self

    def close(self) -> None:
        """Stop everything; safe to call twice."""
        self._stop.set()
        robot = self._robot
        if robot is not None:
            robot.close()
        for thread in self._threads:
            thread.join()
        self._threads.clear()
        for closable in (self._server, self._camera, self._link):
            if closable is not None:
                closable.close()
        self._server = self._camera = self._link = None
        self._physics.close()

    def wait(self, seconds: float) -> None:
        """Let ``seconds`` of scenario time pass (or return when the cell is closed)."""
        end = self.now_s() + seconds
        while self.now_s() < end and not self._stop.is_set():
            time.sleep(WAIT_POLL_S)

    def __enter__(self) -> Cell:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()

    # -- physics ----------------------------------------------------------------------------

    def _follow_physics(self, physics: PlantProcess) -> None:
        """Realtime: record the child's changes of contacts, apply the faults due and say when
        the physics falls behind the wall clock."""
        warned_s = -math.inf
        while not self._stop.is_set():
            fault_in_s = self._schedule.next_s() - self.now_s()
            change = physics.next_event(min(FOLLOW_POLL_S, max(0.0, fault_in_s)))
            if change is not None:
                self._record(change.t_s, change.truth, change.monotonic_s)
            self._apply_due_faults()
            pace = physics.pace()
            if pace.behind_s > BEHIND_WARNING_S and time.monotonic() > warned_s + WARN_EVERY_S:
                warned_s = time.monotonic()
                logger.warning(
                    "physics %.3f s behind the wall clock (a step takes %.2f ms): the cell "
                    "runs slower than real time, so the sensor sees a slowed world",
                    pace.behind_s,
                    1000.0 * pace.step_cost_s,
                )

    def _advance_to(self, physics: _LockstepPlant, time_s: float) -> None:
        """Lockstep: step the plant up to ``time_s``, applying the faults due at each step."""
        for change in physics.steps_to(time_s):
            if change is not None:
                self._record(change.t_s, change.truth)
            self._apply_due_faults()
            if self._stop.is_set():
                return

    def _record(self, t_s: float, truth: GroundTruth, monotonic_s: float | None = None) -> None:
        self.truth.append((t_s, truth))
        when = {"t": t_s} if monotonic_s is None else {"t": t_s, "monotonic_s": monotonic_s}
        line = json.dumps({**when, **truth.to_dict()})
        logger.info("truth %s", line)
        if self.truth_out is not None:
            self.truth_out.write(line + "\n")
            self.truth_out.flush()

    def _apply_due_faults(self) -> None:
        for fault, active in self._schedule.due(self.now_s()):
            self._apply(fault, active)

    def _apply(self, fault: FtFault, active: bool) -> None:
        logger.warning("F/T fault %s %s at %.3f s", fault, "on" if active else "off", self.now_s())
        if fault.kind is not FtFaultKind.HANGUP:
            fault.apply(self.sensor, active)
        elif isinstance(self._link, SocketcandHub):
            self._link.disconnect_clients()
        elif isinstance(self._link, SlcanAdapter):
            self._link.disconnect()

    def wrench(self) -> tuple[float, ...]:
        """Fx, Fy, Fz (N), Tx, Ty, Tz (N·m) on the wrist sensor now: noise-free, frame S."""
        return self._physics.wrench()

    def write_reference(self, path: Path) -> None:
        """Write the cell camera's view of the cell without the DLO (a PNG) to ``path``."""
        import cv2

        rendering = Renderer(cell_camera()).render(self._scene())
        if not cv2.imwrite(str(path), rendering.reference_bgr):
            raise OSError(f"cannot write {path}")

    def _scene(self) -> SceneSnapshot:
        return self._physics.scene()

    # -- devices ----------------------------------------------------------------------------

    def _open_link(self) -> SocketcandHub | SlcanAdapter | VirtualBusSensor:
        link = self.config.can
        if link.kind == "socketcand":
            return SocketcandHub(self.sensor, host=link.host, port=link.port).start_in_thread()
        if link.kind == "slcan-pty":
            return SlcanAdapter(self.sensor, link="pty").start_in_thread()
        if link.kind == "slcan-tcp":
            return SlcanAdapter(self.sensor, link="tcp", port=link.port).start_in_thread()
        return VirtualBusSensor(self.sensor, link.channel)

    def _run_robot(self) -> None:
        """RSI runs one after another, each from where the last one left the flange.

        The robot's send faults apply to the first run that was answered: runs that timed out
        before the peer came up (it may take seconds to start) do not use them up.
        """
        answered = False
        while not self._stop.is_set():
            robot = self._new_robot(with_faults=not answered)
            self._robot = robot
            try:
                robot.start()
                while not robot.wait(0.1) and not self._stop.is_set():
                    pass
            finally:
                robot.close()
            answered = answered or robot.status().stats.answers > 0
            self.robot_runs.append(robot.pendant)
            logger.warning("RSI run ended: %s", " | ".join(robot.pendant[-3:]))
            self._stop.wait(RESTART_S)

    def _new_robot(self, with_faults: bool) -> FakeRobot:
        base = self.config.robot
        x, y, z = (1000.0 * self._target).tolist()
        a = self._start_a_deg + math.degrees(self._yaw_rad)
        b = self._start_b_deg + math.degrees(self._tilt_rad)
        config = replace(
            base,
            address=self.config.rsi_address,
            start_pose=(x, y, z, a, b, base.start_pose[5]),
            time_mode=TimeMode.PACED if self.config.realtime else TimeMode.LOCKSTEP,
            faults=self.config.faults.robot if with_faults else (),
        )
        if self._yaw_joint and base.correction_lower[3] == base.correction_upper[3] == 0.0:
            config = _open(config, 3, YAW_CORRECTION_DEG)
        if self._tilt_joint and base.correction_lower[4] == base.correction_upper[4] == 0.0:
            config = _open(config, 4, TILT_CORRECTION_DEG)
        clock = None if self.config.realtime else SimulatedClock(self.now_s())
        return FakeRobot(config, on_tcp=self._on_tcp, clock=clock)

    def _on_tcp(self, time_s: float, tcp_pose_base: NDArray[np.float64]) -> None:
        pose = np.asarray(tcp_pose_base, dtype=float)
        if not np.all(np.isfinite(pose)):
            return
        self._target = pose[:3] / 1000.0
        self._yaw_rad = math.radians(pose[3] - self._start_a_deg)
        self._tilt_rad = math.radians(pose[4] - self._start_b_deg)
        if self._process is not None:  # time_s is the cycle's start on the monotonic clock
            self._process.new_cycle(self._target, self._yaw_rad, self._tilt_rad, time_s)
        elif self._lockstep is not None:  # the physics waits for the robot: now is its time
            self._lockstep.new_cycle(self._target, self._yaw_rad, self._tilt_rad)
            self._advance_to(self._lockstep, time_s)

    def _spawn(self, target: Callable[[], None], name: str) -> None:
        thread = threading.Thread(target=self._guarded, args=(target,), name=name, daemon=True)
        self._threads.append(thread)
        thread.start()

    def _guarded(self, target: Callable[[], None]) -> None:
        try:
            target()
        except Exception:
            logger.exception(
                "fake cell: %s failed; the cell stops", threading.current_thread().name
            )
            self._stop.set()


def _open(config: RobotConfig, axis: int, range_deg: float) -> RobotConfig:
    """The robot config with RSI's correction of ``axis`` (3: A, 4: B) open to +-``range_deg``,
    for a plant that turns or tilts."""
    lower, upper, monitor = (
        list(config.correction_lower),
        list(config.correction_upper),
        list(config.monitor_max),
    )
    lower[axis], upper[axis] = -range_deg, range_deg
    monitor[axis] = max(monitor[axis], range_deg + 5.0)
    return replace(
        config,
        correction_lower=_pose6(lower),
        correction_upper=_pose6(upper),
        monitor_max=_pose6(monitor),
    )


def _pose6(values: list[float]) -> Pose6:
    x, y, z, a, b, c = values
    return (x, y, z, a, b, c)


class _LockstepPlant:
    """A lockstep cell's plant, stepped by the robot's thread: :class:`PlantProcess`'s
    interface in process, read by the sensor's and the camera's threads under a lock."""

    def __init__(self, scenario: Scenario, cycle_s: float) -> None:
        self.plant = start(scenario)
        self._drives = Drives(self.plant, cycle_s)
        self._lock = threading.Lock()
        self._wrench: tuple[float, ...] | None = None  # of the current step, once read
        self._contacts = self.plant.ground_truth().contacts
        self.late_s = 0.0  # never behind: it has no wall clock

    def start(self) -> PlantStart:
        """The start values (the plant is at rest already)."""
        return PlantStart.of(self.plant)

    def now_s(self) -> float:
        return self._drives.now_s()

    def wrench(self) -> tuple[float, ...]:
        """The current step's wrench, computed at its first reading (a poll is 2-5 steps)."""
        with self._lock:
            if self._wrench is None:
                self._wrench = tuple(float(v) for v in self.plant.wrench_sensor())
            return self._wrench

    def scene(self) -> SceneSnapshot:
        with self._lock:
            return self.plant.scene()

    def new_cycle(self, target_w_m: NDArray[np.float64], yaw_rad: float, tilt_rad: float) -> None:
        with self._lock:
            self._drives.new_cycle(target_w_m, yaw_rad, tilt_rad)

    def steps_to(self, time_s: float) -> Iterator[TruthChange | None]:
        """Step up to ``time_s``; after each step the change of contacts it made, if any."""
        while self.now_s() < time_s:
            with self._lock:
                self._drives.step()
                self._wrench = None
                truth = self.plant.ground_truth()
            if truth.contacts == self._contacts:
                yield None
            else:
                self._contacts = truth.contacts
                yield TruthChange(round(self.now_s(), 6), truth)

    def close(self) -> None:
        """Nothing to stop: the robot's thread steps it."""


class _ScenarioClock:
    """The fake camera's clock on scenario time (for ``--fast``)."""

    def __init__(self, cell: Cell) -> None:
        self._cell = cell

    def now_s(self) -> float:
        return self._cell.now_s()

    def wait_until(self, deadline_s: float, stop: threading.Event) -> bool:
        while self._cell.now_s() < deadline_s:
            if stop.wait(WAIT_POLL_S):
                return False
        return True


def main(argv: Sequence[str] | None = None) -> int:
    """Run the cell until interrupted (or for ``--seconds``); the exit status."""
    parser = _parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    found = scenarios()
    if args.scenario not in found:
        parser.error(f"no scenario {args.scenario!r}; `python -m fakes.scenarios list` names them")
    try:
        config = CellConfig(
            scenario=replace(found[args.scenario], yaw_joint=True)
            if args.yaw
            else found[args.scenario],
            rsi_address=_address(args.rsi),
            can=CanLink.parse(args.can),
            camera_port=None if args.camera_port < 0 else args.camera_port,
            realtime=not args.fast,
            fifo_priority=args.priority,
            physics_priority=args.physics_priority,
            faults=parse_cell_faults(args.faults),
        )
    except ValueError as error:
        parser.error(str(error))
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    if args.priority is not None:  # this thread takes the GIL the devices' threads need
        enter_fifo(args.priority)  # refused, the cell warns
    truth_out = args.truth.open("w") if args.truth else contextlib.nullcontext(None)
    with truth_out as truth_file, Cell(config, truth_file) as cell:
        if args.reference is not None:
            cell.write_reference(args.reference)
        for device, where in cell.endpoints.items():
            sys.stdout.write(f"{device}: {where}\n")
        sys.stdout.flush()
        while not stop.is_set() and (args.seconds is None or cell.now_s() < args.seconds):
            stop.wait(0.05)
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m fakes.cell", description=__doc__.split("\n")[0]
    )
    parser.add_argument(
        "--scenario", required=True, help="a name from `python -m fakes.scenarios list`"
    )
    parser.add_argument("--rsi", default="127.0.0.1:49152", help="HOST:PORT the robot sends to")
    parser.add_argument(
        "--can", default="socketcand:127.0.0.1:29536", help="where the F/T bus is served"
    )
    parser.add_argument("--camera-port", type=int, default=8081, help="MJPEG port; -1: no camera")
    pace = parser.add_mutually_exclusive_group()
    pace.add_argument("--realtime", action="store_true", help="paced to the wall clock (default)")
    pace.add_argument("--fast", action="store_true", help="simulated time, robot in lockstep")
    parser.add_argument(
        "--priority",
        type=int,
        metavar="PRIO",
        help="SCHED_FIFO for every thread of the cell; below the controller's (dlod run "
        "--realtime: 50), see fakes/priority.py",
    )
    parser.add_argument(
        "--physics-priority",
        type=int,
        metavar="PRIO",
        help="SCHED_FIFO for the physics process; above everything else, see fakes/priority.py",
    )
    parser.add_argument("--faults", default="", help="fault spec, see fakes/faults.py")
    parser.add_argument("--truth", type=Path, help="also write the ground truth here (JSON lines)")
    parser.add_argument(
        "--reference",
        type=Path,
        metavar="PNG",
        help="write the camera's view of the empty cell here (a vision reference image)",
    )
    parser.add_argument("--seconds", type=float, help="stop after this much scenario time")
    parser.add_argument(
        "--yaw", action="store_true", help="give the plant a yaw joint: RSI's A turns the tool"
    )
    return parser


def _address(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit():
        raise ValueError(f"address {text!r} is not HOST:PORT")
    return host, int(port)


if __name__ == "__main__":
    sys.exit(main())
