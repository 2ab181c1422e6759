"""The RSI endpoint over real UDP on 127.0.0.1: against the fake controller, and a robot by hand.

The fake (``fakes.robot.FakeRobot``) runs in a thread: LOCKSTEP (simulated time, each cycle
ends when its answer came) where the test is about what the robot does with the corrections,
PACED on the wall clock where it is about timing and faults. The hand robot is a plain socket
on this test's event loop that writes what the public simulators write (``TYPE``, ``" />"``,
Python float repr, IPOC step 1), so it shares no code with the fake or the codec.
"""

from __future__ import annotations

import asyncio
import math
import socket
import sys
import time
import typing
from collections.abc import Sequence

import pytest

from dlod.config import load_section
from dlod.drivers.kuka_rsi import (
    Corrector,
    EventKind,
    RobState,
    RsiConfig,
    RsiEndpoint,
    RsiEvent,
)
from dlod.errors import ConfigError, DeviceError, DeviceTimeoutError, LinkLostError
from fakes.robot import (
    CorrectionMode,
    FakeRobot,
    LateReason,
    RobotConfig,
    RobotStatus,
    RobStyle,
    RsiState,
    StopCause,
    TimeMode,
    parse_send_faults,
)

pytestmark = pytest.mark.usefixtures("no_leaks")

START = (445.0, 0.0, 890.0, 180.0, 0.0, 180.0)
HOME = (0.0, -90.0, 90.0, 0.0, 90.0, 0.0)
EXAMPLE = "examples/robot.toml"
SCHEDULING_SLACK = 3
"""Late cycles a loaded 2-core test machine may cause in a wall-clock test (pauses of the
fake's thread in this process); bench/rsi_bench.py measures the deadline on its own."""


def config(**changes: object) -> RsiConfig:
    base: dict[str, object] = {
        "listen_host": "127.0.0.1",
        "listen_port": 0,
        "cycle_ms": 4.0,
        "link_lost_s": 0.5,  # a loaded machine may pause the fake's thread for 100 ms and more
    }
    return RsiConfig.model_validate(base | changes)


class Recorder:
    """Collects the endpoint's events."""

    def __init__(self) -> None:
        self.events: list[RsiEvent] = []

    def __call__(self, event: RsiEvent) -> None:
        self.events.append(event)

    def kinds(self) -> list[EventKind]:
        return [EventKind(e.kind) for e in self.events]

    def attach(self, endpoint: RsiEndpoint) -> RsiEndpoint:
        endpoint.add_event_listener(self)  # type: ignore[arg-type]  # it sends RsiEvents only
        return endpoint


def fake(port: int, cycles: int, **changes: object) -> FakeRobot:
    settings: dict[str, object] = {"address": ("127.0.0.1", port), "cycle_s": 0.004}
    return FakeRobot(RobotConfig(**(settings | changes)), max_cycles=cycles)  # type: ignore[arg-type]


def lockstep(port: int, cycles: int, **changes: object) -> FakeRobot:
    return fake(port, cycles, time_mode=TimeMode.LOCKSTEP, **changes)


async def finish(robot: FakeRobot, timeout_s: float = 20.0) -> RobotStatus:
    """Wait for the robot's run to end without blocking the loop; close it."""
    await until(lambda: robot.wait(0), timeout_s)
    robot.close()
    return robot.status()


async def until(condition, timeout_s: float = 5.0) -> None:
    """Poll ``condition`` until it holds; fail the test after ``timeout_s``."""
    for _ in range(int(timeout_s / 0.01)):
        if condition():
            return
        await asyncio.sleep(0.01)
    raise AssertionError(f"not within {timeout_s} s: {condition}")


async def run(
    endpoint_config: RsiConfig,
    cycles: int,
    command=None,
    robot_factory=lockstep,
    **robot_changes: object,
) -> tuple[RobotStatus, RsiEndpoint, Recorder]:
    recorder = Recorder()
    async with recorder.attach(RsiEndpoint(endpoint_config, command)) as endpoint:
        robot = robot_factory(endpoint.local_address[1], cycles, **robot_changes)
        robot.start()
        status = await finish(robot)
    return status, endpoint, recorder


def ended_by_max_cycles(status: RobotStatus) -> bool:
    return status.ended is not None and status.ended.cause is StopCause.OPERATOR


# -- against the fake controller -------------------------------------------------------------


async def test_holds_still_at_4ms_on_the_wall_clock_late_answers_within_scheduling_slack():
    status, endpoint, _ = await run(config(), 250, robot_factory=fake)
    assert ended_by_max_cycles(status), status.ended
    # zero late is bench/rsi_bench.py's claim; a shared CI machine pauses the fake's thread too
    assert status.stats.late <= status.stats.overruns + SCHEDULING_SLACK
    assert status.commanded_pose == START
    stats = endpoint.stats()
    assert stats.received == 250
    assert stats.answered + stats.superseded + stats.stale == 250  # a late pair: newest only
    assert stats.answered >= 250 - status.stats.overruns - status.stats.late
    assert stats.late <= status.stats.late  # Delay D growth, seen one cycle later
    assert stats.latency.p50_s < 0.002  # bench/rsi_bench.py measures the tail
    assert stats.interval.p50_s == pytest.approx(0.004, abs=0.001)


async def test_relative_increments_move_the_robot():
    status, endpoint, _ = await run(config(), 100, lambda state: (0.1, 0, -0.05, 0, 0, 0))
    assert status.stats.answers == 100
    assert status.commanded_pose[0] == pytest.approx(445.0 + 10.0)
    assert status.commanded_pose[2] == pytest.approx(890.0 - 5.0)
    assert endpoint.total_correction[0] == pytest.approx(10.0)


async def test_absolute_mode_starts_at_zero_and_a_stall_repeats_the_last_value():
    asked: list[str] = []

    def command(state: RobState) -> Sequence[float] | None:
        asked.append(state.ipoc)
        if len(asked) > 20:
            return None  # the control layer stalls
        return (0.1 * len(asked), 0, 0, 0, 0, 0)

    status, endpoint, _ = await run(
        config(mode="absolute"), 60, command, mode=CorrectionMode.ABSOLUTE
    )
    assert status.stats.answers == 60
    assert status.commanded_pose[0] == pytest.approx(445.0 + 2.0)  # held, never back to 445
    assert status.state is RsiState.STOPPED
    assert status.fault is None
    assert endpoint.reference == START
    assert asked[0] == "4208237"  # the first packet is answered with 0, without asking


async def test_step_and_total_limits_clamp_and_report():
    status, endpoint, recorder = await run(
        config(max_step_mm=0.5, max_total_mm=3.0), 40, lambda state: (50.0, 0, 0, 0, 0, 0)
    )
    assert status.fault is None  # no "Command velocity", no monitor stop
    assert status.commanded_pose[0] == pytest.approx(448.0)
    assert endpoint.stats().clamps == 40
    clamp = next(e for e in recorder.events if e.kind is EventKind.CLAMPED)
    assert "step" in clamp.message


async def test_workspace_box_stops_the_tcp_at_its_wall():
    box = {"workspace_min_mm": (0.0, -10.0, 800.0), "workspace_max_mm": (446.0, 10.0, 900.0)}
    status, _, recorder = await run(config(**box), 30, lambda state: (0.2, 0, 0, 0, 0, 0))
    assert status.commanded_pose[0] == pytest.approx(446.0)
    assert EventKind.CLAMPED in recorder.kinds()


async def test_nan_and_failing_commands_hold_still_and_are_reported():
    calls = 0

    def command(state: RobState) -> Sequence[float] | None:
        nonlocal calls
        calls += 1
        if calls % 3 == 0:
            return (math.nan, 0, 0, 0, 0, 0)
        if calls % 3 == 1:
            raise RuntimeError("trajectory not ready")
        return (0.1, 0, 0, 0, 0, 0, 0)  # seven values

    status, endpoint, recorder = await run(config(), 30, command)
    assert status.fault is None
    assert status.stats.answers == 30
    assert status.commanded_pose == START
    stats = endpoint.stats()
    assert stats.not_finite == 10
    assert stats.command_errors == 20
    assert {EventKind.NOT_FINITE, EventKind.COMMAND_FAILED} <= set(recorder.kinds())


async def test_stop_sends_the_stop_element_and_the_robot_ends_the_correction():
    endpoint_ref: list[RsiEndpoint] = []

    def command(state: RobState) -> Sequence[float] | None:
        if int(state.ipoc) >= 4208236 + 20:
            endpoint_ref[0].stop()
        return (0.1, 0, 0, 0, 0, 0)

    recorder = Recorder()
    async with recorder.attach(RsiEndpoint(config(), command)) as endpoint:
        endpoint_ref.append(endpoint)
        robot = lockstep(endpoint.local_address[1], 200)
        robot.start()
        status = await finish(robot)
    assert status.state is RsiState.STOPPED
    assert status.ended is not None
    assert status.ended.cause is StopCause.STOP_ELEMENT
    assert status.cycle == 21
    assert EventKind.STOP in recorder.kinds()


async def test_closing_while_the_robot_runs_answers_stop_first():
    async with RsiEndpoint(config(cycle_ms=12.0)) as endpoint:
        robot = fake(endpoint.local_address[1], 1000, cycle_s=0.012)
        robot.start()
        await endpoint.wait_link_up(2.0)
    status = await finish(robot)
    assert status.ended is not None
    assert status.ended.cause is StopCause.STOP_ELEMENT
    assert status.ended.cycle < 10


@pytest.mark.parametrize(
    ("spec", "late_at_most"),
    [
        ("drop@20:5", 5),
        ("delay=6@20:3", 6),
        ("duplicate@10:20", 0),
        ("reorder@20:3", 6),
        ("jitter=2@0:*", 2),
        ("silence@20:10", 10),
    ],
)
async def test_faults_are_reported_and_answers_stay_in_time(spec, late_at_most):
    status, endpoint, _ = await run(
        config(cycle_ms=12.0, link_lost_s=0.5),
        100,
        robot_factory=fake,
        cycle_s=0.012,
        faults=parse_send_faults(spec),
    )
    assert ended_by_max_cycles(status), status.ended
    slack = status.stats.overruns + SCHEDULING_SLACK
    assert status.stats.late <= late_at_most + slack, status.stats
    assert status.stats.late_by_reason.get(LateReason.WRONG_IPOC, 0) <= late_at_most + slack
    stats = endpoint.stats()
    assert stats.answered >= 100 - late_at_most - slack - 1
    assert stats.link_losses == 0
    if spec.startswith("duplicate"):
        assert stats.stale + stats.superseded >= 20
    if spec.startswith(("drop", "silence")):
        assert stats.late >= late_at_most  # the injected late cycles, seen in Delay D


async def test_a_silent_robot_is_declared_lost_and_found_again():
    recorder = Recorder()
    # 80 cycles of 12 ms (< Timeout 100) of silence against link_lost_s 0.3: a pause of the
    # fake's thread of that length on a loaded machine is rare, but would be one loss more
    endpoint_config = config(cycle_ms=12.0, link_lost_s=0.3)
    async with recorder.attach(RsiEndpoint(endpoint_config)) as endpoint:
        robot = fake(
            endpoint.local_address[1], 150, cycle_s=0.012, faults=parse_send_faults("silence@25:80")
        )
        robot.start()
        await endpoint.wait_link_up(2.0)
        await until(lambda: endpoint.stats().link_losses)
        lost_ipoc = endpoint.latest.ipoc_number if endpoint.latest else 0
        with pytest.raises(LinkLostError, match=r"newest is .* ms old") as lost:
            endpoint.fresh()
        assert lost.value.silence_s is not None
        assert lost.value.silence_s > 0.3
        await endpoint.wait_link_up(2.0)
        assert endpoint.fresh().ipoc_number > lost_ipoc
        status = await finish(robot)
        await until(lambda: not endpoint.link_up)
    assert status.fault is None
    losses = recorder.kinds().count(EventKind.LINK_LOST)
    assert losses >= 2  # the silence and the end; each loss is found again but the last
    assert recorder.kinds().count(EventKind.LINK_UP) == losses


@pytest.mark.parametrize(
    "formatting",
    [
        {"rob_style": RobStyle.SIMULATOR, "ipoc_step": 1},
        {"empty_first_frame": True, "ipoc_step": 4, "ipoc_digits": 10, "precision": 6},
    ],
)
async def test_every_formatting_of_the_fake_is_answered(formatting):
    status, endpoint, _ = await run(config(), 50, lambda state: (0.1, 0, 0, 0, 0, 0), **formatting)
    moved = 49 if formatting.get("empty_first_frame") else 50  # the first frame: no pose
    assert status.stats.answers == moved  # the fake does not judge the RSI 2 first frame
    assert status.stats.late == 0
    assert status.commanded_pose[0] == pytest.approx(445.0 + 0.1 * moved)
    assert endpoint.stats().empty_frames == (1 if formatting.get("empty_first_frame") else 0)


async def test_absolute_mode_survives_dropped_packets_with_holdon():
    # kuka_experimental PR #119: absolute corrections must never fall back to 0
    ramp = lambda state: (min(0.05 * (state.ipoc_number - 4208236), 3.0), 0, 0, 0, 0, 0)  # noqa: E731
    status, endpoint, _ = await run(
        config(mode="absolute", cycle_ms=12.0),
        120,
        ramp,
        robot_factory=fake,
        cycle_s=0.012,
        mode=CorrectionMode.ABSOLUTE,
        faults=parse_send_faults("drop@30:5"),
    )
    assert ended_by_max_cycles(status), status.ended
    assert status.commanded_pose[0] == pytest.approx(448.0)
    assert endpoint.stats().late >= 5


async def test_against_the_whole_fake_cell_in_another_process():
    async with RsiEndpoint(config(cycle_ms=12.0, link_lost_s=0.5)) as endpoint:
        endpoint.command = lambda state: (0.0, 0.0, -0.01, 0.0, 0.0, 0.0)
        cell = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "fakes.cell", "--scenario", "end-onto-face",
            "--rsi", f"127.0.0.1:{endpoint.local_address[1]}", "--can", "socketcand:127.0.0.1:0",
            "--camera-port", "0", "--seconds", "2",
            stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE,
        )  # fmt: skip
        out, err = await asyncio.wait_for(cell.communicate(), 120)
        stats = endpoint.stats()
        moved_mm = endpoint.total_correction[2]
    assert cell.returncode == 0, err.decode()
    assert f"rsi: robot sends to 127.0.0.1:{endpoint.local_address[1]}" in out.decode()
    assert stats.answered >= 100
    assert (stats.malformed, stats.foreign, stats.link_losses) == (0, 0, 0)
    assert stats.late <= stats.answered // 20  # the cell shares its core with the physics
    assert moved_mm == pytest.approx(-0.01 * stats.answered)


# -- security --------------------------------------------------------------------------------


def intruder_rob(ipoc: int) -> bytes:
    return f'<Rob Type="KUKA"><Delay D="0"/><IPOC>{ipoc}</IPOC></Rob>'.encode()


async def test_only_the_configured_robot_is_answered():
    loop = asyncio.get_running_loop()
    recorder = Recorder()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as intruder:
        intruder.bind(("127.0.0.2", 0))
        intruder.setblocking(False)
        async with recorder.attach(RsiEndpoint(config(robot_host="127.0.0.1"))) as endpoint:
            target = endpoint.local_address
            for ipoc in range(20):
                intruder.sendto(intruder_rob(ipoc), target)
            robot = lockstep(target[1], 100)
            robot.start()
            status = await finish(robot)
            with pytest.raises(TimeoutError):
                await asyncio.wait_for(loop.sock_recvfrom(intruder, 2048), 0.1)
    assert status.stats.answers == 100
    assert endpoint.stats().foreign == 20
    assert recorder.kinds().count(EventKind.FOREIGN) == 1


async def test_without_a_configured_robot_the_first_sender_holds_the_lock_until_lost():
    loop = asyncio.get_running_loop()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as intruder:
        intruder.bind(("127.0.0.2", 0))
        intruder.setblocking(False)
        async with RsiEndpoint(config(link_lost_s=0.3)) as endpoint:
            target = endpoint.local_address
            robot = fake(target[1], 100)
            robot.start()
            await endpoint.wait_link_up(2.0)
            intruder.sendto(intruder_rob(1), target)
            status = await finish(robot)
            assert endpoint.stats().foreign == 1
            assert status.stats.late <= status.stats.overruns + SCHEDULING_SLACK
            await until(lambda: not endpoint.link_up)
            intruder.sendto(intruder_rob(2), target)  # the lock was released with the link
            reply, _ = await asyncio.wait_for(loop.sock_recvfrom(intruder, 2048), 1.0)
            assert endpoint.robot_address == intruder.getsockname()
    assert reply.endswith(b"<IPOC>2</IPOC></Sen>")


# -- a robot written here, in the public simulators' formatting ------------------------------


class SimulatorRobot:
    """The ROS simulators' side: ``TYPE``, ``" />"``, float repr, IPOC step 1, act = start + AK."""

    def __init__(self, target: tuple[str, int]) -> None:
        self.target = target
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.ipoc = 0
        self.axes = list(HOME)

    def rob(self, ipoc: int | None = None, empty: bool = False) -> bytes:
        ipoc = self.ipoc if ipoc is None else ipoc
        if empty:
            return f'<Rob TYPE="KUKA"><IPOC>{ipoc}</IPOC></Rob>'.encode()
        act = " ".join(f'A{i + 1}="{a!r}"' for i, a in enumerate(self.axes))
        start = " ".join(f'A{i + 1}="{a!r}"' for i, a in enumerate(HOME))
        return (
            f'<Rob TYPE="KUKA"><RIst X="0.0" Y="0.0" Z="0.0" A="0.0" B="0.0" C="0.0" />'
            f'<RSol X="0.0" Y="0.0" Z="0.0" A="0.0" B="0.0" C="0.0" /><AIPos {act} />'
            f'<ASPos {start} /><Delay D="0" /><IPOC>{ipoc}</IPOC></Rob>'
        ).encode()

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.target)

    async def receive(self, timeout_s: float = 1.0) -> bytes:
        loop = asyncio.get_running_loop()
        data, _ = await asyncio.wait_for(loop.sock_recvfrom(self.sock, 2048), timeout_s)
        return data

    async def cycle(self, empty: bool = False) -> bytes:
        self.send(self.rob(empty=empty))
        reply = await self.receive()
        assert reply.endswith(f"<IPOC>{self.ipoc}</IPOC></Sen>".encode()), reply
        if b"<AK " in reply:
            values = [float(v) for v in _attr_values(reply, "AK")]
            self.axes = [s + v for s, v in zip(HOME, values, strict=True)]
        self.ipoc += 1
        return reply

    def close(self) -> None:
        self.sock.close()


def _attr_values(reply: bytes, tag: str) -> list[str]:
    start = reply.index(f"<{tag} ".encode())
    element = reply[start : reply.index(b"/>", start)].decode()
    return [part.split('"')[1] for part in element.split()[1:]]


AK_ABSOLUTE = {"mode": "absolute", "correction": "axes", "correction_tag": "AK", "stop_tag": None}


async def test_simulator_formatting_absolute_axis_corrections():
    ramp = lambda state: (0.01 * (state.ipoc_number - 1), 0, 0, 0, 0, 0)  # noqa: E731
    async with RsiEndpoint(config(**AK_ABSOLUTE), ramp) as endpoint:
        robot = SimulatorRobot(endpoint.local_address)
        try:
            first = await robot.cycle(empty=True)  # RSI 2: IPOC only, answered with zeros
            for _ in range(50):
                reply = await robot.cycle()
        finally:
            robot.close()
    assert first.startswith(b'<Sen Type="ImFree"><EStr>dlod</EStr><AK A1="0.000000"')
    assert b"Stop" not in reply
    assert robot.axes[0] == pytest.approx(0.49)
    assert endpoint.reference == HOME
    assert endpoint.stats().empty_frames == 1


async def test_only_the_newest_of_queued_datagrams_is_answered():
    async with RsiEndpoint(config()) as endpoint:
        robot = SimulatorRobot(endpoint.local_address)
        try:
            for ipoc in (100, 102, 101):  # queued before the loop runs; 101 came late
                robot.send(robot.rob(ipoc))
            reply = await robot.receive()
            with pytest.raises(TimeoutError):
                await robot.receive(0.1)
        finally:
            robot.close()
    assert reply.endswith(b"<IPOC>102</IPOC></Sen>")
    assert endpoint.stats().superseded == 2


async def test_duplicates_garbage_and_oversize_datagrams_are_not_answered():
    recorder = Recorder()
    async with recorder.attach(RsiEndpoint(config())) as endpoint:
        robot = SimulatorRobot(endpoint.local_address)
        try:
            await robot.cycle()
            robot.send(robot.rob(0))  # a duplicate of the cycle just answered
            robot.send(b"<Rob><IPOC>1</IPOC>")
            robot.send(b"<Rob>" + b" " * 9000 + b"</Rob>")
            with pytest.raises(TimeoutError):
                await robot.receive(0.1)
            await robot.cycle()
        finally:
            robot.close()
    stats = endpoint.stats()
    assert (stats.stale, stats.malformed, stats.answered) == (1, 2, 2)
    assert recorder.kinds().count(EventKind.MALFORMED) == 2


async def test_garbage_from_the_robot_does_not_keep_the_link_up():
    async with RsiEndpoint(config(link_lost_s=0.2)) as endpoint:
        robot = SimulatorRobot(endpoint.local_address)
        try:
            await robot.cycle()
            await robot.cycle()
            for _ in range(50):  # 0.5 s of datagrams that are not a <Rob>
                robot.send(b"<Rob><IPOC>9</IPOC>")
                await asyncio.sleep(0.01)
            lost = endpoint.stats()
            robot.ipoc = 0  # the new run may start from any IPOC
            await robot.cycle()
        finally:
            robot.close()
    assert (lost.link_losses, lost.link_up, lost.received, lost.malformed) == (1, False, 2, 50)
    assert endpoint.stats().answered == 3


async def test_stale_copies_from_the_robot_do_not_keep_the_link_up():
    async with RsiEndpoint(config(link_lost_s=0.2)) as endpoint:
        robot = SimulatorRobot(endpoint.local_address)
        try:
            await robot.cycle()
            await robot.cycle()
            for _ in range(50):  # 0.5 s of copies of the first cycle
                robot.send(robot.rob(0))
                await asyncio.sleep(0.01)
            stats = endpoint.stats()
        finally:
            robot.close()
    assert stats.link_losses >= 1  # after a loss, the next copy starts a run (and is answered)
    assert stats.answered == 2 + stats.link_losses - (not stats.link_up)
    assert stats.received == 52
    assert stats.stale == 52 - stats.answered


async def test_a_bug_in_the_packet_path_is_counted_and_the_next_packet_answered(caplog):
    async with RsiEndpoint(config()) as endpoint:
        robot = SimulatorRobot(endpoint.local_address)
        good_format = endpoint._format
        endpoint._format = None  # type: ignore[assignment]
        try:
            robot.send(robot.rob())
            with pytest.raises(TimeoutError):
                await robot.receive(0.1)
            endpoint._format = good_format
            robot.ipoc += 1
            await robot.cycle()
        finally:
            robot.close()
    assert endpoint.stats().internal_errors == 1
    assert "handling a datagram failed" in caplog.text


async def test_stop_holds_still_until_resumed():
    async with RsiEndpoint(config(), lambda state: (0.1, 0, 0, 0, 0, 0)) as endpoint:
        robot = SimulatorRobot(endpoint.local_address)
        try:
            moving = await robot.cycle()
            endpoint.stop()
            stopped = await robot.cycle()
            endpoint.resume()
            resumed = await robot.cycle()
        finally:
            robot.close()
    assert b'X="0.100000"' in moving
    assert b"<Stop>0</Stop>" in moving
    assert b'X="0.000000"' in stopped
    assert b"<Stop>1</Stop>" in stopped
    assert b'X="0.100000"' in resumed
    assert b"<Stop>0</Stop>" in resumed


async def test_a_generator_command_is_still_answered_on_the_wire():
    generator: typing.Any = lambda state: (0.1 for _ in range(6))  # noqa: E731
    async with RsiEndpoint(config(), generator) as endpoint:
        robot = SimulatorRobot(endpoint.local_address)
        try:
            replies = [await robot.cycle() for _ in range(3)]  # each cycle answered
        finally:
            robot.close()
    assert all(b'X="0.100000"' in reply for reply in replies)  # taken once, as six floats
    assert endpoint.stats().command_errors == 0
    assert endpoint.stats().internal_errors == 0


async def test_a_slow_command_is_counted_and_reported():
    def slow(state: RobState) -> Sequence[float]:
        time.sleep(0.003)
        return (0, 0, 0, 0, 0, 0)

    recorder = Recorder()
    async with recorder.attach(RsiEndpoint(config(reply_warn_ms=1.0), slow)) as endpoint:
        robot = SimulatorRobot(endpoint.local_address)
        try:
            await robot.cycle()
        finally:
            robot.close()
    assert endpoint.stats().slow_replies == 1
    assert EventKind.SLOW_REPLY in recorder.kinds()


def _x(reply: bytes) -> float:
    return float(reply.split(b' X="')[1].split(b'"')[0])


async def test_a_late_duplicate_in_absolute_mode_is_stale_not_a_restart():
    # a copy of IPOC 5 arriving 30 ms (> 4 cycles) late once restarted the run: X jumped to 0
    ramp = lambda state: (min(0.5 * state.ipoc_number, 3.0), 0, 0, 0, 0, 0)  # noqa: E731
    recorder = Recorder()
    async with recorder.attach(RsiEndpoint(config(mode="absolute"), ramp)) as endpoint:
        robot = SimulatorRobot(endpoint.local_address)
        try:
            for _ in range(10):
                last = await robot.cycle()
            reference = endpoint.reference
            await asyncio.sleep(0.03)
            robot.send(robot.rob(5))
            with pytest.raises(TimeoutError):
                await robot.receive(0.05)
            after = await robot.cycle()
        finally:
            robot.close()
    assert _x(last) == pytest.approx(3.0)
    assert _x(after) == pytest.approx(3.0)
    assert endpoint.reference == reference
    stats = endpoint.stats()
    assert (stats.stale, stats.link_losses, stats.answered) == (1, 0, 11)
    assert recorder.kinds().count(EventKind.LINK_UP) == 1


async def test_a_late_duplicate_in_relative_mode_does_not_re_arm_max_total():
    move = lambda state: (0.5, 0, 0, 0, 0, 0)  # noqa: E731
    async with RsiEndpoint(config(max_total_mm=1.0), move) as endpoint:
        robot = SimulatorRobot(endpoint.local_address)
        try:
            sent = [_x(await robot.cycle()) for _ in range(5)]
            await asyncio.sleep(0.03)
            robot.send(robot.rob(2))
            with pytest.raises(TimeoutError):
                await robot.receive(0.05)
            sent += [_x(await robot.cycle()) for _ in range(5)]
        finally:
            robot.close()
    assert sum(sent) == pytest.approx(1.0)
    assert endpoint.total_correction[0] == pytest.approx(1.0)
    assert endpoint.stats().stale == 1


async def test_the_first_packet_after_a_silence_starts_a_run_before_the_watchdog_sees_it():
    async with RsiEndpoint(config(link_lost_s=0.1)) as endpoint:
        assert endpoint._watchdog is not None
        endpoint._watchdog.cancel()  # only the packet path can notice the silence now
        robot = SimulatorRobot(endpoint.local_address)
        try:
            robot.ipoc = 100
            await robot.cycle()
            await asyncio.sleep(0.15)
            robot.ipoc = 5  # RSI_ON again: a new IPOC sequence
            await robot.cycle()
        finally:
            robot.close()
    assert endpoint.stats().link_losses == 1
    assert endpoint.stats().stale == 0


async def test_a_genuine_rsi_restart_after_rsi_timeout_starts_a_new_run():
    recorder = Recorder()
    offset = lambda state: (1.0, 0, 0, 0, 0, 0)  # noqa: E731
    endpoint_config = config(mode="absolute", link_lost_s=0.3)
    async with recorder.attach(RsiEndpoint(endpoint_config, offset)) as endpoint:
        port = endpoint.local_address[1]
        first = fake(port, 200, mode=CorrectionMode.ABSOLUTE, timeout=3,
                     faults=parse_send_faults("drop@30:5"))  # fmt: skip
        first.start()
        ended = await finish(first)
        assert ended.fault is not None
        assert ended.fault.cause is StopCause.TIMEOUT
        await asyncio.sleep(1.0)  # RSI_ON again, about a second later: a new IPOC sequence
        moved = (500.0, 0.0, 890.0, 180.0, 0.0, 180.0)
        second = fake(port, 50, mode=CorrectionMode.ABSOLUTE, ipoc_start=1000, start_pose=moved)
        second.start()
        status = await finish(second)
        reference = endpoint.reference
    assert ended_by_max_cycles(status), status.ended
    assert status.commanded_pose[0] == pytest.approx(501.0)
    assert reference == moved
    losses = recorder.kinds().count(EventKind.LINK_LOST)
    assert losses >= 1  # the second of silence (one more if the machine paused a thread)
    assert recorder.kinds().count(EventKind.LINK_UP) == losses + 1


# -- lifecycle and configuration -------------------------------------------------------------


async def test_close_twice_and_a_taken_port():
    endpoint = RsiEndpoint(config())
    await endpoint.open()
    port = endpoint.local_address[1]
    with pytest.raises(DeviceError, match=f"cannot listen on 127.0.0.1:{port}"):
        await RsiEndpoint(config(listen_port=port)).open()
    with pytest.raises(DeviceError, match="opens once"):
        await endpoint.open()  # a second open, while open
    await endpoint.close()
    await endpoint.close()
    with pytest.raises(DeviceError, match="opens once"):
        await endpoint.open()
    with pytest.raises(DeviceError, match="robot: the driver is not open"):
        RsiEndpoint(config()).local_address  # noqa: B018 - the property raises
    with pytest.raises(DeviceTimeoutError):
        async with RsiEndpoint(config()) as silent:
            await silent.wait_link_up(0.05)


def test_the_example_cell_file_loads_and_errors_name_the_key(tmp_path):
    robot = load_section(EXAMPLE, "robot", RsiConfig)
    assert robot.listen_port == 49152
    cell = tmp_path / "cell.toml"
    cell.write_text('[robot]\nlisten_host = "127.0.0.1"\nmax_step_mm = -1\n')
    with pytest.raises(ConfigError, match=r"robot\.max_step_mm"):
        load_section(cell, "robot", RsiConfig)
    cell.write_text("[robot]\nworkspace_min_mm = [0, 0, 0]\n")
    with pytest.raises(ConfigError, match="both"):
        load_section(cell, "robot", RsiConfig)
    cell.write_text('[robot]\nrobot_host = "kuka.local"\n')
    with pytest.raises(ConfigError, match=r"robot\.robot_host"):
        load_section(cell, "robot", RsiConfig)


# -- the corrector alone (pure) --------------------------------------------------------------


def state(ipoc: int = 1, **values: object) -> RobState:
    poses: dict[str, object] = {
        "rist_mm_deg": (1.0, 2.0, 3.0, 0.0, 0.0, 0.0),
        "rsol_mm_deg": (4.0, 5.0, 6.0, 0.0, 0.0, 0.0),
        "aipos_deg": (1.0,) * 6,
        "aspos_deg": (2.0,) * 6,
    }
    return RobState(str(ipoc), **(poses | values))  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("changes", "reference"),
    [
        ({}, (4.0, 5.0, 6.0, 0.0, 0.0, 0.0)),
        ({"absolute_reference": "actual"}, (1.0, 2.0, 3.0, 0.0, 0.0, 0.0)),
        ({"correction": "axes"}, (2.0,) * 6),
        ({"correction": "axes", "absolute_reference": "actual"}, (1.0,) * 6),
    ],
)
def test_absolute_reference_is_the_first_full_packets_setpoint_or_actual(changes, reference):
    corrector = Corrector(config(mode="absolute", **changes))
    assert (
        corrector.reply(
            state(ipoc=1, rist_mm_deg=None, rsol_mm_deg=None, aipos_deg=None, aspos_deg=None), None
        )[0]
        == (0.0,) * 6
    )
    assert corrector.reference is None  # the RSI 2 first frame sets nothing
    sent, _ = corrector.reply(state(), lambda s: (9.0,) * 6)
    assert tuple(sent) == (0.0,) * 6
    assert corrector.reference == reference


def test_relative_stall_sends_zero_absolute_stall_repeats():
    relative, absolute = Corrector(config()), Corrector(config(mode="absolute"))
    for corrector in (relative, absolute):
        corrector.reply(state(), None)
        corrector.reply(state(2), lambda s: (0.3, 0, 0, 0, 0, 0))
    assert relative.reply(state(3), lambda s: None)[0] == [0.0] * 6
    assert absolute.reply(state(3), lambda s: None)[0] == [0.3, 0, 0, 0, 0, 0]
    assert relative.total == pytest.approx([0.3, 0, 0, 0, 0, 0])


@pytest.mark.parametrize(
    "bad",
    [
        lambda s: (0.1 * i for i in range(5)),  # a generator of five
        lambda s: (0.1, "fast", 0, 0, 0, 0),  # not a number
        lambda s: (0.1, None, 0, 0, 0, 0),
        lambda s: 0.5,  # not a sequence
        lambda s: "000000",  # six characters are not six values
        lambda s: iter(lambda: 0.1, None),  # endless
    ],
)
@pytest.mark.parametrize("mode", ["relative", "absolute"])
def test_a_malformed_command_is_an_event_and_the_reply_holds(bad, mode):
    corrector = Corrector(config(mode=mode))
    corrector.reply(state(), None)
    corrector.reply(state(2), lambda s: (0.3, 0, 0, 0, 0, 0))
    sent, events = corrector.reply(state(3), bad)
    held = [0.0] * 6 if mode == "relative" else [0.3, 0, 0, 0, 0, 0]
    assert list(sent) == pytest.approx(held)
    assert [kind for kind, _ in events] == [EventKind.COMMAND_FAILED]
    assert corrector.total == pytest.approx([0.3, 0, 0, 0, 0, 0])


def test_a_command_of_numpy_or_integers_is_taken_as_floats():
    np = pytest.importorskip("numpy")
    corrector = Corrector(config())
    corrector.reply(state(), None)
    sent, events = corrector.reply(state(2), lambda s: np.array([0.25, 0, 0, 0, 0, 0]))
    assert events == []
    assert list(sent) == [0.25, 0.0, 0.0, 0.0, 0.0, 0.0]
    assert all(type(v) is float for v in sent)
    sent, _ = corrector.reply(state(3), lambda s: [0, 0, 0, 0, 0, 0])
    assert all(type(v) is float for v in sent)


BOX = {"workspace_min_mm": (-100.0, -100.0, -100.0), "workspace_max_mm": (10.0, 10.0, 10.0)}


def near(x: float) -> dict[str, object]:
    return {"rist_mm_deg": (x, 2.0, 3.0, 0.0, 0.0, 0.0)}


def test_the_box_also_holds_at_rist_plus_this_cycles_step():
    # start TCP (RSol) X = 4: the correction alone would allow 6 mm more, but the program
    # (not holding still) has moved the robot to X = 9.8
    corrector = Corrector(config(**BOX))
    corrector.reply(state(), None)
    sent, events = corrector.reply(state(2, **near(9.8)), lambda s: (0.5, 0.5, 0, 0, 0, 0))
    assert list(sent) == pytest.approx([0.2, 0.5, 0, 0, 0, 0])
    assert [kind for kind, _ in events] == [EventKind.CLAMPED]
    assert (
        "component 0: 0.5 -> 0.2 by workspace limit at the actual position (RIst)" in (events[0][1])
    )
    assert "component 1" not in events[0][1]
    outside = state(3, **near(10.5))  # beyond the wall: no step outward, back is allowed
    assert corrector.reply(outside, lambda s: (0.5, 0, 0, 0, 0, 0))[0][0] == 0.0
    assert corrector.reply(outside, lambda s: (-0.3, 0, 0, 0, 0, 0))[0][0] == pytest.approx(-0.3)


def test_the_box_at_rist_in_absolute_mode_limits_the_step_not_the_offset():
    corrector = Corrector(config(mode="absolute", **BOX))
    corrector.reply(state(), None)
    corrector.reply(state(2, **near(5.0)), lambda s: (0.5, 0, 0, 0, 0, 0))
    sent, events = corrector.reply(state(3, **near(9.9)), lambda s: (1.0, 0, 0, 0, 0, 0))
    assert sent[0] == pytest.approx(0.6)  # 0.5 sent, then a step of 0.1 to the wall at RIst
    assert [kind for kind, _ in events] == [EventKind.CLAMPED]


def test_without_rist_or_for_axis_corrections_the_box_is_the_start_pose_check_only():
    no_rist = Corrector(config(**BOX))
    no_rist.reply(state(rist_mm_deg=None), None)
    sent, events = no_rist.reply(state(2, rist_mm_deg=None), lambda s: (0.5, 0, 0, 0, 0, 0))
    assert (sent[0], events) == (0.5, [])
    axes = Corrector(config(correction="axes", **BOX))
    axes.reply(state(), None)
    sent, events = axes.reply(state(2, **near(9.99)), lambda s: (0.05, 0, 0, 0, 0, 0))
    assert (sent[0], events) == (0.05, [])
