"""NETCANOEM codec: tables of wire bytes against typed values, and fuzzing of the decoder."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dlod.drivers.ft_sensor import codec
from dlod.drivers.ft_sensor.codec import (
    CRITICAL,
    Calibration,
    CalibrationEcho,
    CountsPerUnit,
    Diagnostic,
    Firmware,
    GaugeAssembler,
    GaugeReading,
    GaugesFirst,
    GaugesSecond,
    MatrixPart,
    MatrixRow,
    Request,
    SerialNumber,
    Status,
    UnitCodes,
    decode_frame,
    join_matrix_row,
)
from dlod.errors import ProtocolError

B = 0x20

# The byte-level trace of ft_can.md section 1.1 (base 0x20).

REQUESTS = [
    (codec.set_calibration(0), 0x206, "00"),
    (codec.set_calibration(15), 0x206, "0f"),
    (codec.read_matrix_row(2), 0x202, "02"),
    (codec.read_counts_per_unit(), 0x207, ""),
    (codec.read_gauges(), 0x200, ""),
    (codec.read_serial(), 0x205, ""),
    (codec.read_unit_codes(), 0x208, ""),
    (codec.read_diagnostic(2), 0x209, "02"),
    (codec.reset(), 0x20C, ""),
    (codec.read_firmware(), 0x20F, ""),
    (codec.start_stream(2), 0x20A, "0002"),
    (codec.start_stream(1000), 0x20A, "03e8"),
    (codec.stop_stream(), 0x20B, ""),
    (codec.read_gauges(base_id=0x7F), 0x7F0, ""),
    (codec.set_base_id(0x21), 0x20D, "21"),
    (codec.set_bitrate(250_000), 0x20E, "07"),
    (codec.set_bitrate(1_000_000), 0x20E, "01"),
    (codec.set_bitrate(2_000_000), 0x20E, "00"),
    (codec.read_firmware(base_id=0x01), 0x01F, ""),
]


@pytest.mark.parametrize(("request_", "ident", "data"), REQUESTS)
def test_requests_are_the_manual_s_bytes(request_, ident, data):
    assert request_ == Request(ident, bytes.fromhex(data))


@pytest.mark.parametrize(
    "build",
    [
        lambda: codec.set_calibration(16),
        lambda: codec.set_calibration(-1),
        lambda: codec.read_matrix_row(6),
        lambda: codec.start_stream(0),
        lambda: codec.start_stream(65536),
        lambda: codec.read_gauges(base_id=0x80),
        lambda: codec.read_diagnostic(256),
        lambda: codec.set_base_id(0x80),
        lambda: codec.set_bitrate(125_000),
    ],
)
def test_requests_out_of_range_are_refused(build):
    with pytest.raises(ValueError, match="must"):
        build()


REPLIES = [
    (0x206, "00", CalibrationEcho(0)),
    (0x206, "0f", CalibrationEcho(15)),
    (
        0x202,
        "47133c0741c69fa6",
        MatrixPart(0, (37692.02734375, 24.827953338623047)),  # float32 values exactly
    ),
    (0x203, "3f80000000000000", MatrixPart(1, (1.0, 0.0))),
    (0x204, "c0000000bf800000", MatrixPart(2, (-2.0, -1.0))),
    (0x207, "000f4240000f4240", CountsPerUnit(1_000_000, 1_000_000)),
    (0x207, "00000001ffffffff", CountsPerUnit(1, 0xFFFFFFFF)),
    (0x200, "00000102fffe7fff", GaugesFirst(Status(0), 258, -2, 32767)),
    (0x201, "000100028000", GaugesSecond(1, 2, -32768)),
    (0x200, "c0040000ffff8001", GaugesFirst(Status(0xC004), 0, -1, -32767)),
    (0x205, "4654534d31323334", SerialNumber("FTSM1234")),
    (0x205, "4654303100000000", SerialNumber("FT01")),
    (0x208, "0203", UnitCodes(2, 3)),
    (0x208, "0102", UnitCodes(1, 2)),
    (0x209, "0800", Diagnostic(2048)),
    (0x20F, "03080001", Firmware(3, 8, 1)),
    (0x20F, "ff00ffff", Firmware(255, 0, 65535)),
]


@pytest.mark.parametrize(("ident", "data", "reply"), REPLIES)
def test_replies_decode_to_typed_values(ident, data, reply):
    assert decode_frame(B, ident, bytes.fromhex(data)) == reply


def test_matrix_float_is_the_trace_s():
    part = decode_frame(B, 0x202, bytes.fromhex("47133c0741c69fa6"))
    assert isinstance(part, MatrixPart)
    assert part.coefficients == pytest.approx((37692.03, 24.83), abs=0.01)


NOT_REPLIES = [
    (0x200, "", {}),  # the gauge request itself, as an echoing bus shows it
    (0x200, "00", {}),  # a DLC-1 request (lapo5's driver)
    (0x202, "02", {}),  # row request
    (0x209, "02", {}),  # diagnostic request
    (0x20A, "0002", {}),  # stream start
    (0x20B, "", {}),
    (0x20C, "", {}),
    (0x20D, "", {}),  # set base id: acknowledged with an empty frame
    (0x20E, "", {}),
    (0x210, "00000102fffe7fff", {}),  # another board's base
    (0x100, "0203", {}),
    (0x200, "00000102fffe7fff", {"is_extended_id": True}),
    (0x200, "", {"is_remote_frame": True}),
]


@pytest.mark.parametrize(("ident", "data", "flags"), NOT_REPLIES)
def test_requests_and_foreign_frames_are_no_replies(ident, data, flags):
    assert decode_frame(B, ident, bytes.fromhex(data), **flags) is None


BAD = [
    (0x200, "000001020304", "6 data bytes"),  # gauge frame with a wrong DLC
    (0x201, "0001000280", "5 data bytes"),
    (0x201, "", "0 data bytes"),  # reply-only id, no request exists
    (0x203, "3f800000", "4 data bytes"),
    (0x207, "000f4240000f", "6 data bytes"),
    (0x202, "7fc000003f800000", "not finite"),  # NaN
    (0x204, "3f8000007f800000", "not finite"),  # +inf
    (0x205, "ff00000000000000", "ASCII"),
    (0x205, "4654070000000000", "ASCII"),  # a bell is not printable
    (0x206, "10", "not a slot"),
    (0x207, "00000000000f4240", "counts per unit of 0"),
    (0x20F, "030801", "3 data bytes"),
]


@pytest.mark.parametrize(("ident", "data", "message"), BAD)
def test_bad_frames_are_protocol_errors(ident, data, message):
    with pytest.raises(ProtocolError, match=message) as caught:
        decode_frame(B, ident, bytes.fromhex(data))
    assert caught.value.device == "ft"
    assert caught.value.data == bytes.fromhex(data)


@given(
    ident=st.integers(0, 0x7FF),
    data=st.binary(max_size=8),
    extended=st.booleans(),
    base=st.integers(0, 0x7F),
)
def test_any_frame_decodes_or_is_a_protocol_error(ident, data, extended, base):
    try:
        reply = decode_frame(base, ident, data, is_extended_id=extended)
    except ProtocolError:
        return
    assert reply is None or hash(reply) is not None


@given(data=st.binary(min_size=8, max_size=8))
def test_every_gauge_frame_decodes(data):
    first = decode_frame(B, 0x200, data)
    assert isinstance(first, GaugesFirst)
    second = decode_frame(B, 0x201, data[:6])
    assert isinstance(second, GaugesSecond)


STATUS = [
    (0x0000, Status(0), Status(0)),
    (0x0001, Status.WATCHDOG_RESET, Status(0)),  # not critical
    (0x8004, Status.ANY_ERROR | Status.DAC_ADC_LOW, Status.DAC_ADC_LOW),
    (0x0800, Status.TEMPERATURE_HIGH, Status.TEMPERATURE_HIGH),
    (0x1000, Status.TEMPERATURE_LOW, Status.TEMPERATURE_LOW),
    (0xC000, Status.CAN_BUS_ERROR | Status.ANY_ERROR, Status(0)),  # not critical
    (0x0100, Status.CONFIG_INVALID, Status(0)),
    (0x00FE, Status(0x00FE), Status(0x00FE)),  # bits 1-7
    (0xFFFF, Status(0xFFFF), CRITICAL),
]


@pytest.mark.parametrize(("word", "status", "critical"), STATUS)
def test_status_bits_and_the_critical_set(word, status, critical):
    first = decode_frame(B, 0x200, struct.pack(">Hhhh", word, 0, 0, 0))
    second = decode_frame(B, 0x201, bytes(6))
    assert isinstance(first, GaugesFirst)
    assert isinstance(second, GaugesSecond)
    reading = codec.join_gauges(first, second)
    assert reading.status == status
    assert reading.critical == critical


def test_critical_is_bits_1_to_7_11_and_12():
    assert int(CRITICAL) == sum(1 << b for b in (1, 2, 3, 4, 5, 6, 7, 11, 12))


def test_the_trace_s_reading_is_reordered_and_saturation_flagged():
    assembler = GaugeAssembler()
    first = decode_frame(B, 0x200, bytes.fromhex("00000102fffe7fff"))
    second = decode_frame(B, 0x201, bytes.fromhex("000100028000"))
    assert isinstance(first, GaugesFirst)
    assert isinstance(second, GaugesSecond)
    assert assembler.feed(first) is None
    reading = assembler.feed(second)
    assert reading == GaugeReading(Status(0), (258, 1, -2, 2, 32767, -32768))
    assert reading.saturated == (4, 5)
    assert GaugeReading(Status(0), (0, 1, -32767, 32766, 5, 6)).saturated == ()


def test_assembler_counts_readings_that_lost_a_frame():
    assembler = GaugeAssembler()
    first = GaugesFirst(Status(0), 1, 3, 5)
    second = GaugesSecond(2, 4, 6)
    assert assembler.feed(second) is None  # a second frame alone
    assert assembler.feed(first) is None
    assert assembler.feed(first) is None  # the first's second frame was dropped
    assert assembler.feed(second) == GaugeReading(Status(0), (1, 2, 3, 4, 5, 6))
    assert assembler.incomplete == 2
    assembler.feed(first)
    assembler.reset()
    assert assembler.feed(second) is None
    assert assembler.incomplete == 3


def test_matrix_rows_join_in_any_order_and_convert():
    parts = [MatrixPart(2, (5.0, 6.0)), MatrixPart(0, (1.0, 2.0)), MatrixPart(1, (3.0, 4.0))]
    assert join_matrix_row(parts) == MatrixRow((1.0, 2.0, 3.0, 4.0, 5.0, 6.0))
    with pytest.raises(ProtocolError, match="parts"):
        join_matrix_row(parts[:2] + parts[:1])


def test_conversion_divides_forces_by_cpf_and_torques_by_cpt():
    rows = [MatrixRow(tuple(float(r == c) * 1e6 for c in range(6))) for r in range(6)]  # type: ignore[arg-type]
    calibration = Calibration(rows, CountsPerUnit(1_000_000, 500_000))
    wrench = calibration.wrench((1, 2, 3, 4, 5, 6))
    np.testing.assert_allclose(wrench, [1, 2, 3, 8, 10, 12])
    with pytest.raises(ValueError, match="6 rows"):
        Calibration(rows[:5], CountsPerUnit(1, 1))
