"""A fake 6-axis force/torque sensor on CAN, wire-compatible with ATI's NETCANOEM protocol.

The board (:class:`FakeFtSensor`) is pure: frames in, frames out, time from an injected clock,
the load from a ``wrench_source`` callable sampled at every gauge reading. Transports put it on
a bus: :class:`VirtualBusSensor` (python-can ``virtual``, this process), :class:`SocketcandHub`
(socketcand's TCP text protocol, other processes) and :class:`SlcanAdapter` (a Lawicel adapter
on a pty or ``socket://``). ``python -m fakes.ft_sensor --help`` starts the servers alone.
"""

from fakes.ft_sensor.calibration import Calibration, make_calibration
from fakes.ft_sensor.device import (
    CRITICAL,
    FakeFtSensor,
    FtFaults,
    FtSensorConfig,
    Opcode,
    Status,
    thermistor_counts,
    thermistor_temperature_c,
    zero_wrench,
)
from fakes.ft_sensor.slcan import SlcanAdapter, SlcanSession
from fakes.ft_sensor.socketcand import SocketcandHub
from fakes.ft_sensor.virtual import VirtualBusSensor

__all__ = [
    "CRITICAL",
    "Calibration",
    "FakeFtSensor",
    "FtFaults",
    "FtSensorConfig",
    "Opcode",
    "SlcanAdapter",
    "SlcanSession",
    "SocketcandHub",
    "Status",
    "VirtualBusSensor",
    "make_calibration",
    "thermistor_counts",
    "thermistor_temperature_c",
    "zero_wrench",
]
