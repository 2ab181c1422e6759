"""The fake robot's pure parts: wire format, send-fault plan, config, drives, state machine."""

from __future__ import annotations

import numpy as np
import pytest

from fakes.robot import (
    LateReason,
    RobotConfig,
    RobStyle,
    RsiController,
    SendFault,
    SendFaultKind,
    ServoConfig,
    parse_send_faults,
)
from fakes.robot.controller import Verdict
from fakes.robot.faults import REORDER_GAP_S, SendPlan
from fakes.robot.servo import ServoLag
from fakes.robot.wire import (
    MalformedAnswerError,
    RobFrame,
    build_empty_rob,
    build_rob,
    parse_sen,
)

FRAME = RobFrame(
    ipoc_text="0000000357",
    actual_pose=(445.12345678, -0.5, 890.0, 180.0, 0.0, -179.25),
    commanded_pose=(445.2, -0.5, 890.0, 180.0, 0.0, -179.25),
    actual_axes_deg=(0.0, -90.0, 90.0, 0.0, 90.0, 0.0),
    commanded_axes_deg=(0.0, -90.0, 90.0, 0.0, 90.0, 0.0),
    delay=11,
)


def sen(body: str = "", ipoc: str = "42", sen_type: str = "ImFree") -> bytes:
    return f'<Sen Type="{sen_type}">{body}<IPOC>{ipoc}</IPOC></Sen>'.encode()


def parse(data: bytes):
    return parse_sen(data, "RKorr", "Stop", "EStr", 1024)


def test_controller_style_is_compact_with_precision_decimals():
    assert build_rob(FRAME, RobStyle.CONTROLLER, precision=6) == (
        b'<Rob Type="KUKA">'
        b'<RIst X="445.123457" Y="-0.500000" Z="890.000000" A="180.000000" B="0.000000"'
        b' C="-179.250000"/>'
        b'<RSol X="445.200000" Y="-0.500000" Z="890.000000" A="180.000000" B="0.000000"'
        b' C="-179.250000"/>'
        b'<AIPos A1="0.000000" A2="-90.000000" A3="90.000000" A4="0.000000" A5="90.000000"'
        b' A6="0.000000"/>'
        b'<ASPos A1="0.000000" A2="-90.000000" A3="90.000000" A4="0.000000" A5="90.000000"'
        b' A6="0.000000"/>'
        b'<Delay D="11"/><IPOC>0000000357</IPOC></Rob>'
    )


def test_simulator_style_writes_type_in_capitals_and_a_space_before_the_slash():
    assert build_rob(FRAME, RobStyle.SIMULATOR) == (
        b'<Rob TYPE="KUKA">'
        b'<RIst X="445.12345678" Y="-0.5" Z="890.0" A="180.0" B="0.0" C="-179.25" />'
        b'<RSol X="445.2" Y="-0.5" Z="890.0" A="180.0" B="0.0" C="-179.25" />'
        b'<AIPos A1="0.0" A2="-90.0" A3="90.0" A4="0.0" A5="90.0" A6="0.0" />'
        b'<ASPos A1="0.0" A2="-90.0" A3="90.0" A4="0.0" A5="90.0" A6="0.0" />'
        b'<Delay D="11" /><IPOC>0000000357</IPOC></Rob>'
    )


def test_simulator_style_writes_small_numbers_as_python_does():
    frame = RobFrame("1", (1e-05,) * 6, (0.0,) * 6, (0.0,) * 6, (0.0,) * 6, 0)
    assert b'X="1e-05"' in build_rob(frame, RobStyle.SIMULATOR)


def test_the_rsi2_first_frame_holds_only_the_ipoc():
    assert build_empty_rob("7", RobStyle.CONTROLLER) == b'<Rob Type="KUKA"><IPOC>7</IPOC></Rob>'
    assert build_empty_rob("7", RobStyle.SIMULATOR) == b'<Rob TYPE="KUKA"><IPOC>7</IPOC></Rob>'


def test_an_answer_is_read_with_whitespace_any_order_and_unknown_elements():
    data = b"""<Sen Type="ImFree">
      <IPOC>0000000357</IPOC>
      <Tech T21="1.09"/>
      <RKorr Z="-0.0150" X="0.0100" Y="+0" A=".5" B="0" C="1e-3" />
      <Stop> 1 </Stop>
      <EStr>KRCnexxt - RSI Object ST_ETHERNET</EStr>
    </Sen>"""
    answer = parse(data)
    assert answer.sen_type == "ImFree"
    assert answer.ipoc_text == "0000000357"
    assert answer.correction == {"X": 0.01, "Y": 0.0, "Z": -0.015, "A": 0.5, "B": 0.0, "C": 0.001}
    assert answer.stop is True
    assert answer.text == "KRCnexxt - RSI Object ST_ETHERNET"


def test_an_answer_without_correction_or_stop_is_well_formed():
    answer = parse(sen('<RKorr X="1.5"/>'))
    assert answer.correction == {"X": 1.5}
    assert answer.stop is False
    assert answer.text is None
    assert parse(b"<Sen><IPOC>1</IPOC></Sen>").sen_type is None


@pytest.mark.parametrize(
    "data",
    [
        pytest.param(b"", id="empty"),
        pytest.param(b"hello", id="garbage"),
        pytest.param(b'<Sen Type="ImFree"><IPOC>1</IPOC>', id="truncated"),
        pytest.param(b'<Rob Type="KUKA"><IPOC>1</IPOC></Rob>', id="not Sen"),
        pytest.param(b'<Sen Type="ImFree"><RKorr X="0"/></Sen>', id="no IPOC"),
        pytest.param(b'<Sen Type="ImFree"><IPOC></IPOC></Sen>', id="empty IPOC"),
        pytest.param(sen('<RKorr X="nan"/>'), id="nan"),
        pytest.param(sen('<RKorr X="inf"/>'), id="inf"),
        pytest.param(sen('<RKorr X="1e999"/>'), id="overflow"),
        pytest.param(sen('<RKorr X="1_0"/>'), id="underscore"),
        pytest.param(sen('<RKorr X="0x10"/>'), id="hex"),
        pytest.param(sen('<RKorr X="1,5"/>'), id="comma"),
        pytest.param(sen("<Stop>maybe</Stop>"), id="stop not bool"),
        pytest.param(b'<!DOCTYPE Sen [<!ENTITY a "1">]>' + sen(), id="doctype"),
        pytest.param(sen("<EStr>" + "x" * 1024 + "</EStr>"), id="too long"),
        pytest.param(b"\xff\xfe" + sen(), id="not utf-8"),
    ],
)
def test_malformed_answers_are_refused(data):
    with pytest.raises(MalformedAnswerError):
        parse(data)


def test_fault_specs_parse_as_documented():
    assert parse_send_faults(
        "drop@100:5, delay=30@200, jitter=2@0:*, silence@500:50, duplicate@10~0.5, reorder@20"
    ) == (
        SendFault(SendFaultKind.DROP, 100, 5),
        SendFault(SendFaultKind.DELAY, 200, 1, amount_s=0.030),
        SendFault(SendFaultKind.JITTER, 0, None, amount_s=0.002),
        SendFault(SendFaultKind.SILENCE, 500, 50),
        SendFault(SendFaultKind.DUPLICATE, 10, 1, probability=0.5),
        SendFault(SendFaultKind.REORDER, 20, 1),
    )
    assert parse_send_faults("") == ()


@pytest.mark.parametrize("spec", ["drop", "explode@1", "drop@-1", "delay@3", "drop@1~2"])
def test_bad_fault_specs_are_refused(spec):
    with pytest.raises(ValueError, match=r"fault|amount|probability|first_cycle"):
        parse_send_faults(spec)


def test_the_send_plan_moves_each_cycles_datagram():
    cycle_s = 0.012
    plan = SendPlan(
        [
            SendFault(SendFaultKind.DROP, 1),
            SendFault(SendFaultKind.DELAY, 2, amount_s=0.030),
            SendFault(SendFaultKind.DUPLICATE, 3),
            SendFault(SendFaultKind.REORDER, 4),
            SendFault(SendFaultKind.SILENCE, 5, 2),
        ],
        cycle_s,
    )
    offsets = [plan.offsets_s(cycle) for cycle in range(8)]
    assert offsets == [[0.0], [], [0.030], [0.0, 0.0], [cycle_s + REORDER_GAP_S], [], [], [0.0]]
    assert not plan.silent(7)
    plan.offsets_s(5)
    assert plan.silent(5)


def test_jitter_is_bounded_and_repeats_with_its_seed():
    def offsets(seed: int) -> list[float]:
        plan = SendPlan([SendFault(SendFaultKind.JITTER, 0, None, amount_s=0.002)], 0.004, seed)
        return [plan.offsets_s(cycle)[0] for cycle in range(200)]

    assert offsets(1) == offsets(1) != offsets(2)
    assert 0.0 <= min(offsets(1)) < 0.0002
    assert 0.0018 < max(offsets(1)) < 0.002


@pytest.mark.parametrize(
    "changes",
    [
        {"cycle_s": 0.0},
        {"timeout": 0},
        {"ipoc_step": 0},
        {"precision": 0},
        {"holdon": {"AKorr.A1": False}},
        {"correction_lower": (1.0, 0.0, 0.0, 0.0, 0.0, 0.0)},
        {"monitor_max": (0.0, 1.0, 1.0, 1.0, 1.0, 1.0)},
        {"start_pose": (0.0, 0.0, 0.0)},
    ],
)
def test_inconsistent_configs_are_refused(changes):
    with pytest.raises(ValueError, match=r"must|needs|unknown"):
        RobotConfig(**changes)


def test_holdon_is_per_element():
    config = RobotConfig(holdon={"RKorr.Z": False})
    assert config.holds_on("X")
    assert not config.holds_on("Z")
    assert not RobotConfig(holdon_default=False).holds_on("X")


def test_the_drives_follow_a_step_without_overshoot_within_their_limits():
    servo = ServoLag(ServoConfig(), np.zeros(6), cycle_s=0.012)
    target = np.array([100.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    positions, speeds = [], []
    for _ in range(100):
        positions.append(servo.step(target)[0])
        speeds.append(servo.velocity[0])
    assert positions[0] < 1.0  # a lag, not a jump
    assert np.all(np.diff(positions) >= 0)
    assert max(positions) <= 100.0 + 1e-9
    assert max(speeds) == pytest.approx(500.0)  # the speed limit, reached on a long step
    assert positions[-1] == pytest.approx(100.0, abs=1e-3)


def test_a_ramp_is_followed_two_time_constants_behind():
    servo = ServoLag(ServoConfig(time_constant_s=0.015), np.zeros(6), cycle_s=0.004)
    speed_mm_s = 20.0
    for k in range(1, 200):
        position = servo.step(np.array([speed_mm_s * 0.004 * k, 0, 0, 0, 0, 0]))[0]
    # behind the staircase target by 2 τ less the half cycle it is ahead of the ramp
    lag_s = (speed_mm_s * 0.004 * 199 - position) / speed_mm_s
    assert lag_s == pytest.approx(0.030 - 0.002, rel=0.05)


def answer(ipoc: str, body: str) -> bytes:
    return f'<Sen Type="ImFree">{body}<IPOC>{ipoc}</IPOC></Sen>'.encode()


def test_the_controller_runs_without_sockets_and_holds_on_per_element():
    controller = RsiController(RobotConfig(holdon={"RKorr.X": False}, ipoc_start=10))
    controller.activate()
    commanded = []
    for body in ['<RKorr X="1" Z="1"/>', None, '<RKorr Z="0.5"/>', '<RKorr X="0" Z="0"/>']:
        controller.rob()
        if body is not None:
            assert controller.judge(answer(controller.ipoc_text, body)) is Verdict.ACCEPTED
        controller.finish_cycle()
        commanded.append(controller.commanded_pose[[0, 2]] - [445.0, 890.0])
    # late: X (HOLDON=0) gets 0, Z (HOLDON=1) repeats 1; a missing attribute counts as late
    assert np.array(commanded).tolist() == [[1, 1], [1, 2], [1, 2.5], [1, 2.5]]
    assert controller.late == 1
    assert controller.delay == 0


def test_the_controller_judges_each_datagram_of_a_cycle():
    controller = RsiController(RobotConfig(ipoc_start=10))
    controller.activate()
    controller.rob()
    controller.finish_cycle()  # cycle 0 unanswered
    controller.rob()
    assert controller.judge(answer("10", "")) is Verdict.STALE
    assert controller.judge(answer("11", "")) is Verdict.ACCEPTED
    assert controller.judge(answer("11", "")) is Verdict.EXTRA
    controller.finish_cycle()
    controller.rob()
    assert controller.judge(b"<Sen") is Verdict.REJECTED
    assert controller.judge(answer("12", "")) is Verdict.EXTRA  # the first datagram decides
    controller.finish_cycle()
    assert dict(controller.late_by_reason) == {
        LateReason.MISSING: 1,
        LateReason.MALFORMED: 1,
    }
    assert (controller.answers, controller.stale, controller.extra) == (1, 1, 2)
