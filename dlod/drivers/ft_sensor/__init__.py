"""Force/torque sensor over CAN: frame codec and the python-can driver.

``codec`` is NETCANOEM without I/O; ``driver`` is :class:`FtDriver` (asyncio, any python-can
bus); ``config`` is the cell file's ``[ft]`` section; ``probe`` is ``dlod probe ft``.
"""

from dlod.drivers.ft_sensor.codec import CRITICAL, Status, Wrench
from dlod.drivers.ft_sensor.config import BusConfig, FilterConfig, FtConfig, GravityConfig
from dlod.drivers.ft_sensor.driver import (
    FtDeviceInfo,
    FtDriver,
    FtEvent,
    FtEventKind,
    FtSample,
    FtStats,
)

__all__ = [
    "CRITICAL",
    "BusConfig",
    "FilterConfig",
    "FtConfig",
    "FtDeviceInfo",
    "FtDriver",
    "FtEvent",
    "FtEventKind",
    "FtSample",
    "FtStats",
    "GravityConfig",
    "Status",
    "Wrench",
]
