"""The cell in simulated time, in process: what ``dlod run --sim`` and the skill tests drive.

::

    cell = SimCell(scenarios()["arch-onto-ceiling"])
    loop = cell.control_loop(ControlConfig())  # the loop sees the cell like the drivers

:meth:`SimCell.advance_to` runs the plant to a time in its 1 ms steps and, on their own
schedules, what the real devices would deliver: a robot cycle every ``robot_cycle_s`` (the
sampler, as the RSI endpoint would call it, gives the flange's next target, its A the tool's
turn when the plant has a yaw joint and its B the tool's tilt when it has a tilt joint; without
the joint the angle is not followed, as a robot whose correction range for it is 0), an F/T
sample every
``ft_period_s`` (the fake board's gauges with its noise, drift and quantisation, converted back
with its calibration and tared as the driver tares at start: the driver's ``tared`` wrench),
and, when a vision pipeline is given, a camera frame every ``camera_period_s`` rendered from the
plant and turned into features. Ground truth is kept at every change.

This bypasses the protocols (UDP, CAN, HTTP) to run faster than real time; ``python -m
fakes.cell`` serves the same plant over the real ones.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dlod.control.clock import SimulatedClock
from dlod.control.loop import ControlLoop
from dlod.control.safety import ControlConfig, SafetyMonitor
from dlod.control.sampler import MotionSampler
from dlod.drivers.kuka_rsi.codec import RobState
from dlod.features.stream import FeatureStream
from fakes.ft_sensor.device import FakeFtSensor, FtSensorConfig
from fakes.plant.drives import Drives
from fakes.plant.plant import Plant
from fakes.plant.truth import GroundTruth
from fakes.scenarios.scenario import Scenario, start

PAPER_RESOLUTION = FtSensorConfig(torque_scale=0.01)  # as fakes.cell's board
TARE_SAMPLES = 100


@dataclass(frozen=True)
class TruthChange:
    """The contacts from ``t_s`` on (scenario time)."""

    t_s: float
    truth: GroundTruth


class SimCell:
    """A scenario's cell in simulated time (see the module docstring).

    :param scenario: the cell: material, obstacles, the DLO at rest (its moves are not played).
    :param camera: render the fake camera's frames (``fakes.scenarios.frames.cell_camera``) at
        ``camera_period_s`` and push their vision features (``dlod.features.vision``, difference
        mode, the reference the empty cell at the first frame) to the stream.
    :param fine_interpolation: the servos go to each robot cycle's target along a straight line
        over the cycle (:class:`~fakes.plant.motion.FineInterpolation`), as a real robot's
        drives do; False: as a step each cycle, whose ripple in |M| (83 Hz, aliased to 17 Hz
        at the 10 ms control tick) hides a sliding wire's transitions (``docs/skills.md``).
        The tool's turn and tilt are interpolated the same way.
    """

    def __init__(
        self,
        scenario: Scenario,
        *,
        robot_cycle_s: float = 0.012,
        ft_period_s: float = 0.002,
        camera_period_s: float = 0.04,
        ft: FtSensorConfig = PAPER_RESOLUTION,
        camera: bool = False,
        fine_interpolation: bool = True,
    ) -> None:
        self.scenario = scenario
        self.plant = start(scenario)
        self._zero_s = self.plant.time_s
        self._step_s = float(self.plant.model.opt.timestep)
        self.sampler = MotionSampler(robot_cycle_s)
        self._start_w_m = self.plant.flange_target_w_m()
        self._target_w_m = self._start_w_m.copy()
        self._drives = Drives(self.plant, robot_cycle_s, fine=fine_interpolation)
        self._yaw_rad = 0.0
        self._turns = self.plant.config.yaw_joint  # the RSI's A turns the tool
        self._tilt_rad = 0.0
        self._tilts = self.plant.config.tilt_joint  # the RSI's B tilts it
        self._wrench_s = self.plant.wrench_sensor()
        self.sensor = FakeFtSensor(lambda: self._wrench_s.tolist(), ft, clock=self.now_s)
        self._bias = self._initial_bias()
        self._periods = {"robot": robot_cycle_s, "ft": ft_period_s, "camera": camera_period_s}
        self._camera = _Camera() if camera else None
        self._due = {name: self.now_s() for name in self._periods}
        self._last = dict.fromkeys(self._periods, -math.inf)
        self._stream: FeatureStream | None = None
        self._newest_tared: Sequence[float] | None = None
        self._newest_raw: Sequence[float] | None = None
        self._ipoc = 0
        self.silent: set[str] = set()  # devices that deliver nothing any more (a fault)
        self.truth: list[TruthChange] = [TruthChange(0.0, self.plant.ground_truth())]
        self._devices_due()  # every device has delivered once at t = 0, as after opening

    def silence(self, device: str) -> None:
        """A fault: ``device`` (``"robot"``, ``"ft"``, ``"camera"``) delivers nothing from now
        on; a silent robot takes no more corrections, as a real one after its RSI timeout."""
        if device not in self._periods:
            raise ValueError(f"no device {device!r}: robot, ft or camera")
        self.silent.add(device)

    def connect(self, stream: FeatureStream) -> None:
        """Feed F/T samples (and vision features) to ``stream`` from now on."""
        self._stream = stream

    def control_loop(self, control: ControlConfig) -> ControlLoop:
        """The control loop on this cell in simulated time (``control.period_s``), with a new
        feature stream connected and ``control``'s limits."""
        stream = FeatureStream()
        self.connect(stream)
        clock = SimulatedClock(control.period_s, start_s=self.now_s(), on_advance=self.advance_to)
        return ControlLoop(clock, self, stream, SafetyMonitor(control))

    def now_s(self) -> float:
        """Scenario time: simulated seconds since the cell started."""
        return self.plant.time_s - self._zero_s

    def advance_to(self, t_s: float) -> None:
        """Run the plant and the devices' schedules up to ``t_s``."""
        while self.now_s() + 0.5 * self._step_s < t_s:
            self._devices_due()
            self._drives.step()
            self._wrench_s = self.plant.wrench_sensor()
            self._note_truth()

    # -- CellIO -------------------------------------------------------------------------------

    def wrench(self) -> Sequence[float] | None:
        """The newest tared F/T sample (N, N·m)."""
        return self._newest_tared

    def wrenches(self) -> tuple[Sequence[float], Sequence[float]] | None:
        """The newest F/T sample, raw (the board's gauges converted) and tared (N, N·m)."""
        if self._newest_raw is None or self._newest_tared is None:
            return None
        return self._newest_raw, self._newest_tared

    def ages_s(self, now_s: float) -> Mapping[str, float]:
        """Age of each device's newest value (the camera only with a vision pipeline)."""
        devices = ("robot", "ft", "camera") if self._camera is not None else ("robot", "ft")
        return {name: now_s - self._last[name] for name in devices}

    def frame(self) -> tuple[float, Any] | None:
        """The newest camera frame and its stamp (None without a camera or before the first)."""
        return None if self._camera is None else self._camera.newest

    # -- the truth ----------------------------------------------------------------------------

    def truth_at(self, t_s: float) -> GroundTruth:
        """The contacts at scenario time ``t_s``."""
        found = self.truth[0].truth
        for change in self.truth:
            if change.t_s > t_s:
                break
            found = change.truth
        return found

    @property
    def tcp_offset_mm(self) -> tuple[float, float, float]:
        """Where the flange is told to be, from its start (mm, world = base frame)."""
        x, y, z = (1000.0 * (self._target_w_m - self._start_w_m)).tolist()
        return (x, y, z)

    # -- the devices --------------------------------------------------------------------------

    def _devices_due(self) -> None:
        now = self.now_s()
        if self._is_due("robot", now):
            self._robot_cycle(now)
        if self._is_due("ft", now):
            self._ft_sample(now)
        if self._camera is not None and self._is_due("camera", now):
            self._frame(now)

    def _is_due(self, device: str, now: float) -> bool:
        if now < self._due[device] - 1e-9:
            return False
        if device in self.silent:  # the robot stops too when its link is gone (RSI timeout)
            self._due[device] += self._periods[device]
            return False
        return True

    def _robot_cycle(self, now: float) -> None:
        self._ipoc += 1
        step = self.sampler(RobState(str(self._ipoc)))
        if all(math.isfinite(v) for v in step):
            self._target_w_m = self._target_w_m + np.asarray(step[:3]) / 1000.0
            if self._turns:
                self._yaw_rad += math.radians(step[3])
            if self._tilts:
                self._tilt_rad += math.radians(step[4])
        self._drives.new_cycle(self._target_w_m, self._yaw_rad, self._tilt_rad)
        self._done("robot", now)

    def _ft_sample(self, now: float) -> None:
        raw = self.sensor.calibration.wrench(self.sensor.gauges().astype(np.float64))
        tared = (raw - self._bias).tolist()
        self._newest_raw, self._newest_tared = raw.tolist(), tared
        if self._stream is not None:
            self._stream.push_wrench(now, tared, usable=True)
        self._done("ft", now)

    def _frame(self, now: float) -> None:
        if self._camera is None:
            return
        features = self._camera.features(self.plant, now)
        if self._stream is not None:
            self._stream.push_vision_features(now, features)
        self._done("camera", now)

    def _done(self, device: str, now: float) -> None:
        self._last[device] = now
        self._due[device] += self._periods[device]

    def _initial_bias(self) -> NDArray[np.float64]:
        """The driver's tare at start: the mean of TARE_SAMPLES readings at rest."""
        readings = [
            self.sensor.calibration.wrench(self.sensor.gauges().astype(np.float64))
            for _ in range(TARE_SAMPLES)
        ]
        bias: NDArray[np.float64] = np.mean(readings, axis=0)
        return bias

    def _note_truth(self) -> None:
        truth = self.plant.ground_truth()
        if truth.contacts != self.truth[-1].truth.contacts:
            self.truth.append(TruthChange(round(self.now_s(), 6), truth))


class _Camera:
    """The fake camera's frames turned into vision features, in process (simulated time)."""

    def __init__(self) -> None:
        from dlod.features.vision import VisionPipeline
        from fakes.camera import Renderer
        from fakes.scenarios.frames import cell_camera

        self._renderer = Renderer(cell_camera())
        self._pipeline: VisionPipeline | None = None
        self._pipeline_type = VisionPipeline
        self.frames = 0
        self.newest: tuple[float, Any] | None = None  # (stamp, BGR image) of the last frame

    def features(self, plant: Plant, now_s: float) -> Any:  # noqa: ANN401 - VisionFeatures
        rendering = self._renderer.render(plant.scene())
        self.newest = (now_s, rendering.image_bgr)
        if self._pipeline is None:  # the stationary camera's reference: the cell without the DLO
            self._pipeline = self._pipeline_type(reference=rendering.reference_bgr)
        self.frames += 1
        return self._pipeline.process(rendering.image_bgr)
