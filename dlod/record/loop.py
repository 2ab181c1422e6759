"""What the control loop records each tick: a listener of :class:`~dlod.control.loop.ControlLoop`.

::

    ticks = TickRecorder(recorder, features=("ft.M_abs", "ft.F_abs"), truth=cell.truth_state)
    loop.add_listener(ticks)
    runner = TaskRunner(loop, ..., on_step=ticks.step_ended)

Per tick: every new sample of the watched features, the internals of their detectors, the
events, the robot's actual pose (RSI ``RIst``, where the robot sends it), its commanded offset
and the correction of the tick, the newest wrench (raw and tared),
a new camera frame when the cell offers frames (the simulated camera's images, JPEG-encoded
in the recorder's child; the vision worker's JPEG as it sent it), and (simulated) the ground
truth when it changes. A step's end, a recognised state and a fault go to ``/state`` and
``/log``. Everything is put on the recorder's queue; nothing here waits.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from dlod.control.loop import TickContext
from dlod.control.trajectory import ZERO, Offset
from dlod.record.messages import (
    detector_message,
    event_message,
    feature_message,
    log_message,
    pose_message,
    state_message,
    truth_message,
    wrench_message,
)
from dlod.record.schema import (
    EVENTS,
    LOG,
    POSE,
    STATE,
    TRUTH,
    WRENCH,
    LogLevel,
    detect_topic,
    feature_topic,
)
from dlod.record.writer import Recorder

TruthNow = Callable[[float], tuple[str, Sequence[str]]]
"""``truth(t_s) -> (state, contacts)`` of the simulation."""
WrenchNow = Callable[[], tuple[Sequence[float], Sequence[float]] | None]
"""``wrench() -> (raw, tared)`` of the newest F/T sample (N, N·m, sensor frame), or None."""
PoseNow = Callable[[], Sequence[float] | None]
"""``actual() -> X Y Z (mm) A B C (deg)`` of the robot's newest actual TCP pose, or None."""
FrameNow = Callable[[], tuple[float, NDArray[np.uint8] | bytes] | None]
"""``frame() -> (capture stamp, BGR image or JPEG)`` of the newest camera frame, or None."""


class TickRecorder:
    """Records each tick of the loop (see the module docstring)."""

    def __init__(
        self,
        recorder: Recorder,
        *,
        features: Sequence[str],
        wrench: WrenchNow | None = None,
        actual: PoseNow | None = None,
        truth: TruthNow | None = None,
        frame: FrameNow | None = None,
    ) -> None:
        self.recorder = recorder
        self.features = tuple(features)
        self._wrench = wrench
        self._actual = actual
        self._truth = truth
        self._frame = frame
        self._frame_t = -math.inf
        self._last_t: dict[str, float] = dict.fromkeys(self.features, -math.inf)
        self._last_truth: tuple[str, tuple[str, ...]] | None = None
        self._previous_offset: Offset = ZERO

    def __call__(self, context: TickContext) -> None:
        now = context.now_s
        for name in self.features:
            self._features(context, name)
        for found in context.events:
            self.recorder.record(EVENTS, found.t_s, event_message(found))
        offset = context.sampler.offset
        step = tuple(b - a for a, b in zip(self._previous_offset, offset, strict=True))
        self._previous_offset = offset
        actual = self._actual() if self._actual is not None else None
        self.recorder.record(POSE, now, pose_message(actual, offset, step))
        wrenches = self._wrench() if self._wrench is not None else None
        if wrenches is not None:
            raw, tared = wrenches
            self.recorder.record(WRENCH, now, wrench_message(raw, tared))
        newest = self._frame() if self._frame is not None else None
        if newest is not None and newest[0] > self._frame_t:
            self._frame_t = newest[0]
            stamp_s, image = newest
            if isinstance(image, bytes):  # JPEG already (the vision worker's)
                self.recorder.record_frame(stamp_s, image)
            else:
                self.recorder.record_image(stamp_s, image)  # JPEG-encoded in the child
        if self._truth is not None:
            state, contacts = self._truth(now)
            key = (state, tuple(sorted(contacts)))
            if key != self._last_truth:
                self._last_truth = key
                self.recorder.record(TRUTH, now, truth_message(state, contacts))

    def state(self, t_s: float, state: str | None, previous: str | None, **fields: str) -> None:
        """A recognised state, a step's end or a fault (``motion``, ``task_step``, ``detail``)."""
        self.recorder.record(STATE, t_s, state_message(state, previous, **fields))

    def log(self, t_s: float, level: LogLevel, text: str) -> None:
        """A line for ``/log``."""
        self.recorder.record(LOG, t_s, log_message(level, text))

    def _features(self, context: TickContext, name: str) -> None:
        series = context.stream.series(name, since_s=self._last_t[name])
        stamps = series.t_s
        for k in range(len(stamps)):
            t = float(stamps[k])
            if t <= self._last_t[name]:
                continue
            sample = _Sample(t, float(series.value[k]), bool(series.valid[k]))
            self.recorder.record(feature_topic(name), t, feature_message(name, sample))
        if len(stamps):
            self._last_t[name] = max(self._last_t[name], float(stamps[-1]))
        detectors = context.stream.detectors(name)
        if detectors:
            newest = context.stream.latest(name)
            message = detector_message(name, newest.t_s if newest else None, detectors)
            self.recorder.record(detect_topic(name), context.now_s, message)


class _Sample:
    """A feature sample as :func:`feature_message` reads it."""

    def __init__(self, t_s: float, value: float, valid: bool) -> None:
        self.t_s, self.value, self.valid, self.reason = t_s, value, valid, ""
