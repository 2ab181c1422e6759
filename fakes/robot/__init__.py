"""Fake KUKA robot controller: the controller side of RSI Ethernet XML over UDP.

Modules: ``config`` (what the controller is configured with), ``wire`` (``<Rob>`` written and
``<Sen>`` read, pure), ``controller`` (supervision, corrections, limits and faults as a pure
state machine), ``servo`` (the drives' lag), ``faults`` (faults of the controller's own sends),
``clock`` (wall or simulated time) and ``udp`` (the socket and the cycle loop).
"""

from fakes.robot.clock import Clock, MonotonicClock, SimulatedClock
from fakes.robot.config import (
    CorrectionMode,
    RobotConfig,
    RobStyle,
    ServoConfig,
    TimeMode,
    TimeoutCounting,
)
from fakes.robot.controller import LateReason, RsiController, RsiState, RunEnd, StopCause
from fakes.robot.faults import SendFault, SendFaultKind, parse_send_faults
from fakes.robot.udp import FakeRobot, RobotStats, RobotStatus, TcpCallback

__all__ = [
    "Clock",
    "CorrectionMode",
    "FakeRobot",
    "LateReason",
    "MonotonicClock",
    "RobStyle",
    "RobotConfig",
    "RobotStats",
    "RobotStatus",
    "RsiController",
    "RsiState",
    "RunEnd",
    "SendFault",
    "SendFaultKind",
    "ServoConfig",
    "SimulatedClock",
    "StopCause",
    "TcpCallback",
    "TimeMode",
    "TimeoutCounting",
    "parse_send_faults",
]
