"""The controller's RSI state machine, pure: one call per datagram received, one per cycle.

Per cycle: :meth:`RsiController.rob` gives the datagram to send, :meth:`RsiController.judge`
takes each datagram that arrives before the next cycle, :meth:`RsiController.finish_cycle`
applies the answer (or the late rule), supervises, and moves the drives one cycle on. The I/O
and the clock live in :mod:`fakes.robot.udp`.

Judging: the first datagram of a cycle that is not an answer to an earlier cycle decides it.
It is in time if it is a well-formed ``<Sen>`` of the configured Type that echoes the current
IPOC text byte for byte; anything else, or nothing, makes the cycle late.

Corrections: the POSCORR limiter clips the correction relative to the start pose; the monitor
watches what the PC asked for in total (absolute mode: the value sent; relative mode: the sum
of the increments), so a PC that keeps pushing past a clipped limit is stopped. A commanded
step longer than ``servo.max_speed * cycle`` faults the drives. The fake has no kinematics:
component i of the Cartesian correction stands for axis A(i+1) in drive messages.
"""

from __future__ import annotations

import enum
import logging
from collections import Counter, deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fakes.robot.config import COMPONENTS, CorrectionMode, RobotConfig, TimeoutCounting
from fakes.robot.servo import ServoLag
from fakes.robot.wire import (
    MalformedAnswerError,
    RobFrame,
    SenAnswer,
    build_empty_rob,
    build_rob,
    parse_sen,
)

logger = logging.getLogger("fakes.robot")

PENDANT_LINES = 200
"""Pendant messages kept; older ones scroll away, as on the pendant."""

EARLIER_IPOCS = 1000
"""IPOCs remembered to recognise answers to earlier cycles (stale, not wrong)."""

STEP_TOLERANCE = 1e-9
"""Rounding slack on the step limit, in mm or deg."""

ATTENTION = "!!! Attention - Sensor correction goes active !!!"
RSI_TIMEOUT = "KSS29002 Signal flow (running): Object ETHERNET1 returns error RSITimeout"
MONITOR_ERROR = "KSS29002 Signal flow (running): Object POSCORRMON1 returns error {}"
COMMAND_VELOCITY = "Command velocity {}"
CORRECTION_STOP = "Stop by $CORRECTION function (reset or block selection required)"


class RsiState(enum.Enum):
    """Where the RSI run is."""

    IDLE = "idle"  # RSI not on yet
    RUNNING = "running"  # RSI_MOVECORR: a datagram every cycle, corrections applied
    STOPPED = "stopped"  # ended without a fault: the Stop element, or RSI_OFF from outside
    FAULTED = "faulted"  # ended by supervision, the limits or the drives; see ``fault``


class StopCause(enum.Enum):
    """Why a run ended."""

    STOP_ELEMENT = "Stop element"
    OPERATOR = "RSI_OFF"  # stopped from outside (``FakeRobot.stop``, close)
    TIMEOUT = "RSITimeout"
    MONITOR = "monitor limit"
    COMMAND_VELOCITY = "command velocity"
    EXTERNAL = "external fault"  # injected from outside, e.g. an emergency stop
    ERROR = "internal error"  # the fake itself failed (e.g. the TCP callback raised)


class LateReason(enum.Enum):
    """Why a cycle's answer did not count."""

    MISSING = "missing"  # nothing before the next cycle (or only answers to earlier ones)
    WRONG_IPOC = "wrong IPOC"
    WRONG_TYPE = "wrong Sen Type"
    MALFORMED = "malformed"


class Verdict(enum.Enum):
    """What one received datagram was to the current cycle."""

    ACCEPTED = "accepted"  # this cycle's answer, in time
    REJECTED = "rejected"  # decided this cycle: late (wrong IPOC or Type, malformed)
    STALE = "stale"  # an answer to an earlier cycle: ignored
    EXTRA = "extra"  # arrived after this cycle was decided: ignored


@dataclass(frozen=True)
class RunEnd:
    """How a run ended, with the pendant message."""

    cause: StopCause
    message: str
    cycle: int  # the last cycle that ran
    ipoc_text: str  # its IPOC


class RsiController:
    """One RSI run of the fake controller, from RSI_ON to its end."""

    def __init__(self, config: RobotConfig) -> None:
        self.config = config
        self.state = RsiState.IDLE
        self.ended: RunEnd | None = None
        self.cycle = 0
        self._ran = -1  # the last cycle whose datagram was built
        self.pendant: deque[str] = deque(maxlen=PENDANT_LINES)
        self.late_by_reason: Counter[LateReason] = Counter()
        self.answers = self.stale = self.extra = 0
        self.pendant_text: str | None = None  # the last EStr
        start = np.array(config.start_pose, dtype=np.float64)
        self._start = start
        self._servo = ServoLag(config.servo, start, config.cycle_s)
        dead_time = config.servo.dead_time_cycles
        self._targets = deque([start] * dead_time, maxlen=dead_time + 1)  # the drives' dead time
        self._output = np.zeros(len(COMPONENTS))  # the clipped correction, from the start pose
        self._requested = np.zeros(len(COMPONENTS))  # what the PC asked for in total
        self._last_values = np.zeros(len(COMPONENTS))  # HOLDON=1 repeats these
        self._lower = np.array(config.correction_lower)
        self._upper = np.array(config.correction_upper)
        self._monitor = np.array(config.monitor_max)
        servo = config.servo
        speeds = [servo.max_speed_mm_s] * 3 + [servo.max_speed_deg_s] * 3
        self._max_step = np.array(speeds) * config.cycle_s + STEP_TOLERANCE
        self._consecutive = 0
        self._window: deque[bool] = deque(maxlen=config.late_window_cycles)
        self._earlier: deque[str] = deque(maxlen=EARLIER_IPOCS)
        self._earlier_set: set[str] = set()
        self._decision: SenAnswer | LateReason | None = None

    @property
    def ipoc_text(self) -> str:
        """The current cycle's IPOC, as sent."""
        return self._ipoc(self.cycle)

    @property
    def late(self) -> int:
        """Late cycles since RSI started."""
        return sum(self.late_by_reason.values())

    @property
    def delay(self) -> int:
        """The late counter compared with Timeout and reported in ``Delay D``."""
        if self.config.timeout_counting is TimeoutCounting.CONSECUTIVE:
            return self._consecutive
        return self.late

    @property
    def fault(self) -> RunEnd | None:
        """How the run ended if it ended in a fault, else None."""
        return self.ended if self.state is RsiState.FAULTED else None

    @property
    def running(self) -> bool:
        """Whether RSI is on."""
        return self.state is RsiState.RUNNING

    @property
    def prelude(self) -> bool:
        """Whether this is the RSI 2 empty first frame (unsupervised)."""
        return self.config.empty_first_frame and self.cycle == 0

    @property
    def actual_pose(self) -> NDArray[np.float64]:
        """RIst: the actual TCP pose in the base frame (mm, deg)."""
        return self._servo.position.copy()

    @property
    def commanded_pose(self) -> NDArray[np.float64]:
        """RSol: the start pose plus the clipped correction (mm, deg)."""
        return self._start + self._output

    def activate(self) -> None:
        """RSI_ON: corrections go live."""
        if self.state is RsiState.IDLE:
            self.state = RsiState.RUNNING
            self._say(ATTENTION, logging.INFO)

    def rob(self) -> bytes:
        """The datagram of the current cycle."""
        config = self.config
        self._ran = self.cycle
        if self.prelude:
            return build_empty_rob(self.ipoc_text, config.rob_style)
        axes = config.axes_deg
        frame = RobFrame(
            self.ipoc_text, self.actual_pose, self.commanded_pose, axes, axes, self.delay
        )
        return build_rob(frame, config.rob_style, config.precision)

    def judge(self, data: bytes) -> Verdict:
        """Take one datagram received in the current cycle."""
        config = self.config
        try:
            answer = parse_sen(
                data, config.correction_tag, config.stop_tag, config.text_tag, config.max_sen_bytes
            )
        except MalformedAnswerError as error:
            logger.debug("cycle %d: malformed answer: %s", self.cycle, error)
            return self._decide(LateReason.MALFORMED)
        if answer.ipoc_text in self._earlier_set:
            self.stale += 1
            return Verdict.STALE
        if answer.ipoc_text != self.ipoc_text:
            return self._decide(LateReason.WRONG_IPOC)
        if answer.sen_type != config.sen_type:
            return self._decide(LateReason.WRONG_TYPE)
        return self._decide(answer)

    @property
    def decided(self) -> bool:
        """Whether a datagram has decided the current cycle."""
        return self._decision is not None

    def finish_cycle(self) -> None:
        """Close the current cycle: correction, supervision, one cycle of the drives."""
        if not self.running:
            return
        decision = self._decision
        if not self.prelude and not self.config.only_send:
            answer = decision if isinstance(decision, SenAnswer) else None
            self._supervise(decision or LateReason.MISSING)
            if self.running and answer is not None and answer.stop:
                self._end(RsiState.STOPPED, StopCause.STOP_ELEMENT, "RSI_MOVECORR ended by Stop")
            if self.running:
                self._correct(answer)
        if self.running:
            self._targets.append(self.commanded_pose)
            self._servo.step(self._targets[0])
        self._next_cycle()

    def stop(self, cause: StopCause = StopCause.OPERATOR, message: str = "RSI_OFF") -> None:
        """End the run from outside: an operator stop, or a fault with a pendant message."""
        if self.state in (RsiState.IDLE, RsiState.RUNNING):
            state = RsiState.STOPPED if cause is StopCause.OPERATOR else RsiState.FAULTED
            self._end(state, cause, message)

    def _decide(self, decision: SenAnswer | LateReason) -> Verdict:
        if self._decision is not None:
            self.extra += 1
            return Verdict.EXTRA
        self._decision = decision
        return Verdict.ACCEPTED if isinstance(decision, SenAnswer) else Verdict.REJECTED

    def _supervise(self, decision: SenAnswer | LateReason) -> None:
        late = isinstance(decision, LateReason)
        self._window.append(late)
        if isinstance(decision, LateReason):
            self.late_by_reason[decision] += 1
            self._consecutive += 1
        else:
            self.answers += 1
            self._consecutive = 0
        if self.delay >= self.config.timeout or self._late_percent_exceeded():
            self._fault(StopCause.TIMEOUT, RSI_TIMEOUT)

    def _late_percent_exceeded(self) -> bool:
        limit = self.config.late_percent_limit
        if limit is None or len(self._window) < self.config.late_window_cycles:
            return False
        return 100.0 * sum(self._window) / len(self._window) > limit

    def _correct(self, answer: SenAnswer | None) -> None:
        values = self._values(answer)
        if self.config.mode is CorrectionMode.RELATIVE:
            self._requested += values
            output = np.clip(self._output + values, self._lower, self._upper)
        else:
            self._requested = values
            output = np.clip(values, self._lower, self._upper)
        if answer is not None and answer.text != self.pendant_text:
            self.pendant_text = answer.text
            self._say(f"EStr: {answer.text}", logging.DEBUG)
        over = np.flatnonzero(np.abs(self._requested) > self._monitor)
        if over.size:
            self._fault(StopCause.MONITOR, MONITOR_ERROR.format(self._monitor_detail(over[0])))
            return
        too_fast = np.flatnonzero(np.abs(output - self._output) > self._max_step)
        if too_fast.size:
            self._fault(StopCause.COMMAND_VELOCITY, COMMAND_VELOCITY.format(f"A{too_fast[0] + 1}"))
            return
        self._output = output

    def _values(self, answer: SenAnswer | None) -> NDArray[np.float64]:
        values = np.zeros(len(COMPONENTS))
        for i, name in enumerate(COMPONENTS):
            if answer is not None and name in answer.correction:
                values[i] = answer.correction[name]
            elif self.config.holds_on(name):
                values[i] = self._last_values[i]
        self._last_values = values
        return values.copy()

    def _monitor_detail(self, i: int) -> str:
        unit = "mm" if i < 3 else "deg"
        requested, limit = self._requested[i], self._monitor[i]
        return f"{COMPONENTS[i]} correction {requested:.3f} {unit} exceeds {limit:.3f} {unit}"

    def _fault(self, cause: StopCause, message: str) -> None:
        self._end(RsiState.FAULTED, cause, message)
        self._say(CORRECTION_STOP, logging.ERROR)

    def _end(self, state: RsiState, cause: StopCause, message: str) -> None:
        self.state = state
        ran = max(self._ran, 0)
        self.ended = RunEnd(cause, message, ran, self._ipoc(ran))
        self._servo.halt()
        self._say(message, logging.ERROR if state is RsiState.FAULTED else logging.INFO)

    def _say(self, message: str, level: int) -> None:
        self.pendant.append(message)
        logger.log(level, "cycle %d IPOC %s: %s", self.cycle, self.ipoc_text, message)

    def _ipoc(self, cycle: int) -> str:
        ipoc = self.config.ipoc_start + cycle * self.config.ipoc_step
        return str(ipoc).zfill(self.config.ipoc_digits)

    def _next_cycle(self) -> None:
        if len(self._earlier) == self._earlier.maxlen:
            self._earlier_set.discard(self._earlier[0])
        self._earlier.append(self.ipoc_text)
        self._earlier_set.add(self.ipoc_text)
        self._decision = None
        self.cycle += 1
