"""The sensor board: CAN requests in, reply frames out; no I/O, time from an injected clock.

NETCANOEM (ATI 9610-05-1030, protocols.md section 2): standard 11-bit ids
``(base_id << 4) | opcode``, big-endian data, requests of any DLC. Gauges are computed when a
reading is produced::

    sg = offsets + C⁻¹ · (wrench · Cp) + thermal drift + random-walk drift + noise

rounded and clamped to int16, so that ``C · (sg − bias) / Cp`` gives back the wrench within the
noise once the host has taken the bias. Not ATI: opcode 0xA with a 2-byte period in ms starts
periodic gauge replies (the first pair at once), 0xB stops them.
"""

from __future__ import annotations

import enum
import heapq
import math
import struct
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import can
import numpy as np
from numpy.typing import NDArray

from fakes.ft_sensor.calibration import Calibration, make_calibration

WrenchSource = Callable[[], Sequence[float]]
"""Fx, Fy, Fz in N and Tx, Ty, Tz in N·m, in the sensor frame, at the moment of the call."""
Clock = Callable[[], float]
"""Seconds, monotonic; the sensor's only source of time."""

GAUGE_MIN = -32768
GAUGE_MAX = 32767
SLOTS = 16
RESET_SILENCE_S = 0.010
"""The board is deaf and mute this long after a reset (KIT's driver sleeps 10 ms)."""


class Opcode(enum.IntEnum):
    """Low nibble of a request id."""

    READ_GAUGES = 0x0
    READ_MATRIX_ROW = 0x2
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
    """Bits of the status word sent with every gauge reading."""

    WATCHDOG_RESET = 1 << 0
    DAC_ADC_HIGH = 1 << 1
    DAC_ADC_LOW = 1 << 2
    ARTIFICIAL_GROUND = 1 << 3
    SUPPLY_HIGH = 1 << 4
    SUPPLY_LOW = 1 << 5
    BAD_CALIBRATION = 1 << 6
    EEPROM_FAILURE = 1 << 7
    CONFIG_INVALID = 1 << 8
    TEMPERATURE_HIGH = 1 << 11
    TEMPERATURE_LOW = 1 << 12
    CAN_BUS_ERROR = 1 << 14
    ANY_ERROR = 1 << 15


CRITICAL = Status(0b1_1000_1111_1110)
"""Bits 1-7, 11 and 12: the sample is not to be trusted."""

_DIAGNOSTIC_COUNTS = {0: 2048, 1: 0, 3: 3100, 4: 2048, 5: 2040}
"""The fake's own ADC readings (ATI publishes no scale): MID_VSG, unused, power, DAC, ground."""


def thermistor_counts(temperature_c: float) -> int:
    """The fake's thermistor ADC reading (diagnostic index 2): 2048 at 25 °C, 20 counts per °C."""
    return min(max(round(2048 + 20 * (temperature_c - 25.0)), 0), 0xFFFF)


def thermistor_temperature_c(counts: int) -> float:
    """The temperature a thermistor reading of the fake stands for."""
    return 25.0 + (counts - 2048) / 20


def zero_wrench() -> Sequence[float]:
    """An unloaded sensor."""
    return (0.0,) * 6


@dataclass(frozen=True)
class FtSensorConfig:
    """What one fake board is; the defaults are a Mini45-like sensor at ATI's default address."""

    base_id: int = 0x20  # 7 bits: ids base << 4 | opcode
    seed: int = 0  # calibration, offsets, noise and drift all follow from it
    counts_per_force: int = 1_000_000
    counts_per_torque: int = 1_000_000
    force_scale: float = 1.0  # sensitivity relative to the Mini45-like matrix, see make_calibration
    torque_scale: float = 1.0
    calibrated_slots: int = 1  # slots 0..n-1 hold the calibration; others are bad (status bit 6)
    serial_number: str = "FTSIM001"  # up to 8 ASCII characters
    firmware: tuple[int, int, int] = (3, 8, 1)  # major, minor, build; >= 3.8 has diagnostics
    force_unit_code: int = 2  # N
    torque_unit_code: int = 3  # N·m
    noise_counts: float = 3.0  # white noise per gauge, standard deviation
    offset_counts: float = 2000.0  # gauge offsets are uniform in ±this
    drift_counts_per_sqrt_s: float = 0.3  # random walk per gauge
    thermal_drift_n_per_c: float = 0.05  # magnitude of each force axis's temperature drift
    thermal_drift_nm_per_c: float = 0.001  # and of each torque axis's
    reference_temperature_c: float = 25.0  # calibration temperature, no thermal drift here
    temperature_high_c: float = 70.0  # status bit 11 above
    temperature_low_c: float = -10.0  # status bit 12 below
    reset_silence_s: float = RESET_SILENCE_S
    streaming: bool = True  # answer the 0xA/0xB extension; False: ignore them as ATI does

    def __post_init__(self) -> None:
        if not 0 <= self.base_id <= 0x7F:
            raise ValueError(f"base_id must have 7 bits, not {self.base_id:#x}")
        if not 1 <= self.calibrated_slots <= SLOTS:
            raise ValueError(f"calibrated_slots must be 1 to {SLOTS}, not {self.calibrated_slots}")
        if len(self.serial_number) > 8 or not self.serial_number.isascii():
            raise ValueError(
                f"serial_number must be up to 8 ASCII characters: {self.serial_number!r}"
            )


@dataclass
class FtFaults:
    """Faults to inject; change the fields at any time, they apply from the next frame."""

    silent: bool = False  # no reply to anything, no stream: a board without power
    ignored_opcodes: frozenset[int] = frozenset()  # requests with these opcodes go unanswered
    drop_second_gauge_frame: bool = False  # gauge readings lose their base|0x1 frame
    status_bits: int = 0  # OR-ed into every status word; bit 15 follows any other bit
    reply_delay_s: float = 0.0  # replies come this late (by the sensor's clock)


@dataclass(order=True)
class _Pending:
    due_s: float
    sequence: int
    frames: list[can.Message] = field(compare=False)


class FakeFtSensor:
    """A NETCANOEM board; feed it every frame on its bus and send what it returns.

    :meth:`receive` answers a frame at once; replies that come later (a reply delay, the stream)
    are returned by :meth:`due` from the time :meth:`next_due_s` gives.
    """

    def __init__(
        self,
        wrench_source: WrenchSource = zero_wrench,
        config: FtSensorConfig | None = None,
        clock: Clock = time.monotonic,
    ) -> None:
        self.config = config or FtSensorConfig()
        self.clock = clock
        self.faults = FtFaults()
        self.temperature_c = self.config.reference_temperature_c
        self._wrench_source = wrench_source
        cfg = self.config
        self.calibration: Calibration = make_calibration(
            cfg.seed, cfg.counts_per_force, cfg.counts_per_torque, cfg.force_scale, cfg.torque_scale
        )
        self._rng = np.random.default_rng([cfg.seed, 1])
        setup = np.random.default_rng([cfg.seed, 2])
        self._offsets_counts = setup.uniform(-cfg.offset_counts, cfg.offset_counts, 6)
        per_c = np.repeat([cfg.thermal_drift_n_per_c, cfg.thermal_drift_nm_per_c], 3)
        thermal_wrench = per_c * setup.uniform(0.5, 1.5, 6) * setup.choice([-1.0, 1.0], 6)
        self._thermal_counts_per_c = self.calibration.gauges(thermal_wrench)
        self._drift_counts = np.zeros(6)
        self._drift_time_s = self.clock()
        self._base_id = cfg.base_id
        self.pending_base_id = cfg.base_id
        self.pending_bitrate_code: int | None = None
        self._reboot()

    @property
    def base_id(self) -> int:
        """The base the board answers on now (0xD changes it at the next reset or power-up)."""
        return self._base_id

    @property
    def offsets_counts(self) -> NDArray[np.float64]:
        """The gauge offsets (what a host's bias should converge to), sg0..sg5."""
        return self._offsets_counts.copy()

    @property
    def streaming_period_s(self) -> float | None:
        """The stream's period, None when not streaming."""
        return self._stream_period_s

    def step_bias(self, delta_counts: Sequence[float]) -> None:
        """Shift the gauge offsets at once, as a knock or a slipped mounting does."""
        self._offsets_counts = self._offsets_counts + np.asarray(delta_counts, dtype=np.float64)

    def power_cycle(self) -> None:
        """Power off and on: a pending base id takes effect, volatile settings are lost."""
        self._reboot()

    def status(self) -> int:
        """The status word the next gauge reading carries."""
        word = self.faults.status_bits & 0xFFFF
        if self._active_slot >= self.config.calibrated_slots:
            word |= Status.BAD_CALIBRATION
        if self.temperature_c > self.config.temperature_high_c:
            word |= Status.TEMPERATURE_HIGH
        if self.temperature_c < self.config.temperature_low_c:
            word |= Status.TEMPERATURE_LOW
        return word | Status.ANY_ERROR if word & 0x7FFF else word

    def gauges(self) -> NDArray[np.int64]:
        """One reading of sg0..sg5 now, as a gauge request would get it."""
        now = self.clock()
        wrench = np.asarray(self._wrench_source(), dtype=np.float64)
        if wrench.shape != (6,) or not np.isfinite(wrench).all():
            raise ValueError(f"wrench_source must give 6 finite numbers, not {wrench!r}")
        self._advance_drift(now)
        thermal = self._thermal_counts_per_c * (
            self.temperature_c - self.config.reference_temperature_c
        )
        noise = self._rng.normal(0.0, self.config.noise_counts, 6)
        raw = self._offsets_counts + self.calibration.gauges(wrench) + thermal + self._drift_counts
        return np.clip(np.rint(raw + noise), GAUGE_MIN, GAUGE_MAX).astype(np.int64)

    def receive(self, msg: can.Message) -> list[can.Message]:
        """The frames the board sends at once in answer to a frame seen on the bus."""
        opcode = self._opcode(msg)
        now = self.clock()
        if opcode is None or self.faults.silent or now < self._deaf_until_s:
            return []
        if opcode in self.faults.ignored_opcodes:
            return []
        replies = self._answer(opcode, bytes(msg.data), now)
        if replies and self.faults.reply_delay_s > 0:
            self._sequence += 1
            heapq.heappush(
                self._pending, _Pending(now + self.faults.reply_delay_s, self._sequence, replies)
            )
            return []
        return replies

    def due(self) -> list[can.Message]:
        """The frames whose time has come: delayed replies, then a stream reading."""
        now = self.clock()
        frames: list[can.Message] = []
        while self._pending and self._pending[0].due_s <= now:
            frames += heapq.heappop(self._pending).frames
        period = self._stream_period_s
        if period is not None and now >= self._next_stream_s:
            missed = math.floor((now - self._next_stream_s) / period)
            self._next_stream_s += (missed + 1) * period
            if not self.faults.silent:
                frames += self._gauge_frames(now)
        return frames

    def next_due_s(self) -> float | None:
        """When :meth:`due` next has frames (by the sensor's clock); None if never by itself."""
        times = [self._pending[0].due_s] if self._pending else []
        if self._stream_period_s is not None:
            times.append(self._next_stream_s)
        return min(times, default=None)

    def _reboot(self) -> None:
        self._base_id = self.pending_base_id
        self._active_slot = 0
        self._stream_period_s: float | None = None
        self._next_stream_s = math.inf
        self._pending: list[_Pending] = []
        self._sequence = 0
        self._deaf_until_s = -math.inf

    def _opcode(self, msg: can.Message) -> int | None:
        if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame or msg.is_fd:
            return None
        if msg.arbitration_id >> 4 != self._base_id:
            return None
        return msg.arbitration_id & 0xF

    def _answer(self, opcode: int, data: bytes, now: float) -> list[can.Message]:
        match opcode:
            case Opcode.READ_GAUGES:
                return self._gauge_frames(now)
            case Opcode.READ_MATRIX_ROW if data and data[0] < 6:
                row = self.calibration.matrix[data[0]]
                return [
                    self._frame(
                        Opcode.READ_MATRIX_ROW + k, struct.pack(">ff", *row[2 * k : 2 * k + 2]), now
                    )
                    for k in range(3)
                ]
            case Opcode.READ_SERIAL:
                return [
                    self._frame(opcode, self.config.serial_number.encode().ljust(8, b"\0"), now)
                ]
            case Opcode.SET_CALIBRATION if data:
                self._active_slot = data[0]
                return [self._frame(opcode, data[:1], now)]
            case Opcode.READ_COUNTS_PER_UNIT:
                cpf, cpt = self.config.counts_per_force, self.config.counts_per_torque
                return [self._frame(opcode, struct.pack(">II", cpf, cpt), now)]
            case Opcode.READ_UNIT_CODES:
                codes = bytes([self.config.force_unit_code, self.config.torque_unit_code])
                return [self._frame(opcode, codes, now)]
            case Opcode.READ_DIAGNOSTIC if data:
                return [self._frame(opcode, struct.pack(">H", self._diagnostic(data[0])), now)]
            case Opcode.START_STREAM if self.config.streaming and len(data) >= 2:
                return self._start_stream(struct.unpack(">H", data[:2])[0], now)
            case Opcode.STOP_STREAM if self.config.streaming:
                self._stream_period_s, self._next_stream_s = None, math.inf
                return []
            case Opcode.RESET:
                self._reboot()
                self._deaf_until_s = now + self.config.reset_silence_s
                return []
            case Opcode.SET_BASE_ID if data:
                self.pending_base_id = data[0] & 0x7F
                return [self._frame(opcode, b"", now)]
            case Opcode.SET_BITRATE if data:
                self.pending_bitrate_code = data[0]
                return [self._frame(opcode, b"", now)]
            case Opcode.READ_FIRMWARE:
                return [self._frame(opcode, struct.pack(">BBH", *self.config.firmware), now)]
        return []

    def _start_stream(self, period_ms: int, now: float) -> list[can.Message]:
        if period_ms == 0:
            self._stream_period_s, self._next_stream_s = None, math.inf
            return []
        self._stream_period_s = period_ms / 1000
        self._next_stream_s = now + self._stream_period_s
        return self._gauge_frames(now)

    def _gauge_frames(self, now: float) -> list[can.Message]:
        sg = self.gauges().tolist()
        first = self._frame(Opcode.READ_GAUGES, struct.pack(">Hhhh", self.status(), *sg[0::2]), now)
        if self.faults.drop_second_gauge_frame:
            return [first]
        return [first, self._frame(Opcode.READ_GAUGES + 1, struct.pack(">hhh", *sg[1::2]), now)]

    def _diagnostic(self, index: int) -> int:
        if index == 2:
            return thermistor_counts(self.temperature_c)
        return _DIAGNOSTIC_COUNTS.get(index, 0)

    def _advance_drift(self, now: float) -> None:
        dt_s = now - self._drift_time_s
        if dt_s > 0:
            sigma = self.config.drift_counts_per_sqrt_s * math.sqrt(dt_s)
            self._drift_counts = self._drift_counts + self._rng.normal(0.0, sigma, 6)
            self._drift_time_s = now

    def _frame(self, opcode: int, data: bytes, now: float) -> can.Message:
        return can.Message(
            arbitration_id=(self._base_id << 4) | opcode,
            is_extended_id=False,
            data=data,
            timestamp=now,
        )
