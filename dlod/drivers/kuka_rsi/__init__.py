"""KUKA robot over RSI-style Ethernet XML: XML codec and the UDP endpoint.

``codec`` (pure: ``<Rob>`` parsed, ``<Sen>`` built), ``config`` (the cell file's ``[robot]``
section), ``driver`` (the asyncio endpoint answering every cycle, its limits and supervision)
and ``probe`` (``dlod probe robot``).
"""

from dlod.drivers.kuka_rsi.codec import RobState, SenFormat, parse_rob
from dlod.drivers.kuka_rsi.config import RsiConfig
from dlod.drivers.kuka_rsi.driver import (
    Corrector,
    EventKind,
    MotionCommand,
    RsiEndpoint,
    RsiEvent,
    RsiStats,
)

__all__ = [
    "Corrector",
    "EventKind",
    "MotionCommand",
    "RobState",
    "RsiConfig",
    "RsiEndpoint",
    "RsiEvent",
    "RsiStats",
    "SenFormat",
    "parse_rob",
]
