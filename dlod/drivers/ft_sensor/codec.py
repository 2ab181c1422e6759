"""NETCANOEM frames both ways, pure: ids and bytes in, typed values out, no I/O.

ATI's NETCANOEM protocol (document 9610-05-1030, protocols.md section 2): standard 11-bit ids
``(base_id << 4) | opcode``, all data big-endian. A request and its reply share the id; they
are told apart by DLC (:func:`decode_frame` returns None for a request). A gauge reading comes
in two frames (:class:`GaugeAssembler` joins them), a matrix row in three.

Not ATI: opcode 0xA with a 2-byte period in ms starts periodic gauge replies, 0xB stops them
(the project's streaming extension).

Frames that carry the sensor's id but are no reply (wrong DLC, non-finite matrix entries,
a slot out of range...) raise :class:`~dlod.errors.ProtocolError`, never anything else.
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from dlod.errors import ProtocolError

DEVICE = "ft"
DEFAULT_BASE_ID = 0x20
SLOTS = 16
GAUGE_MIN = -32768
GAUGE_MAX = 32767
"""A gauge at either limit is saturated: the sample is unusable (ATI manual 10.3)."""

Vector3 = tuple[float, float, float]
Gauges = tuple[int, int, int, int, int, int]
"""Strain-gauge counts sg0..sg5 (in that order, not the wire's)."""


class Opcode(enum.IntEnum):
    """Low nibble of a frame id."""

    READ_GAUGES = 0x0
    GAUGES_SECOND = 0x1  # reply only: sg1, sg3, sg5
    READ_MATRIX_ROW = 0x2  # reply: 0x2, 0x3, 0x4
    MATRIX_SECOND = 0x3
    MATRIX_THIRD = 0x4
    READ_SERIAL = 0x5
    SET_CALIBRATION = 0x6
    READ_COUNTS_PER_UNIT = 0x7
    READ_UNIT_CODES = 0x8
    READ_DIAGNOSTIC = 0x9
    START_STREAM = 0xA  # not ATI
    STOP_STREAM = 0xB  # not ATI
    RESET = 0xC
    SET_BASE_ID = 0xD
    SET_BITRATE = 0xE
    READ_FIRMWARE = 0xF


class Status(enum.IntFlag):
    """Bits of the status word sent with every gauge reading (ATI manual table 4.3)."""

    WATCHDOG_RESET = 1 << 0
    DAC_ADC_HIGH = 1 << 1
    DAC_ADC_LOW = 1 << 2
    ARTIFICIAL_GROUND = 1 << 3
    SUPPLY_HIGH = 1 << 4
    SUPPLY_LOW = 1 << 5
    BAD_CALIBRATION = 1 << 6
    EEPROM_FAILURE = 1 << 7
    CONFIG_INVALID = 1 << 8
    RESERVED_9 = 1 << 9
    RESERVED_10 = 1 << 10
    TEMPERATURE_HIGH = 1 << 11
    TEMPERATURE_LOW = 1 << 12
    RESERVED_13 = 1 << 13
    CAN_BUS_ERROR = 1 << 14
    ANY_ERROR = 1 << 15


CRITICAL = (
    Status.DAC_ADC_HIGH
    | Status.DAC_ADC_LOW
    | Status.ARTIFICIAL_GROUND
    | Status.SUPPLY_HIGH
    | Status.SUPPLY_LOW
    | Status.BAD_CALIBRATION
    | Status.EEPROM_FAILURE
    | Status.TEMPERATURE_HIGH
    | Status.TEMPERATURE_LOW
)
"""Bits 1-7, 11 and 12: the board still sends data, but it is not to be trusted."""

FORCE_UNITS = {1: "lbf", 2: "N", 3: "klbf", 4: "kN", 5: "kgf", 6: "gf"}
TORQUE_UNITS = {1: "lbf·in", 2: "lbf·ft", 3: "N·m", 4: "N·mm", 5: "kgf·cm", 6: "kN·m"}

_GAUGES_FIRST = struct.Struct(">Hhhh")
_GAUGES_SECOND = struct.Struct(">hhh")
_TWO_FLOATS = struct.Struct(">ff")
_COUNTS = struct.Struct(">II")
_FIRMWARE = struct.Struct(">BBH")
_U16 = struct.Struct(">H")

_REPLY_DLC: dict[int, int] = {
    Opcode.READ_GAUGES: 8,
    Opcode.GAUGES_SECOND: 6,
    Opcode.READ_MATRIX_ROW: 8,
    Opcode.MATRIX_SECOND: 8,
    Opcode.MATRIX_THIRD: 8,
    Opcode.READ_SERIAL: 8,
    Opcode.SET_CALIBRATION: 1,
    Opcode.READ_COUNTS_PER_UNIT: 8,
    Opcode.READ_UNIT_CODES: 2,
    Opcode.READ_DIAGNOSTIC: 2,
    Opcode.READ_FIRMWARE: 4,
}
"""The DLC of each opcode's reply; opcodes not here send no data back."""
_REPLY_ONLY = frozenset({Opcode.GAUGES_SECOND, Opcode.MATRIX_SECOND, Opcode.MATRIX_THIRD})
MAX_REQUEST_DLC = 1
"""Requests carry at most one byte (0x0 with DLC 1 as lapo5's driver sends is a request too);
0x6's request looks like its echo and is read as the echo."""


# Requests


@dataclass(frozen=True)
class Request:
    """A frame for the sensor: standard id and data."""

    arbitration_id: int
    data: bytes


def request_id(base_id: int, opcode: int) -> int:
    """The 11-bit id of ``opcode`` at ``base_id``."""
    if not 0 <= base_id <= 0x7F:
        raise ValueError(f"base id must have 7 bits, not {base_id:#x}")
    return (base_id << 4) | (opcode & 0xF)


def read_gauges(base_id: int = DEFAULT_BASE_ID) -> Request:
    """Ask for one gauge reading (two reply frames)."""
    return Request(request_id(base_id, Opcode.READ_GAUGES), b"")


def read_matrix_row(row: int, base_id: int = DEFAULT_BASE_ID) -> Request:
    """Ask for row ``row`` (0 Fx .. 5 Tz) of the active calibration matrix (three frames)."""
    if not 0 <= row <= 5:
        raise ValueError(f"matrix row must be 0..5, not {row}")
    return Request(request_id(base_id, Opcode.READ_MATRIX_ROW), bytes([row]))


def read_serial(base_id: int = DEFAULT_BASE_ID) -> Request:
    """Ask for the serial number."""
    return Request(request_id(base_id, Opcode.READ_SERIAL), b"")


def set_calibration(slot: int, base_id: int = DEFAULT_BASE_ID) -> Request:
    """Make calibration ``slot`` (0..15) active; the board echoes the slot."""
    if not 0 <= slot < SLOTS:
        raise ValueError(f"calibration slot must be 0..{SLOTS - 1}, not {slot}")
    return Request(request_id(base_id, Opcode.SET_CALIBRATION), bytes([slot]))


def read_counts_per_unit(base_id: int = DEFAULT_BASE_ID) -> Request:
    """Ask for CpF and CpT."""
    return Request(request_id(base_id, Opcode.READ_COUNTS_PER_UNIT), b"")


def read_unit_codes(base_id: int = DEFAULT_BASE_ID) -> Request:
    """Ask for the force and torque unit codes."""
    return Request(request_id(base_id, Opcode.READ_UNIT_CODES), b"")


def read_diagnostic(index: int, base_id: int = DEFAULT_BASE_ID) -> Request:
    """Ask for diagnostic ADC ``index`` (2 thermistor, 3 power supply)."""
    if not 0 <= index <= 0xFF:
        raise ValueError(f"diagnostic index must be one byte, not {index}")
    return Request(request_id(base_id, Opcode.READ_DIAGNOSTIC), bytes([index]))


def reset(base_id: int = DEFAULT_BASE_ID) -> Request:
    """Reset the board (no reply; about 10 ms of silence)."""
    return Request(request_id(base_id, Opcode.RESET), b"")


def set_base_id(new_base_id: int, base_id: int = DEFAULT_BASE_ID) -> Request:
    """Give the board a new base id (7 bits) from its next power-up; acknowledged empty."""
    if not 0 <= new_base_id <= 0x7F:
        raise ValueError(f"new base id must have 7 bits, not {new_base_id:#x}")
    return Request(request_id(base_id, Opcode.SET_BASE_ID), bytes([new_base_id]))


BITRATE_CODES = {2_000_000: 0, 1_000_000: 1, 500_000: 3, 250_000: 7}
"""Bit rate -> the divisor code of opcode 0xE (rate = 2 Mbit/s / (code + 1))."""


def set_bitrate(bitrate: int, base_id: int = DEFAULT_BASE_ID) -> Request:
    """Set the board's bit rate from its next power-up; acknowledged empty."""
    if bitrate not in BITRATE_CODES:
        raise ValueError(f"bit rate must be one of {sorted(BITRATE_CODES)}, not {bitrate}")
    return Request(request_id(base_id, Opcode.SET_BITRATE), bytes([BITRATE_CODES[bitrate]]))


def read_firmware(base_id: int = DEFAULT_BASE_ID) -> Request:
    """Ask for the firmware version."""
    return Request(request_id(base_id, Opcode.READ_FIRMWARE), b"")


def start_stream(period_ms: int, base_id: int = DEFAULT_BASE_ID) -> Request:
    """Not ATI: start periodic gauge replies every ``period_ms`` (1..65535)."""
    if not 1 <= period_ms <= 0xFFFF:
        raise ValueError(f"stream period must be 1..65535 ms, not {period_ms}")
    return Request(request_id(base_id, Opcode.START_STREAM), _U16.pack(period_ms))


def stop_stream(base_id: int = DEFAULT_BASE_ID) -> Request:
    """Not ATI: stop the periodic gauge replies."""
    return Request(request_id(base_id, Opcode.STOP_STREAM), b"")


# Replies


@dataclass(frozen=True)
class GaugesFirst:
    """Frame base|0x0: the status word and the even gauges."""

    status: Status
    sg0: int
    sg2: int
    sg4: int


@dataclass(frozen=True)
class GaugesSecond:
    """Frame base|0x1: the odd gauges."""

    sg1: int
    sg3: int
    sg5: int


@dataclass(frozen=True)
class MatrixPart:
    """One of the three frames of a matrix row: columns 2·part and 2·part + 1."""

    part: int
    coefficients: tuple[float, float]


@dataclass(frozen=True)
class SerialNumber:
    """The board's serial number (ASCII, cut at the first NUL)."""

    text: str


@dataclass(frozen=True)
class CalibrationEcho:
    """The board's echo of the active calibration slot."""

    slot: int


@dataclass(frozen=True)
class CountsPerUnit:
    """Counts per force unit and per torque unit (both 1 000 000 on typical calibrations)."""

    counts_per_force: int
    counts_per_torque: int


@dataclass(frozen=True)
class UnitCodes:
    """Force and torque unit codes (2 = N, 3 = N·m)."""

    force: int
    torque: int

    @property
    def si(self) -> bool:
        """True for N and N·m, the only units the driver converts."""
        return self.force == 2 and self.torque == 3


@dataclass(frozen=True)
class Diagnostic:
    """A diagnostic ADC reading (the index is the request's)."""

    counts: int


@dataclass(frozen=True)
class Firmware:
    """Firmware version major.minor.build."""

    major: int
    minor: int
    build: int

    def __str__(self) -> str:
        return f"{self.major}.{self.minor}.{self.build}"


Reply = (
    GaugesFirst
    | GaugesSecond
    | MatrixPart
    | SerialNumber
    | CalibrationEcho
    | CountsPerUnit
    | UnitCodes
    | Diagnostic
    | Firmware
)


def decode_frame(
    base_id: int,
    arbitration_id: int,
    data: bytes,
    *,
    is_extended_id: bool = False,
    is_remote_frame: bool = False,
) -> Reply | None:
    """The reply a frame carries; None for frames not from the sensor (other ids, requests).

    :raises ~dlod.errors.ProtocolError: the frame has the sensor's id and is no valid reply.
    """
    if is_extended_id or is_remote_frame or arbitration_id >> 4 != base_id:
        return None
    opcode = arbitration_id & 0xF
    data = bytes(data)
    reply_dlc = _REPLY_DLC.get(opcode)
    if reply_dlc is None:
        return None  # 0xA..0xE: requests, or their empty acknowledgements
    if len(data) == reply_dlc:
        return _decode_reply(Opcode(opcode), data)
    if opcode not in _REPLY_ONLY and len(data) <= MAX_REQUEST_DLC:
        return None
    raise ProtocolError(
        DEVICE,
        f"frame {arbitration_id:#05x} has {len(data)} data bytes: neither request nor reply",
        data,
    )


def _decode_reply(opcode: Opcode, data: bytes) -> Reply:
    """The reply of ``opcode`` in ``data`` (already of the reply's DLC)."""
    match opcode:
        case Opcode.READ_GAUGES:
            status, sg0, sg2, sg4 = _GAUGES_FIRST.unpack(data)
            return GaugesFirst(Status(status), sg0, sg2, sg4)
        case Opcode.GAUGES_SECOND:
            return GaugesSecond(*_GAUGES_SECOND.unpack(data))
        case Opcode.READ_MATRIX_ROW | Opcode.MATRIX_SECOND | Opcode.MATRIX_THIRD:
            return _matrix_part(opcode - Opcode.READ_MATRIX_ROW, data)
        case Opcode.READ_SERIAL:
            return _serial(data)
        case Opcode.SET_CALIBRATION:
            if data[0] >= SLOTS:
                raise ProtocolError(DEVICE, f"calibration echo {data[0]} is not a slot", data)
            return CalibrationEcho(data[0])
        case Opcode.READ_COUNTS_PER_UNIT:
            return _counts(data)
        case Opcode.READ_UNIT_CODES:
            return UnitCodes(data[0], data[1])
        case Opcode.READ_DIAGNOSTIC:
            return Diagnostic(_U16.unpack(data)[0])
        case _:  # READ_FIRMWARE, the last opcode with a reply
            return Firmware(*_FIRMWARE.unpack(data))


def _matrix_part(part: int, data: bytes) -> MatrixPart:
    """Two float32 coefficients; a NaN or infinity is no calibration."""
    first, second = _TWO_FLOATS.unpack(data)
    if not (math.isfinite(first) and math.isfinite(second)):
        raise ProtocolError(DEVICE, "calibration matrix entry is not finite", data)
    return MatrixPart(part, (first, second))


def _serial(data: bytes) -> SerialNumber:
    """ASCII up to the first NUL."""
    text = data.split(b"\0", 1)[0]
    if not text.isascii() or not text.decode().isprintable():
        raise ProtocolError(DEVICE, "serial number is not printable ASCII", data)
    return SerialNumber(text.decode())


def _counts(data: bytes) -> CountsPerUnit:
    """CpF and CpT; zero would divide by zero."""
    cpf, cpt = _COUNTS.unpack(data)
    if cpf == 0 or cpt == 0:
        raise ProtocolError(DEVICE, "counts per unit of 0", data)
    return CountsPerUnit(cpf, cpt)


# Gauge readings


@dataclass(frozen=True)
class GaugeReading:
    """One complete gauge reading: status word and sg0..sg5 in counts."""

    status: Status
    gauges: Gauges

    @property
    def saturated(self) -> tuple[int, ...]:
        """Indices of the gauges at -32768 or +32767 (the sample is unusable if any)."""
        return tuple(i for i, sg in enumerate(self.gauges) if sg in (GAUGE_MIN, GAUGE_MAX))

    @property
    def critical(self) -> Status:
        """The critical bits set in the status word."""
        return self.status & CRITICAL


def join_gauges(first: GaugesFirst, second: GaugesSecond) -> GaugeReading:
    """The two frames of a reading as one, gauges reordered to sg0..sg5."""
    gauges = (first.sg0, second.sg1, first.sg2, second.sg3, first.sg4, second.sg5)
    return GaugeReading(first.status, gauges)


class GaugeAssembler:
    """Joins base|0x0 and base|0x1 frames into readings; counts readings that lost a frame."""

    def __init__(self) -> None:
        self._first: GaugesFirst | None = None
        self.incomplete = 0

    def feed(self, reply: GaugesFirst | GaugesSecond) -> GaugeReading | None:
        """The reading this frame completes, or None."""
        if isinstance(reply, GaugesFirst):
            if self._first is not None:
                self.incomplete += 1  # the previous reading never got its second frame
            self._first = reply
            return None
        first, self._first = self._first, None
        if first is None:
            self.incomplete += 1  # a second frame without a first
            return None
        return join_gauges(first, reply)

    @property
    def holding(self) -> bool:
        """True while a first frame waits for its second."""
        return self._first is not None

    def reset(self) -> None:
        """Forget a half reading (after a timeout or a reconnect)."""
        self._first = None


# Calibration and conversion

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class MatrixRow:
    """A row of the calibration matrix as the three frames gave it."""

    coefficients: tuple[float, float, float, float, float, float]


def join_matrix_row(parts: list[MatrixPart]) -> MatrixRow:
    """The row of three matrix frames (parts 0, 1, 2 in any order).

    :raises ~dlod.errors.ProtocolError: a part is missing or repeated.
    """
    if sorted(part.part for part in parts) != [0, 1, 2]:
        raise ProtocolError(DEVICE, f"matrix row from parts {[p.part for p in parts]}")
    ordered = sorted(parts, key=lambda part: part.part)
    c = tuple(x for part in ordered for x in part.coefficients)
    return MatrixRow((c[0], c[1], c[2], c[3], c[4], c[5]))


@dataclass(frozen=True)
class Wrench:
    """Force in N and moment in N·m, both in the sensor frame S."""

    force_n: Vector3
    moment_nm: Vector3

    @staticmethod
    def from_array(values: FloatArray) -> Wrench:
        """Fx, Fy, Fz, Tx, Ty, Tz as a Wrench."""
        v = values.tolist()
        return Wrench((v[0], v[1], v[2]), (v[3], v[4], v[5]))

    def as_array(self) -> FloatArray:
        """Fx, Fy, Fz, Tx, Ty, Tz."""
        return np.array([*self.force_n, *self.moment_nm], dtype=np.float64)


ZERO_WRENCH = Wrench((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


class Calibration:
    """The active calibration: ``wrench = C · sg``, forces / CpF, torques / CpT (N, N·m)."""

    def __init__(self, rows: list[MatrixRow], counts: CountsPerUnit) -> None:
        if len(rows) != 6:
            raise ValueError(f"a calibration has 6 rows, not {len(rows)}")
        self.matrix: FloatArray = np.array([row.coefficients for row in rows], dtype=np.float64)
        self.counts = counts
        divisors = np.repeat([counts.counts_per_force, counts.counts_per_torque], 3)
        self._scaled: FloatArray = self.matrix / divisors[:, None]

    def wrench(self, gauges: Gauges | FloatArray) -> FloatArray:
        """Fx..Tz in N and N·m for gauge counts (offsets included: the raw wrench)."""
        return np.asarray(self._scaled @ np.asarray(gauges, dtype=np.float64), dtype=np.float64)
