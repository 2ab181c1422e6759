"""The fake robot over real UDP on 127.0.0.1, against a PC side written by hand in the test.

The hand driver is a plain socket: it reads ``<Rob>`` with regexes and writes ``<Sen>`` with
f-strings, so it shares no code with the fake or with dlod's driver. Most tests run in
LOCKSTEP (simulated time, deterministic); two run PACED on the wall clock with loose bounds.
"""

from __future__ import annotations

import asyncio
import re
import socket
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from fakes.robot import (
    CorrectionMode,
    FakeRobot,
    LateReason,
    RobotConfig,
    RobotStatus,
    RobStyle,
    RsiState,
    SendFault,
    SendFaultKind,
    SimulatedClock,
    StopCause,
    TimeMode,
    TimeoutCounting,
)

IPOC = re.compile(rb"<IPOC>([^<]*)</IPOC>")
DELAY = re.compile(rb'<Delay D="(\d+)"')
POSE = re.compile(rb'<(RIst|RSol) X="([^"]+)" Y="([^"]+)" Z="([^"]+)" A="([^"]+)" B="([^"]+)"')
START = np.array([445.0, 0.0, 890.0])
TIMEOUT_RSI = "KSS29002 Signal flow (running): Object ETHERNET1 returns error RSITimeout"


def ipoc_of(data: bytes) -> str:
    match = IPOC.search(data)
    assert match is not None, data
    return match[1].decode()


@dataclass
class Rob:
    """One datagram from the robot, as the hand driver read it."""

    data: bytes
    source: tuple[str, int]
    ipoc: str
    delay: int | None
    poses: dict[str, np.ndarray]  # "RIst"/"RSol" -> X Y Z (mm)

    @property
    def actual(self):
        return self.poses["RIst"]

    @property
    def commanded(self):
        return self.poses["RSol"]


class HandDriver:
    """The PC side: bound to an ephemeral port, answering to each datagram's source."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(5.0)
        self.port = self.sock.getsockname()[1]

    def receive(self) -> Rob:
        data, source = self.sock.recvfrom(4096)
        delay = DELAY.search(data)
        poses = {
            m[1].decode(): np.array([float(v) for v in m.groups()[1:4]])
            for m in POSE.finditer(data)
        }
        return Rob(data, source, ipoc_of(data), int(delay[1]) if delay else None, poses)

    def receive_unless_ended(self, robot: FakeRobot) -> Rob | None:
        self.sock.settimeout(0.05)
        try:
            while True:
                try:
                    return self.receive()
                except TimeoutError:
                    if robot.state is not RsiState.RUNNING:
                        return None
        finally:
            self.sock.settimeout(5.0)

    def nothing_within(self, wait_s: float) -> bool:
        self.sock.settimeout(wait_s)
        try:
            self.sock.recv(4096)
        except TimeoutError:
            return True
        finally:
            self.sock.settimeout(5.0)
        return False

    def answer(
        self,
        rob: Rob,
        x=0.0,
        y=0.0,
        z=0.0,
        a=0.0,
        *,
        ipoc=None,
        sen_type="ImFree",
        stop=None,
        raw=None,
    ) -> None:
        """Answer ``rob``: the usual reply, changed by the keywords, or ``raw`` text."""
        stop_element = "" if stop is None else f"<Stop>{int(stop)}</Stop>"
        text = (
            f'<Sen Type="{sen_type}"><EStr>dlod</EStr>{stop_element}'
            f'<RKorr X="{x:.4f}" Y="{y:.4f}" Z="{z:.4f}" A="{a:.4f}" B="0.0000" C="0.0000"/>'
            f"<IPOC>{rob.ipoc if ipoc is None else ipoc}</IPOC></Sen>"
        )
        self.sock.sendto((text if raw is None else raw).encode(), rob.source)

    def exchange(self, cycles: int, **correction) -> list[Rob]:
        robs = []
        for _ in range(cycles):
            robs.append(self.receive())
            self.answer(robs[-1], **correction)
        return robs

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def driver():
    hand = HandDriver()
    yield hand
    hand.close()


def lockstep(driver: HandDriver, **changes: Any) -> RobotConfig:
    settings: dict[str, Any] = {"time_mode": TimeMode.LOCKSTEP, "answer_timeout_s": 2.0}
    settings |= changes
    return RobotConfig(address=("127.0.0.1", driver.port), **settings)


def ended(robot: FakeRobot) -> RobotStatus:
    assert robot.wait(5.0)
    return robot.status()


# --- wire format and IPOC -----------------------------------------------------------------

CONTROLLER_FIRST = (
    b'<Rob Type="KUKA"><RIst X="445.0000" Y="0.0000" Z="890.0000" A="180.0000" B="0.0000"'
    b' C="180.0000"/><RSol X="445.0000" Y="0.0000" Z="890.0000" A="180.0000" B="0.0000"'
    b' C="180.0000"/><AIPos A1="0.0000" A2="-90.0000" A3="90.0000" A4="0.0000" A5="90.0000"'
    b' A6="0.0000"/><ASPos A1="0.0000" A2="-90.0000" A3="90.0000" A4="0.0000" A5="90.0000"'
    b' A6="0.0000"/><Delay D="0"/><IPOC>4208236</IPOC></Rob>'
)
SIMULATOR_FIRST = (
    b'<Rob TYPE="KUKA"><RIst X="445.0" Y="0.0" Z="890.0" A="180.0" B="0.0" C="180.0" />'
    b'<RSol X="445.0" Y="0.0" Z="890.0" A="180.0" B="0.0" C="180.0" />'
    b'<AIPos A1="0.0" A2="-90.0" A3="90.0" A4="0.0" A5="90.0" A6="0.0" />'
    b'<ASPos A1="0.0" A2="-90.0" A3="90.0" A4="0.0" A5="90.0" A6="0.0" />'
    b'<Delay D="0" /><IPOC>4208236</IPOC></Rob>'
)


@pytest.mark.parametrize(
    ("style", "expected"),
    [(RobStyle.CONTROLLER, CONTROLLER_FIRST), (RobStyle.SIMULATOR, SIMULATOR_FIRST)],
)
def test_the_first_datagram_has_the_styles_exact_bytes(driver, style, expected):
    with FakeRobot(lockstep(driver, rob_style=style)) as robot:
        rob = driver.receive()
        assert rob.data == expected
        assert rob.source == robot.local_address
        assert rob.source[1] != 49152  # an ephemeral port, not the configured one


def test_answers_that_echo_the_ipoc_are_in_time(driver):
    config = lockstep(driver, ipoc_start=357, ipoc_step=4)
    with FakeRobot(config) as robot:
        robs = driver.exchange(30)
        assert [r.ipoc for r in robs] == [str(357 + 4 * k) for k in range(30)]
        assert {r.delay for r in robs} == {0}
        status = robot.status()
    assert status.stats.answers >= 29
    assert status.stats.late == 0
    assert "EStr: dlod" in robot.pendant


def test_the_ipoc_text_must_come_back_byte_for_byte(driver):
    with FakeRobot(lockstep(driver, ipoc_start=357, ipoc_digits=10)) as robot:
        rob = driver.receive()
        assert rob.ipoc == "0000000357"
        driver.answer(rob, ipoc="357")  # the number, reformatted: not an echo
        assert driver.receive().delay == 1
        assert robot.status().stats.late_by_reason == {LateReason.WRONG_IPOC: 1}


# --- late answers --------------------------------------------------------------------------

BAD_ANSWERS = {
    "wrong IPOC": ({"ipoc": "1"}, LateReason.WRONG_IPOC),
    "wrong Sen Type": ({"sen_type": "KROSHU"}, LateReason.WRONG_TYPE),
    "TYPE for Type": (
        {"raw": '<Sen TYPE="ImFree"><RKorr X="0" Y="0" Z="0"/><IPOC>{ipoc}</IPOC></Sen>'},
        LateReason.WRONG_TYPE,
    ),
    "garbage": ({"raw": "OK {ipoc}"}, LateReason.MALFORMED),
    "truncated": ({"raw": '<Sen Type="ImFree"><IPOC>{ipoc}</IPOC>'}, LateReason.MALFORMED),
    "not a number": (
        {"raw": '<Sen Type="ImFree"><RKorr X="1,5"/><IPOC>{ipoc}</IPOC></Sen>'},
        LateReason.MALFORMED,
    ),
    "over 1024 bytes": (
        {"raw": '<Sen Type="ImFree"><EStr>' + "x" * 1024 + "</EStr><IPOC>{ipoc}</IPOC></Sen>"},
        LateReason.MALFORMED,
    ),
}


@pytest.mark.parametrize("counting", list(TimeoutCounting))
@pytest.mark.parametrize("case", list(BAD_ANSWERS))
def test_bad_answers_are_late_and_shown_in_delay(driver, case, counting):
    kwargs, reason = BAD_ANSWERS[case]
    with FakeRobot(lockstep(driver, timeout_counting=counting)) as robot:
        driver.exchange(2)
        rob = driver.receive()
        if "raw" in kwargs:
            driver.answer(rob, raw=kwargs["raw"].replace("{ipoc}", rob.ipoc))
        else:
            driver.answer(rob, **kwargs)
        after_bad = driver.exchange(2)
        status = robot.status()
    assert after_bad[0].delay == 1
    assert after_bad[1].delay == (0 if counting is TimeoutCounting.CONSECUTIVE else 1)
    assert status.stats.late_by_reason == {reason: 1}
    assert status.state is RsiState.RUNNING


def test_a_missing_answer_is_late_and_one_that_comes_after_the_cycle_is_stale(driver):
    with FakeRobot(lockstep(driver, answer_timeout_s=0.05)) as robot:
        skipped = driver.receive()  # not answered in its cycle
        rob = driver.receive()
        assert rob.delay == 1
        driver.answer(skipped)  # too late: answers an earlier cycle
        driver.answer(rob)
        assert driver.receive().delay == 0
        stats = robot.status().stats
    assert stats.late_by_reason == {LateReason.MISSING: 1}
    assert stats.stale == 1


def test_the_robot_keeps_sending_when_nobody_answers_until_timeout(driver):
    with FakeRobot(lockstep(driver, answer_timeout_s=0.002)) as robot:
        robs = [driver.receive() for _ in range(100)]
        status = ended(robot)
        assert driver.nothing_within(0.05)
    assert [r.delay for r in robs] == list(range(100))  # Timeout = 100 by default
    assert len({r.ipoc for r in robs}) == 100
    assert status.state is RsiState.FAULTED
    assert status.fault is not None
    assert status.fault.cause is StopCause.TIMEOUT
    assert status.fault.message == TIMEOUT_RSI
    assert robot.pendant[-2:] == [
        TIMEOUT_RSI,
        "Stop by $CORRECTION function (reset or block selection required)",
    ]


@pytest.mark.parametrize("counting", list(TimeoutCounting))
def test_timeout_counts_consecutive_or_cumulative_late_cycles(driver, counting):
    consecutive = counting is TimeoutCounting.CONSECUTIVE
    with FakeRobot(lockstep(driver, timeout=3, timeout_counting=counting)) as robot:
        robs = []
        for k in range(12 if consecutive else 5):
            robs.append(driver.receive())
            driver.answer(robs[-1], ipoc="1" if k % 2 == 0 else None)  # every other one wrong
        status = robot.status() if consecutive else ended(robot)
    if consecutive:
        assert [r.delay for r in robs] == [0, 1] * 6
        assert status.state is RsiState.RUNNING
    else:
        assert [r.delay for r in robs] == [0, 1, 1, 2, 2]
        assert status.fault is not None
        assert status.fault.message == TIMEOUT_RSI
        assert status.stats.late == 3


def test_rsi2_late_percentage_in_a_window(driver):
    config = lockstep(driver, timeout=1000, late_percent_limit=30.0, late_window_cycles=10)
    with FakeRobot(config) as robot:
        for k in range(10):
            rob = driver.receive()
            driver.answer(rob, ipoc="1" if k % 3 == 0 else None)  # 4 late in 10: 40 %
        status = ended(robot)
    assert status.fault is not None
    assert status.fault.cause is StopCause.TIMEOUT
    assert status.stats.cycles == 10


# --- corrections ---------------------------------------------------------------------------


def run_pattern(
    driver: HandDriver, config: RobotConfig, pattern: list[float | None]
) -> tuple[list[Rob], RobotStatus, FakeRobot]:
    """Answer cycle k with Z = pattern[k] (None: a late answer); the datagrams seen."""
    robs = []
    with FakeRobot(config) as robot:
        for z in pattern:
            rob = driver.receive_unless_ended(robot)
            if rob is None:
                break
            robs.append(rob)
            driver.answer(rob, z=0.0 if z is None else z, ipoc="1" if z is None else None)
        else:
            if (rob := driver.receive_unless_ended(robot)) is not None:
                robs.append(rob)
        status = robot.status() if robot.state is RsiState.RUNNING else ended(robot)
    return robs, status, robot


@pytest.mark.parametrize(("holdon", "expected_mm"), [(True, 5.0), (False, 3.0)])
def test_relative_holdon_repeats_the_increment_or_holds(driver, holdon, expected_mm):
    config = lockstep(driver, holdon={"RKorr.Z": holdon})
    robs, _, _ = run_pattern(driver, config, [1.0, 1.0, 1.0, None, None, 0.0])
    assert robs[-1].commanded[2] - START[2] == pytest.approx(expected_mm)


def test_absolute_holdon_1_holds_the_offset(driver):
    config = lockstep(driver, mode=CorrectionMode.ABSOLUTE)
    robs, status, _ = run_pattern(driver, config, [2.0, 4.0, 6.0, 8.0, None, None, 8.0])
    assert [r.commanded[2] - START[2] for r in robs[4:]] == pytest.approx([8.0] * 4)
    assert status.state is RsiState.RUNNING


def test_absolute_holdon_0_jumps_back_and_faults_the_drives(driver):
    config = lockstep(driver, mode=CorrectionMode.ABSOLUTE, holdon_default=False)
    _, status, robot = run_pattern(driver, config, [2.0, 4.0, 6.0, 8.0, None, 8.0])
    assert status.fault is not None
    assert status.fault.cause is StopCause.COMMAND_VELOCITY
    assert status.fault.message == "Command velocity A3"  # Z stands for A3: no kinematics
    assert "Command velocity A3" in robot.pendant


def test_relative_corrections_move_the_tcp_through_the_servo_lag(driver):
    samples = []
    clock = SimulatedClock(start_s=100.0)
    config = lockstep(driver)
    with FakeRobot(config, on_tcp=lambda t, p: samples.append((t, p)), clock=clock) as robot:
        robs = driver.exchange(20, z=0.5) + driver.exchange(60)
        robot.stop()
        ended(robot)
    times = np.array([t for t, _ in samples])
    z = np.array([p[2] for _, p in samples]) - START[2]
    assert times[0] == 100.0
    assert np.diff(times) == pytest.approx(0.012, abs=1e-9)  # simulated time, exactly a cycle
    assert clock.now_s() >= times[-1]
    assert z[1] == 0.0  # commanded at the end of cycle 0, it moves the drives from cycle 1
    assert z[2] > 0.0
    lag_mm = robs[19].commanded[2] - START[2] - z[19]
    assert 0.5 < lag_mm < 3.0  # 41.7 mm/s followed some 30 ms behind
    assert np.all(np.diff(z) >= -1e-12)
    assert z.max() <= 10.0 + 1e-9
    assert z[-1] == pytest.approx(10.0, abs=0.01)
    assert robs[-1].actual[2] - START[2] == pytest.approx(z[len(robs) - 1], abs=1e-4)


def test_absolute_corrections_converge_to_the_commanded_pose(driver):
    samples = []
    config = lockstep(driver, mode=CorrectionMode.ABSOLUTE)
    with FakeRobot(config, on_tcp=lambda t, p: samples.append(p[:3])):
        robs = driver.exchange(40, x=4.0, y=-3.0)
    assert robs[-1].commanded == pytest.approx(START + np.array([4.0, -3.0, 0.0]))
    assert samples[1] == pytest.approx(START)
    assert samples[-1] == pytest.approx(START + np.array([4.0, -3.0, 0.0]), abs=0.01)
    assert robs[-1].actual == pytest.approx(samples[len(robs) - 1], abs=1e-4)


def test_corrections_are_clipped_and_the_monitor_stops_rsi(driver):
    config = lockstep(
        driver,
        mode=CorrectionMode.ABSOLUTE,
        correction_lower=(-5.0, -5.0, -5.0, 0.0, 0.0, 0.0),
        correction_upper=(5.0, 5.0, 5.0, 0.0, 0.0, 0.0),
        monitor_max=(8.0, 8.0, 8.0, 5.0, 5.0, 5.0),
    )
    robs, status, robot = run_pattern(driver, config, [2.0, 4.0, 6.0, 8.0, 9.0, 0.0])
    assert [r.commanded[2] - START[2] for r in robs] == pytest.approx([0, 2, 4, 5, 5])
    assert status.fault is not None
    assert status.fault.cause is StopCause.MONITOR
    assert status.fault.message == (
        "KSS29002 Signal flow (running): Object POSCORRMON1 returns error "
        "Z correction 9.000 mm exceeds 8.000 mm"
    )
    assert status.fault.message in robot.pendant


def test_relative_increments_past_the_limit_are_clipped_until_the_monitor_trips(driver):
    config = lockstep(
        driver,
        correction_upper=(5.0, 5.0, 5.0, 0.0, 0.0, 0.0),
        monitor_max=(8.0, 8.0, 8.0, 5.0, 5.0, 5.0),
    )
    robs, status, _ = run_pattern(driver, config, [2.0] * 6)
    assert [r.commanded[2] - START[2] for r in robs] == pytest.approx([0, 2, 4, 5, 5])
    assert status.fault is not None
    assert status.fault.cause is StopCause.MONITOR


def test_orientation_stays_fixed_by_zero_rotation_limits(driver):
    with FakeRobot(lockstep(driver, mode=CorrectionMode.ABSOLUTE)) as robot:
        driver.exchange(3, a=2.0)
        assert robot.status().commanded_pose[3] == 180.0


def test_a_corrections_turn_the_tcp_about_z_when_the_limits_allow(driver):
    samples = []
    config = lockstep(
        driver,
        correction_lower=(-200.0, -200.0, -200.0, -10.0, 0.0, 0.0),
        correction_upper=(200.0, 200.0, 200.0, 10.0, 0.0, 0.0),
    )
    with FakeRobot(config, on_tcp=lambda t, p: samples.append(p)) as robot:
        driver.exchange(30, a=0.1)  # 8.3 deg/s
        driver.exchange(20)
        status = robot.status()
    a = np.array([p[3] for p in samples])
    assert status.commanded_pose[3] == pytest.approx(183.0)
    assert a[0] == 180.0
    assert np.all(np.diff(a) >= -1e-12)
    assert a[-1] == pytest.approx(183.0, abs=0.01)  # the callback gets the whole pose
    assert all(p[4:] == pytest.approx([0.0, 180.0]) for p in samples)


@pytest.mark.parametrize(("cycle_s", "step_mm"), [(0.012, 6.5), (0.004, 2.5)])
def test_a_step_over_the_speed_limit_faults_like_command_velocity(driver, cycle_s, step_mm):
    config = lockstep(driver, cycle_s=cycle_s)  # 500 mm/s: 6 mm at 12 ms, 2 mm at 4 ms
    fine, _, _ = run_pattern(driver, lockstep(driver, cycle_s=cycle_s), [step_mm - 0.6] * 2)
    assert fine[-1].commanded[2] - START[2] == pytest.approx(2 * (step_mm - 0.6))
    _, status, robot = run_pattern(driver, config, [1.0, step_mm, 0.0])
    assert status.fault is not None
    assert status.fault.message == "Command velocity A3"
    assert status.commanded_pose[2] - START[2] == pytest.approx(1.0)
    assert robot.pendant[-2:] == [
        "Command velocity A3",
        "Stop by $CORRECTION function (reset or block selection required)",
    ]


# --- ends of a run -------------------------------------------------------------------------


def test_the_stop_element_ends_the_run_without_a_fault(driver):
    with FakeRobot(lockstep(driver)) as robot:
        driver.exchange(3, z=0.1)
        driver.answer(driver.receive(), z=5.0, stop=True)
        status = ended(robot)
        assert driver.nothing_within(0.05)
    assert status.state is RsiState.STOPPED
    assert status.fault is None
    assert status.ended is not None
    assert status.ended.cause is StopCause.STOP_ELEMENT
    assert status.commanded_pose[2] - START[2] == pytest.approx(0.3)  # the last one not applied


def test_stop_0_is_no_stop(driver):
    with FakeRobot(lockstep(driver)) as robot:
        driver.answer(driver.receive(), stop=False)
        driver.receive()
        assert robot.state is RsiState.RUNNING


def test_stop_close_and_injected_faults_from_outside(driver):
    robot = FakeRobot(lockstep(driver)).start()
    driver.exchange(2)
    robot.inject_fault("KSS00001 Emergency stop")
    status = ended(robot)
    assert status.fault is not None
    assert status.fault.cause is StopCause.EXTERNAL
    assert robot.pendant[-1] == "KSS00001 Emergency stop"
    robot.close()
    robot.close()
    with pytest.raises(RuntimeError, match="closed"):
        robot.start()


def test_a_failing_tcp_callback_faults_the_run_and_is_raised_by_wait(driver):
    def on_tcp(t, tcp):
        if t > 0.02:
            raise ZeroDivisionError("plant exploded")

    with FakeRobot(lockstep(driver), on_tcp=on_tcp) as robot:
        driver.exchange(2)
        with pytest.raises(ZeroDivisionError):
            robot.wait(5.0)
    assert robot.fault is not None
    assert robot.fault.cause is StopCause.ERROR


def test_the_rsi2_empty_first_frame_needs_no_answer(driver):
    config = lockstep(driver, empty_first_frame=True, answer_timeout_s=0.05)
    with FakeRobot(config) as robot:
        first = driver.receive()  # not answered, as drivers that skip it do
        second = driver.receive()
        driver.answer(second)
        third = driver.receive()
        stats = robot.status().stats
    assert first.data == b'<Rob Type="KUKA"><IPOC>4208236</IPOC></Rob>'
    assert (second.ipoc, second.delay, third.delay) == ("4208237", 0, 0)
    assert stats.late == 0


def test_only_send_expects_no_answers(driver):
    with FakeRobot(lockstep(driver, only_send=True, timeout=5), max_cycles=20) as robot:
        robs = [driver.receive() for _ in range(20)]
        status = ended(robot)
    assert {r.delay for r in robs} == {0}
    assert status.state is RsiState.STOPPED


async def test_an_asyncio_driver_answering_in_datagram_received(driver):
    class Answer(asyncio.DatagramProtocol):
        def connection_made(self, transport):
            self.transport = transport

        def datagram_received(self, data, addr):
            ipoc = ipoc_of(data)
            reply = f'<Sen Type="ImFree"><RKorr X="0" Y="0" Z="0.1"/><IPOC>{ipoc}</IPOC></Sen>'
            self.transport.sendto(reply.encode(), addr)

    loop = asyncio.get_running_loop()
    transport, _ = await loop.create_datagram_endpoint(Answer, local_addr=("127.0.0.1", 0))
    try:
        port = transport.get_extra_info("sockname")[1]
        config = RobotConfig(address=("127.0.0.1", port), time_mode=TimeMode.LOCKSTEP)
        async with FakeRobot(config, max_cycles=50) as robot:
            assert await asyncio.to_thread(robot.wait, 5.0)
    finally:
        transport.close()
    status = robot.status()
    assert status.stats.answers == 50
    assert status.stats.late == 0
    assert status.commanded_pose[2] - START[2] == pytest.approx(5.0)


# --- fault injection on the robot's sends --------------------------------------------------


def fault_run(
    driver: HandDriver, *faults: SendFault, cycles: int = 8, **changes: Any
) -> tuple[list[int], list[int | None], RobotStatus]:
    """Answer everything that arrives for ``cycles`` datagrams; the IPOC offsets seen."""
    config = lockstep(driver, faults=faults, answer_timeout_s=0.05, **changes)
    with FakeRobot(config) as robot:
        robs = driver.exchange(cycles)
        status = robot.status()
    return [int(r.ipoc) - 4208236 for r in robs], [r.delay for r in robs], status


def test_drop_loses_a_cycles_datagram(driver):
    seen, delays, status = fault_run(driver, SendFault(SendFaultKind.DROP, 2, 2))
    assert seen == [0, 1, 4, 5, 6, 7, 8, 9]
    assert delays[2] == 2
    assert status.stats.late_by_reason == {LateReason.MISSING: 2}


def test_delay_past_the_cycle_makes_the_answer_stale(driver):
    late = SendFault(SendFaultKind.DELAY, 2, amount_s=0.030)  # leaves in cycle 4, after it
    seen, delays, status = fault_run(driver, late)
    assert seen[:6] == [0, 1, 3, 4, 2, 5]
    assert delays[2] == 1
    assert status.stats.stale == 1
    assert status.stats.late == 1


def test_delay_within_the_cycle_is_still_in_time(driver):
    _, delays, status = fault_run(driver, SendFault(SendFaultKind.DELAY, 2, amount_s=0.005))
    assert set(delays) == {0}
    assert status.stats.late == 0


def test_duplicate_is_sent_twice_and_the_second_answer_ignored(driver):
    seen, delays, status = fault_run(driver, SendFault(SendFaultKind.DUPLICATE, 2))
    assert seen[:5] == [0, 1, 2, 2, 3]
    assert set(delays) == {0}
    assert status.stats.extra + status.stats.stale == 1
    assert status.stats.late == 0


def test_reorder_sends_a_datagram_after_the_next_one(driver):
    seen, delays, status = fault_run(driver, SendFault(SendFaultKind.REORDER, 2))
    assert seen[:5] == [0, 1, 3, 2, 4]
    assert delays[2] == 1  # cycle 2's datagram left after its cycle: its answer is late
    assert status.stats.stale == 1


def test_jitter_within_the_cycle_is_still_in_time(driver):
    jitter = SendFault(SendFaultKind.JITTER, 0, None, amount_s=0.004)
    seen, delays, _ = fault_run(driver, jitter, cycles=20)
    assert seen == list(range(20))
    assert set(delays) == {0}


def test_a_short_silence_is_survived_and_a_long_one_times_out(driver):
    seen, delays, status = fault_run(driver, SendFault(SendFaultKind.SILENCE, 3, 4), timeout=5)
    assert seen[:4] == [0, 1, 2, 7]
    assert delays[3] == 4
    assert status.state is RsiState.RUNNING
    config = lockstep(driver, faults=(SendFault(SendFaultKind.SILENCE, 3, None),), timeout=5)
    with FakeRobot(config) as robot:
        driver.exchange(3)
        status = ended(robot)
    assert status.fault is not None
    assert status.fault.message == TIMEOUT_RSI
    assert status.stats.cycles == 8


# --- paced on the wall clock (no timing assertions beyond loose sanity bounds) -------------


def test_paced_the_robot_sends_every_cycle_when_nobody_answers(driver):
    config = RobotConfig(address=("127.0.0.1", driver.port), cycle_s=0.004, timeout=25)
    with FakeRobot(config) as robot:
        robs, arrivals = [], []
        for _ in range(25):
            robs.append(driver.receive())
            arrivals.append(time.monotonic())
        status = ended(robot)
    assert [r.delay for r in robs] == list(range(25))
    assert [int(r.ipoc) for r in robs] == list(range(4208236, 4208261))
    assert arrivals[-1] - arrivals[0] >= 0.9 * 24 * 0.004  # paced, not a burst
    assert status.fault is not None
    assert status.fault.cause is StopCause.TIMEOUT


def test_paced_answers_move_the_robot(driver):
    stop = threading.Event()

    def answer_all():
        while not stop.is_set():
            try:
                rob = driver.receive()
            except TimeoutError:
                continue
            driver.answer(rob, z=0.05)

    driver.sock.settimeout(0.05)
    answering = threading.Thread(target=answer_all, name="hand driver")
    jitter = SendFault(SendFaultKind.JITTER, 0, None, amount_s=0.002)
    config = RobotConfig(address=("127.0.0.1", driver.port), faults=(jitter,), holdon_default=False)
    answering.start()
    try:
        with FakeRobot(config, max_cycles=40) as robot:
            status = ended(robot)
    finally:
        stop.set()
        answering.join()
    assert status.stats.cycles == 40
    assert status.stats.late <= 10  # loose: the machine is shared
    assert status.commanded_pose[2] - START[2] == pytest.approx(0.05 * status.stats.answers)
    assert status.actual_pose[2] > START[2]


def test_paced_refuses_a_simulated_clock():
    with pytest.raises(ValueError, match="wall-clock"):
        FakeRobot(RobotConfig(), clock=SimulatedClock())
