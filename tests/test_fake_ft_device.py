"""The fake F/T board alone: frames in, frames out, on a clock the test holds.

Replies are decoded here with struct, straight from protocols.md section 2, not with the fake's
own code.
"""

from __future__ import annotations

import struct

import can
import numpy as np
import pytest
from numpy.typing import NDArray

from fakes.ft_sensor import (
    CRITICAL,
    FakeFtSensor,
    FtSensorConfig,
    Opcode,
    Status,
    make_calibration,
    thermistor_temperature_c,
)
from fakes.ft_sensor.calibration import condition_number
from tests.ft_doubles import Clock, Load


@pytest.fixture
def clock():
    return Clock()


@pytest.fixture
def load():
    return Load()


@pytest.fixture
def sensor(load, clock):
    return FakeFtSensor(load, clock=clock)


def request(opcode: int, data: bytes = b"", base: int = 0x20) -> can.Message:
    return can.Message(arbitration_id=(base << 4) | opcode, is_extended_id=False, data=data)


def frames_of(replies: list[can.Message]) -> list[tuple[int, bytes]]:
    return [(m.arbitration_id, bytes(m.data)) for m in replies]


def decode_gauges(replies: list[can.Message]) -> tuple[int, NDArray[np.float64]]:
    """status and sg0..sg5 from the two frames of a gauge reading."""
    (first_id, first), (second_id, second) = frames_of(replies)
    assert (first_id & 0xF, len(first), second_id & 0xF, len(second)) == (0, 8, 1, 6)
    status, sg0, sg2, sg4 = struct.unpack(">Hhhh", first)
    sg1, sg3, sg5 = struct.unpack(">hhh", second)
    return status, np.array([sg0, sg1, sg2, sg3, sg4, sg5], dtype=np.float64)


def read_matrix(sensor: FakeFtSensor) -> NDArray[np.float64]:
    rows = []
    for row in range(6):
        replies = frames_of(sensor.receive(request(Opcode.READ_MATRIX_ROW, bytes([row]))))
        assert [ident for ident, _ in replies] == [0x202, 0x203, 0x204]
        rows.append([x for _, data in replies for x in struct.unpack(">ff", data)])
    return np.array(rows)


def mean_gauges(sensor: FakeFtSensor, n: int) -> NDArray[np.float64]:
    samples = [decode_gauges(sensor.receive(request(0)))[1] for _ in range(n)]
    return np.asarray(np.mean(samples, axis=0), dtype=np.float64)


# The replies of every opcode


def test_gauge_reading_is_two_frames_with_the_status_first(sensor):
    replies = sensor.receive(request(Opcode.READ_GAUGES))
    assert [(m.arbitration_id, m.dlc, m.is_extended_id) for m in replies] == [
        (0x200, 8, False),
        (0x201, 6, False),
    ]
    status, gauges = decode_gauges(replies)
    assert status == 0
    assert np.all(np.abs(gauges - sensor.offsets_counts) < 20)


def test_matrix_rows_are_the_calibration_as_float32(sensor):
    assert np.array_equal(read_matrix(sensor), sensor.calibration.matrix)


def test_fixed_replies():
    cases = {
        (Opcode.READ_SERIAL, b""): [(0x205, b"FTSIM001")],
        (Opcode.SET_CALIBRATION, b"\x00"): [(0x206, b"\x00")],
        (Opcode.READ_COUNTS_PER_UNIT, b""): [(0x207, bytes.fromhex("000F4240000F4240"))],
        (Opcode.READ_UNIT_CODES, b""): [(0x208, b"\x02\x03")],
        (Opcode.READ_DIAGNOSTIC, b"\x03"): [(0x209, struct.pack(">H", 3100))],
        (Opcode.READ_FIRMWARE, b""): [(0x20F, bytes([3, 8, 0, 1]))],
        (Opcode.RESET, b""): [],
        (Opcode.SET_BASE_ID, b"\x21"): [(0x20D, b"")],
        (Opcode.SET_BITRATE, b"\x03"): [(0x20E, b"")],
    }
    for (opcode, data), expected in cases.items():
        sensor = FakeFtSensor()
        assert frames_of(sensor.receive(request(opcode, data))) == expected, opcode


def test_thermistor_reads_the_temperature(sensor):
    sensor.temperature_c = 41.5
    ((_, data),) = frames_of(sensor.receive(request(Opcode.READ_DIAGNOSTIC, b"\x02")))
    assert thermistor_temperature_c(struct.unpack(">H", data)[0]) == pytest.approx(41.5, abs=0.05)


def test_requests_of_any_dlc_are_answered(sensor):
    assert len(sensor.receive(request(Opcode.READ_GAUGES, b"\x00"))) == 2  # as lapo5 sends it
    assert len(sensor.receive(request(Opcode.READ_FIRMWARE, bytes(8)))) == 1


@pytest.mark.parametrize(
    "msg",
    [
        request(Opcode.READ_MATRIX_ROW),  # no row
        request(Opcode.READ_MATRIX_ROW, b"\x06"),  # no such row
        request(Opcode.SET_CALIBRATION),
        request(Opcode.READ_DIAGNOSTIC),
        request(0x1),  # reply ids are no requests
        request(0x3, b"\x00"),
        request(0x4),
        request(Opcode.READ_GAUGES, base=0x21),  # another board
        can.Message(arbitration_id=0x200, is_extended_id=True),
        can.Message(arbitration_id=0x200, is_extended_id=False, is_remote_frame=True),
    ],
)
def test_frames_that_are_no_request_get_no_reply(sensor, msg):
    assert sensor.receive(msg) == []


def test_base_id_is_configurable():
    sensor = FakeFtSensor(config=FtSensorConfig(base_id=0x11))
    assert [m.arbitration_id for m in sensor.receive(request(0, base=0x11))] == [0x110, 0x111]
    assert sensor.receive(request(0)) == []


def test_new_base_id_takes_effect_at_power_up(sensor):
    sensor.receive(request(Opcode.SET_BASE_ID, b"\x30"))
    assert sensor.base_id == 0x20
    sensor.power_cycle()
    assert sensor.receive(request(Opcode.READ_FIRMWARE)) == []
    assert len(sensor.receive(request(Opcode.READ_FIRMWARE, base=0x30))) == 1


# The calibration


def test_calibration_has_realistic_magnitudes():
    matrix = make_calibration(seed=7).matrix
    dominant = np.abs(matrix).max(axis=1)
    assert np.all((dominant[:3] >= 3e4) & (dominant[:3] <= 4.2e4))
    assert np.all((dominant[3:] >= 4e2) & (dominant[3:] <= 6.5e2))
    assert np.all(matrix != 0.0)  # every gauge couples into every axis a little
    assert not np.allclose(matrix, np.diag(np.diag(matrix)))
    assert condition_number(matrix) < 2.0
    assert np.array_equal(matrix, matrix.astype(np.float32))


def test_calibration_follows_the_seed():
    assert np.array_equal(make_calibration(3).matrix, make_calibration(3).matrix)
    assert not np.array_equal(make_calibration(3).matrix, make_calibration(4).matrix)


def test_counts_per_unit_do_not_change_the_physics():
    fine = make_calibration(0, counts_per_force=2_000_000, counts_per_torque=10_000_000)
    wrench = np.array([1.0, -2.0, 30.0, 0.1, -0.2, 0.05])
    assert np.allclose(fine.gauges(wrench), make_calibration(0).gauges(wrench), rtol=1e-6)


# Conversion, noise, saturation


def test_known_wrench_converts_back_within_the_noise(load, sensor):
    matrix, (cpf, cpt) = read_matrix(sensor), (1e6, 1e6)
    bias = mean_gauges(sensor, 400)
    load.wrench = (12.0, -7.5, 85.0, 0.8, -1.2, 0.35)
    wrench = matrix @ (mean_gauges(sensor, 100) - bias) / np.array([cpf] * 3 + [cpt] * 3)
    # 3 counts of noise over 100 samples: about 0.02 N and 3e-4 N·m; rounding adds less
    assert wrench == pytest.approx(load.wrench, abs=0.1)
    assert wrench[3:] == pytest.approx(load.wrench[3:], abs=0.003)


def test_noise_is_a_few_counts(sensor):
    samples = np.array([decode_gauges(sensor.receive(request(0)))[1] for _ in range(500)])
    assert np.all((samples.std(axis=0) > 2.5) & (samples.std(axis=0) < 3.5))


def test_gauges_saturate_at_the_int16_limits_with_the_status_unchanged(load, sensor):
    load.wrench = (0.0, 0.0, 5000.0, 0.0, 0.0, 0.0)
    status, gauges = decode_gauges(sensor.receive(request(0)))
    assert status == 0
    assert set(gauges[0::2]) == {32767}
    load.wrench = (0.0, 0.0, -5000.0, 0.0, 0.0, 0.0)
    assert set(decode_gauges(sensor.receive(request(0)))[1][0::2]) == {-32768}


def test_bad_wrench_source_raises(load, sensor):
    load.wrench = (0.0, 0.0, float("nan"), 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="6 finite numbers"):
        sensor.receive(request(0))
    load.wrench = (0.0,) * 5
    with pytest.raises(ValueError, match="6 finite numbers"):
        sensor.receive(request(0))


# Drift


def test_random_walk_drift_grows_with_time(clock, sensor):
    start = mean_gauges(sensor, 50)
    clock.advance(3600.0)  # 0.3 counts per sqrt(s): about 18 counts in an hour
    moved = mean_gauges(sensor, 50) - start
    assert 3.0 < np.abs(moved).max() < 100.0


def test_temperature_drifts_the_forces_by_about_0_05_n_per_c(sensor):
    matrix, bias = read_matrix(sensor), mean_gauges(sensor, 400)
    sensor.temperature_c += 20.0
    drift = matrix @ (mean_gauges(sensor, 400) - bias) / 1e6
    assert np.all((np.abs(drift[:3]) > 0.4) & (np.abs(drift[:3]) < 1.6))  # 20 x 0.025..0.075 N
    assert np.all(np.abs(drift[3:]) < 0.05)


def test_same_seed_same_frames_different_seed_different():
    def run(seed: int) -> list[tuple[int, bytes]]:
        clock, load = Clock(), Load()
        sensor = FakeFtSensor(load, FtSensorConfig(seed=seed), clock)
        out = []
        for k in range(20):
            load.wrench = (k, 0.0, 2.0 * k, 0.0, 0.01 * k, 0.0)
            clock.advance(0.37)
            out += frames_of(sensor.receive(request(0)))
        return out

    assert run(5) == run(5)
    assert run(5) != run(6)


# Status word


def test_status_bits_are_sent_with_bit_15(sensor):
    sensor.faults.status_bits = Status.CAN_BUS_ERROR
    assert decode_gauges(sensor.receive(request(0)))[0] == 0xC000
    sensor.faults.status_bits = Status.ANY_ERROR
    assert decode_gauges(sensor.receive(request(0)))[0] == 0x8000
    sensor.faults.status_bits = 0
    assert decode_gauges(sensor.receive(request(0)))[0] == 0


def test_temperature_out_of_range_sets_bits_11_and_12(sensor):
    sensor.temperature_c = 80.0
    assert decode_gauges(sensor.receive(request(0)))[0] == Status.TEMPERATURE_HIGH | 0x8000
    sensor.temperature_c = -20.0
    assert decode_gauges(sensor.receive(request(0)))[0] == Status.TEMPERATURE_LOW | 0x8000
    assert Status.TEMPERATURE_LOW in CRITICAL


def test_uncalibrated_slot_sets_bit_6_until_a_good_one_is_chosen(sensor):
    assert frames_of(sensor.receive(request(Opcode.SET_CALIBRATION, b"\x05"))) == [(0x206, b"\x05")]
    assert decode_gauges(sensor.receive(request(0)))[0] == Status.BAD_CALIBRATION | 0x8000
    sensor.receive(request(Opcode.SET_CALIBRATION, b"\x00"))
    assert decode_gauges(sensor.receive(request(0)))[0] == 0


# Reset


def test_reset_gives_10_ms_of_silence_then_a_fresh_board(clock, sensor):
    sensor.receive(request(Opcode.SET_CALIBRATION, b"\x03"))
    sensor.receive(request(Opcode.START_STREAM, b"\x00\x05"))
    assert sensor.receive(request(Opcode.RESET)) == []
    clock.advance(0.009)
    assert sensor.receive(request(0)) == []
    assert sensor.due() == []
    clock.advance(0.002)
    assert decode_gauges(sensor.receive(request(0)))[0] == 0  # slot 0 again
    assert sensor.next_due_s() is None  # the stream is off


# Streaming extension (not ATI)


def test_stream_sends_a_reading_every_period_until_stopped(clock, sensor):
    first = sensor.receive(request(Opcode.START_STREAM, struct.pack(">H", 5)))
    decode_gauges(first)
    assert sensor.next_due_s() == pytest.approx(clock.now_s + 0.005)
    clock.advance(0.004)
    assert sensor.due() == []
    clock.advance(0.001)
    decode_gauges(sensor.due())
    clock.advance(0.0175)  # three periods missed: one reading, then back on the grid
    decode_gauges(sensor.due())
    assert sensor.next_due_s() == pytest.approx(clock.now_s + 0.0025)
    assert len(sensor.receive(request(0))) == 2  # polling still works
    assert sensor.receive(request(Opcode.STOP_STREAM)) == []
    clock.advance(1.0)
    assert sensor.due() == []
    assert sensor.next_due_s() is None


def test_stream_period_zero_stops_and_the_extension_can_be_off(clock):
    sensor = FakeFtSensor(config=FtSensorConfig(streaming=False), clock=clock)
    assert sensor.receive(request(Opcode.START_STREAM, b"\x00\x05")) == []
    assert sensor.next_due_s() is None
    sensor = FakeFtSensor(clock=clock)
    sensor.receive(request(Opcode.START_STREAM, b"\x00\x05"))
    assert sensor.receive(request(Opcode.START_STREAM, b"\x00\x00")) == []
    assert sensor.next_due_s() is None
    assert sensor.receive(request(Opcode.START_STREAM, b"\x05")) == []  # period needs 2 bytes


# Faults


def test_silent_board_answers_nothing(clock, sensor):
    sensor.receive(request(Opcode.START_STREAM, b"\x00\x01"))
    sensor.faults.silent = True
    assert sensor.receive(request(0)) == []
    clock.advance(0.001)
    assert sensor.due() == []
    sensor.faults.silent = False
    clock.advance(0.001)
    assert len(sensor.due()) == 2


def test_ignored_opcodes_go_unanswered(sensor):
    sensor.faults.ignored_opcodes = frozenset({Opcode.READ_GAUGES})
    assert sensor.receive(request(0)) == []
    assert len(sensor.receive(request(Opcode.READ_FIRMWARE))) == 1


def test_second_gauge_frame_dropped(sensor):
    sensor.faults.drop_second_gauge_frame = True
    assert [m.arbitration_id for m in sensor.receive(request(0))] == [0x200]


def test_delayed_replies_come_from_due(clock, sensor):
    sensor.faults.reply_delay_s = 0.2
    assert sensor.receive(request(Opcode.READ_FIRMWARE)) == []
    assert sensor.next_due_s() == pytest.approx(clock.now_s + 0.2)
    clock.advance(0.1999)
    assert sensor.due() == []
    clock.advance(0.0002)
    assert [m.arbitration_id for m in sensor.due()] == [0x20F]


def test_bias_step_shifts_the_gauges(sensor):
    before = mean_gauges(sensor, 200)
    step = np.array([300.0, -150.0, 0.0, 80.0, 0.0, -500.0])
    sensor.step_bias(step)
    assert mean_gauges(sensor, 200) - before == pytest.approx(step, abs=2.0)


def test_config_is_validated():
    with pytest.raises(ValueError, match="7 bits"):
        FtSensorConfig(base_id=0x80)
    with pytest.raises(ValueError, match="8 ASCII"):
        FtSensorConfig(serial_number="TOO-LONG-1")
    with pytest.raises(ValueError, match="calibrated_slots"):
        FtSensorConfig(calibrated_slots=0)
