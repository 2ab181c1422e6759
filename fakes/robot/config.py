"""What the fake controller is configured with: its RSI context, ETHERNET config and limits.

Poses are in the robot base frame B (``fakes.scene``: the world frame in millimetres): X, Y, Z
in mm, A, B, C in degrees, in RSI's order. Corrections and limits use the same order and units.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from fakes.robot.faults import SendFault

Pose6 = tuple[float, float, float, float, float, float]

COMPONENTS = ("X", "Y", "Z", "A", "B", "C")
"""The Cartesian components of RIst, RSol and the correction element, in wire order."""

AXES = ("A1", "A2", "A3", "A4", "A5", "A6")
"""The axes of AIPos and ASPos; RSI always sends six."""

DEFAULT_PORT = 49152
"""The port of every shipped KUKA example config (``<PORT>``)."""


class RobStyle(enum.Enum):
    """How ``<Rob>`` is written."""

    CONTROLLER = "controller"  # KR C4/C5: Type="KUKA", "/>", fixed-point with Precision decimals
    SIMULATOR = "simulator"  # the ROS simulators: TYPE="KUKA", " />", Python float repr


class CorrectionMode(enum.Enum):
    """``RSI_ON(#RELATIVE)`` or ``RSI_ON(#ABSOLUTE)``."""

    RELATIVE = "relative"  # each answer is this cycle's increment; 0 holds still
    ABSOLUTE = "absolute"  # each answer is the offset from the start pose; 0 goes back there


class TimeoutCounting(enum.Enum):
    """What the late counter compared with ``Timeout`` counts (public sources do not settle it)."""

    CONSECUTIVE = "consecutive"  # late cycles in a row; an answer in time resets it
    CUMULATIVE = "cumulative"  # late cycles since RSI started


class TimeMode(enum.Enum):
    """How cycles follow each other."""

    PACED = "paced"  # absolute deadlines on a clock that runs at wall-clock rate
    LOCKSTEP = "lockstep"  # simulated time: a cycle ends when its answer came or a wall timeout


@dataclass(frozen=True)
class ServoConfig:
    """The drives: a critically damped second-order lag with speed and acceleration limits.

    Per component; translation in mm, rotation in degrees. A ramp is followed ``2 * time
    constant`` (plus the dead time) behind. A commanded step longer than ``max_speed * cycle``
    in one cycle faults the drives (``Command velocity``).
    """

    dead_time_cycles: int = 1  # a correction answered in cycle k moves the drives from k + 1
    time_constant_s: float = 0.015
    max_speed_mm_s: float = 500.0
    max_accel_mm_s2: float = 5000.0
    max_speed_deg_s: float = 90.0
    max_accel_deg_s2: float = 900.0

    def __post_init__(self) -> None:
        values = (
            self.time_constant_s,
            self.max_speed_mm_s,
            self.max_accel_mm_s2,
            self.max_speed_deg_s,
            self.max_accel_deg_s2,
        )
        if not all(math.isfinite(v) and v > 0 for v in values) or self.dead_time_cycles < 0:
            raise ValueError(f"servo parameters must be finite and positive: {self}")


@dataclass(frozen=True)
class RobotConfig:
    """The fake controller: ETHERNET config, RSI context, KRL call and cell geometry.

    :raises ValueError: for an inconsistent or out-of-range setting.
    """

    address: tuple[str, int] = ("127.0.0.1", DEFAULT_PORT)  # IP_NUMBER:PORT of the PC
    local_address: tuple[str, int] = ("127.0.0.1", 0)  # the controller's side; 0 = ephemeral
    cycle_s: float = 0.012  # #IPO; 0.004 is #IPO_FAST; slower for serial bridges
    time_mode: TimeMode = TimeMode.PACED
    answer_timeout_s: float = 0.25  # LOCKSTEP only: wall time to wait for a cycle's answer
    mode: CorrectionMode = CorrectionMode.RELATIVE
    sen_type: str = "ImFree"  # SENTYPE: the Type an answer's <Sen> must carry
    correction_tag: str = "RKorr"  # RECEIVE element of the Cartesian correction (X..C)
    stop_tag: str | None = "Stop"  # RECEIVE element wired to a Stop object; None: no Stop
    text_tag: str = "EStr"  # DEF_EStr: text for the pendant
    rob_style: RobStyle = RobStyle.CONTROLLER
    precision: int = 4  # the ETHERNET object's Precision: decimals in CONTROLLER style
    ipoc_start: int = 4208236
    ipoc_step: int = 1
    ipoc_digits: int = 0  # zero-pad IPOC to this many digits (0: no padding)
    timeout: int = 100  # the ETHERNET object's Timeout: late cycles that stop RSI
    timeout_counting: TimeoutCounting = TimeoutCounting.CONSECUTIVE
    late_percent_limit: float | None = None  # RSI 2: stop above this % late in the window
    late_window_cycles: int = 100  # RSI 2 eERXmaxFieldOfView
    holdon_default: bool = True  # HOLDON of every correction element not in ``holdon``
    holdon: Mapping[str, bool] = field(default_factory=dict)  # by TAG, e.g. {"RKorr.X": False}
    start_pose: Pose6 = (445.0, 0.0, 890.0, 180.0, 0.0, 180.0)  # TCP at RSI_ON, base frame
    axes_deg: Pose6 = (0.0, -90.0, 90.0, 0.0, 90.0, 0.0)  # AIPos/ASPos: no kinematics
    correction_lower: Pose6 = (-200.0, -200.0, -200.0, 0.0, 0.0, 0.0)  # POSCORR, from start
    correction_upper: Pose6 = (200.0, 200.0, 200.0, 0.0, 0.0, 0.0)  # 0 deg: orientation fixed
    monitor_max: Pose6 = (250.0, 250.0, 250.0, 5.0, 5.0, 5.0)  # POSCORRMON: |requested| stops
    servo: ServoConfig = field(default_factory=ServoConfig)
    empty_first_frame: bool = False  # RSI <= 2.3: a first <Rob> holding only <IPOC>
    only_send: bool = False  # ONLYSEND: no answers expected, none read
    faults: tuple[SendFault, ...] = ()  # faults of the controller's own sends
    fault_seed: int = 0
    max_sen_bytes: int = 1024  # a longer answer is refused as malformed

    def __post_init__(self) -> None:
        self._check_timing()
        self._check_limits()
        known = {f"{self.correction_tag}.{c}" for c in COMPONENTS}
        if unknown := set(self.holdon) - known:
            raise ValueError(f"holdon has unknown elements {sorted(unknown)}; known: {known}")

    def _check_timing(self) -> None:
        if not (math.isfinite(self.cycle_s) and self.cycle_s > 0):
            raise ValueError(f"cycle_s must be positive, not {self.cycle_s!r}")
        if not self.answer_timeout_s > 0:
            raise ValueError(f"answer_timeout_s must be positive, not {self.answer_timeout_s!r}")
        if self.timeout < 1 or self.late_window_cycles < 1:
            raise ValueError("timeout and late_window_cycles must be at least 1")
        if not 1 <= self.precision <= 12:
            raise ValueError(f"precision must be 1..12, not {self.precision}")
        if self.ipoc_start < 0 or self.ipoc_step < 1 or self.ipoc_digits < 0:
            raise ValueError("IPOC is unsigned and must increase every cycle")

    def _check_limits(self) -> None:
        for name in ("start_pose", "axes_deg", "correction_lower", "correction_upper"):
            if len(getattr(self, name)) != len(COMPONENTS):
                raise ValueError(f"{name} needs six values")
        if len(self.monitor_max) != len(COMPONENTS):
            raise ValueError("monitor_max needs six values")
        pairs = zip(self.correction_lower, self.correction_upper, self.monitor_max, strict=True)
        if not all(lo <= 0.0 <= hi and m > 0 for lo, hi, m in pairs):
            raise ValueError("correction limits must enclose 0 and monitor limits be positive")

    def holds_on(self, component: str) -> bool:
        """HOLDON of the correction element of ``component`` ("X".."C")."""
        return self.holdon.get(f"{self.correction_tag}.{component}", self.holdon_default)
