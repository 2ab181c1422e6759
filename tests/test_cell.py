"""The whole fake cell with real clients: an RSI driver written by hand, python-can, OpenCV."""

from __future__ import annotations

import math
import os
import re
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("mujoco")

import can
import cv2

from fakes.cell import FOLLOWER, CanLink, Cell, CellConfig
from fakes.faults import FaultSchedule, FtFault, FtFaultKind, parse_cell_faults
from fakes.ft_sensor.device import Opcode
from fakes.priority import enter_fifo
from fakes.robot import SendFaultKind
from fakes.scenarios.catalog import scenarios

IPOC = re.compile(rb"<IPOC>([^<]*)</IPOC>")
RIST = re.compile(rb'<RIst X="([^"]+)" Y="([^"]+)" Z="([^"]+)"')
SAMPLES = 50  # gauge readings averaged for a tare and for a change
COME_S = 5.0


class RsiDriver:
    """The PC side of RSI, by hand: read ``<Rob>``, answer each with a Z correction."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(COME_S)
        self.address = self.sock.getsockname()

    def exchange(
        self, cycles: int, z_mm: float = 0.0, a_deg: float = 0.0, b_deg: float = 0.0
    ) -> list[np.ndarray]:
        """Answer ``cycles`` datagrams with RKorr Z = ``z_mm``, A = ``a_deg``, B = ``b_deg``;
        the RIst X, Y, Z they carried."""
        poses = []
        for _ in range(cycles):
            data, source = self.sock.recvfrom(65535)
            ipoc = IPOC.search(data)
            assert ipoc is not None, data
            pose = RIST.search(data)
            if pose is not None:  # the RSI 2 empty first frame has none
                poses.append(np.array([float(v) for v in pose.groups()]))
            reply = (
                f'<Sen Type="ImFree"><EStr>test</EStr><RKorr X="0.0000" Y="0.0000" '
                f'Z="{z_mm:.4f}" A="{a_deg:.4f}" B="{b_deg:.4f}" C="0.0000"/>'
                f"<IPOC>{ipoc[1].decode()}</IPOC></Sen>"
            )
            self.sock.sendto(reply.encode(), source)
        return poses

    def close(self) -> None:
        self.sock.close()


class FtHost:
    """A host of the F/T board: calibration read over CAN, gauges converted, tared."""

    def __init__(self, bus: can.BusABC) -> None:
        self.bus = bus
        self.ask(Opcode.SET_CALIBRATION, b"\x00")
        rows = [self.ask(Opcode.READ_MATRIX_ROW, bytes([r]), 3) for r in range(6)]
        self.matrix = np.array(
            [[x for m in row for x in struct.unpack(">ff", m.data)] for row in rows]
        )
        cpf, cpt = struct.unpack(">II", self.ask(Opcode.READ_COUNTS_PER_UNIT)[0].data)
        self.counts = np.array([cpf] * 3 + [cpt] * 3, dtype=float)
        self.bias = np.zeros(6)
        self.noise = np.full(6, np.inf)  # per reading, N and N·m, measured by tare()

    def ask(self, opcode: int, data: bytes = b"", replies: int = 1) -> list[can.Message]:
        self.bus.send(
            can.Message(arbitration_id=(0x20 << 4) | opcode, is_extended_id=False, data=data)
        )
        frames = []
        for _ in range(replies):
            msg = self.bus.recv(COME_S)
            assert msg is not None, f"no reply to opcode {opcode:#x}"
            frames.append(msg)
        return frames

    def gauges(self) -> np.ndarray:
        first, second = self.ask(Opcode.READ_GAUGES, replies=2)
        _, sg0, sg2, sg4 = struct.unpack(">Hhhh", first.data)
        sg1, sg3, sg5 = struct.unpack(">hhh", second.data)
        return np.array([sg0, sg1, sg2, sg3, sg4, sg5], dtype=float)

    def tare(self, samples: int = SAMPLES) -> None:
        gauges = np.array([self.gauges() for _ in range(samples)])
        self.bias = gauges.mean(axis=0)
        self.noise = np.std((gauges - self.bias) @ self.matrix.T / self.counts, axis=0, ddof=1)

    def wrench_change(self, samples: int = SAMPLES) -> np.ndarray:
        loaded = np.mean([self.gauges() for _ in range(samples)], axis=0)
        change: np.ndarray = self.matrix @ (loaded - self.bias) / self.counts
        return change

    def change_tolerance(self, samples: int = SAMPLES) -> np.ndarray:
        """Five standard deviations of a difference of two means of ``samples`` readings."""
        tolerance: np.ndarray = 5.0 * self.noise * np.sqrt(2.0 / samples)
        return tolerance


@pytest.fixture
def driver() -> Iterator[RsiDriver]:
    rsi = RsiDriver()
    yield rsi
    rsi.close()


def test_the_robot_drives_the_plant_and_the_sensor_feels_the_contact(driver):
    # the hose's arch raised 4 mm into a face above it, through RSI corrections in lockstep
    scenario = scenarios()["arch-onto-ceiling"]
    config = CellConfig(
        scenario, driver.address, CanLink.parse("socketcand:127.0.0.1:0"), None, realtime=False
    )
    with Cell(config) as cell:
        hub = cell.endpoints["can"].split()[0].split(":")
        with can.Bus(interface="socketcand", host=hub[1], port=int(hub[2]), channel="can0") as bus:
            host = FtHost(bus)
            start = driver.exchange(50)
            host.tare()
            at_rest = np.array(cell.wrench())
            driver.exchange(100, z_mm=0.04)  # 4 mm up at 3.3 mm/s
            end = driver.exchange(150)
            felt = host.wrench_change()
            change = np.array(cell.wrench()) - at_rest
    assert start[0] == pytest.approx([0.0, 0.0, 300.0], abs=1e-3)
    assert end[-1] - start[0] == pytest.approx([0.0, 0.0, 4.0], abs=0.05)
    assert cell.plant.flange_target_w_m() == pytest.approx(end[-1] / 1000.0, abs=1e-5)
    states = [truth.to_dict()["state"] for _, truth in cell.truth]
    assert states[0] == "N"
    assert states[-1] == "E/F"
    assert abs(change[4]) > 1e-3  # the face pushes the arch down: a moment about y
    # the noise, measured while taring: about 2e-5 N·m and 0.1-0.2 N per reading
    assert np.all(host.noise[3:] < 1e-4)
    assert np.all(host.noise[:3] < 0.5)
    assert np.all(np.abs(felt - change) <= host.change_tolerance())


def test_rsi_a_corrections_turn_the_tool_of_a_plant_with_a_yaw_joint(driver):
    scenario = replace(scenarios()["arch-onto-ceiling"], yaw_joint=True)
    config = CellConfig(scenario, driver.address, CanLink.parse("virtual:cell-yaw"), None, False)
    with Cell(config) as cell:
        start = driver.exchange(10)
        driver.exchange(50, a_deg=0.06)  # 3 degrees at 5 deg/s, about the base Z axis
        end = driver.exchange(100)
        tip = cell.plant.dlo_points_w_m()[-1] - cell.plant.flange_w_m()
    assert cell.plant.yaw_target_rad() == pytest.approx(math.radians(3.0), abs=1e-6)
    assert cell.plant.yaw_rad() == pytest.approx(math.radians(3.0), abs=1e-4)
    assert math.degrees(math.atan2(tip[1], tip[0])) == pytest.approx(3.0, abs=1.0)  # swinging
    assert end[-1] == pytest.approx(start[0], abs=1e-3)  # it turned on the spot


def test_rsi_b_corrections_tilt_the_tool_of_a_plant_with_a_tilt_joint(driver):
    scenario = scenarios()["groove-insertion-tilt"]
    config = CellConfig(scenario, driver.address, CanLink.parse("virtual:cell-tilt"), None, False)
    with Cell(config) as cell:
        start = driver.exchange(10)
        before = cell.plant.dlo_points_w_m()[-1] - cell.plant.flange_w_m()
        driver.exchange(100, b_deg=0.04)  # 4 degrees at 3.3 deg/s about the base Y axis
        end = driver.exchange(100)
        after = cell.plant.dlo_points_w_m()[-1] - cell.plant.flange_w_m()
    assert cell.plant.tilt_target_rad() == pytest.approx(math.radians(4.0), abs=1e-6)
    assert cell.plant.tilt_rad() == pytest.approx(math.radians(4.0), abs=2e-3)
    pitch = [math.degrees(math.atan2(-v[2], v[0])) for v in (before, after)]
    assert 1.0 < pitch[1] - pitch[0] < 4.0  # the hose's end goes down (lagging, bent)
    assert end[-1] == pytest.approx(start[0], abs=1e-3)  # it tilted about the TCP


def test_realtime_cell_streams_frames_and_keeps_sending(driver):
    scenario = scenarios()["end-onto-face"]
    config = CellConfig(scenario, driver.address, CanLink.parse("virtual:cell-test"), 0)
    with Cell(config) as cell:
        capture = cv2.VideoCapture(cell.endpoints["camera"])
        try:
            ok, frame = capture.read()
        finally:
            capture.release()
        poses = driver.exchange(40)
        cell.wait(0.2)
    assert ok
    assert frame.shape == (480, 640, 3)
    assert len(poses) == 40
    assert poses[0] == pytest.approx([0.0, 0.0, 300.0], abs=1e-3)
    assert cell.now_s() > 0.4  # 40 cycles of 12 ms passed in simulated time too


def _fifo_granted() -> bool:
    """Whether this process may take SCHED_FIFO (tried in a thread of its own, which ends)."""
    result: list[str | None] = []
    probe = threading.Thread(target=lambda: result.append(enter_fifo(1)))
    probe.start()
    probe.join()
    return result == [None]


def _policies(threads: dict[str, int]) -> dict[str, tuple[int, int]]:
    """Each named thread's policy and real-time priority."""
    return {
        name: (os.sched_getscheduler(tid) & ~os.SCHED_RESET_ON_FORK, os.sched_getparam(tid)[0])
        for name, tid in threads.items()
    }


def test_a_cell_with_priorities_runs_its_threads_and_its_physics_at_fifo(driver, caplog):
    """Where SCHED_FIFO is refused (no root, no LimitRTPRIO), both refusals are logged."""
    scenario = scenarios()["end-onto-face"]
    link = CanLink.parse("socketcand:127.0.0.1:0")
    config = CellConfig(scenario, driver.address, link, 0, fifo_priority=20, physics_priority=30)
    with Cell(config) as cell:
        driver.exchange(5)  # a run is on: its robot thread is alive
        named = {t.name: t.native_id for t in threading.enumerate() if t.native_id is not None}
        board = next(name for name in named if name.startswith("socketcand hub"))
        assert cell.physics_pid is not None
        policies = _policies(
            {
                "robot": named["fake-robot"],
                "board": named[board],
                "follower": named[FOLLOWER],
                "physics": cell.physics_pid,
                "camera": named["fake camera: render"],
                "caller": threading.get_native_id(),
            }
        )
    granted = _fifo_granted()
    fifo, other = (os.SCHED_FIFO, os.SCHED_OTHER) if granted else (os.SCHED_OTHER,) * 2
    high, low = (30, 20) if granted else (0, 0)
    refusals = [r.getMessage() for r in caplog.records if "refused" in r.getMessage()]
    assert len(refusals) == (0 if granted else 2), refusals  # the cell's threads, its physics
    assert policies == {
        "robot": (fifo, low),
        "board": (fifo, low),
        "follower": (fifo, low),  # it keeps the truth and the faults on time
        "physics": (fifo, high),
        "camera": (fifo, low),  # it takes the GIL the others need
        "caller": (other, 0),  # back to the usual policy once the threads are started
    }


def test_the_robots_send_faults_apply_until_a_run_is_answered(driver):
    scenario = scenarios()["end-onto-face"]
    faults = parse_cell_faults("drop@20:*")  # from cycle 20 on, the robot sends nothing
    config = CellConfig(
        scenario, driver.address, CanLink.parse("virtual:cell-late"), None, faults=faults
    )
    first_ipoc = config.robot.ipoc_start
    with Cell(config) as cell:
        deadline_s = time.monotonic() + 30.0
        while not cell.robot_runs:  # the first run times out: its datagrams wait unread
            assert time.monotonic() < deadline_s, "the first RSI run never ended"
            cell.wait(0.1)
        runs: list[list[int]] = []
        while len(runs) < 3 and not (runs and len(runs[-1]) > 100):  # a third run, or no drop
            data, source = driver.sock.recvfrom(65535)
            ipoc = IPOC.search(data)
            assert ipoc is not None, data
            cycle = int(ipoc[1]) - first_ipoc
            if cycle == 0:
                runs.append([])
            runs[-1].append(cycle)
            if len(runs) > 1:  # answer from the second run on, as a peer that came up late
                reply = f'<Sen Type="ImFree"><IPOC>{ipoc[1].decode()}</IPOC></Sen>'
                driver.sock.sendto(reply.encode(), source)
    unanswered, answered, *after = runs
    assert unanswered == list(range(20))
    assert answered == list(range(20))  # the fault was not spent on the run nobody answered
    assert after == [[0]]  # the one after has none


def test_a_scheduled_silence_of_the_sensor_is_felt_on_the_bus():
    scenario = scenarios()["end-onto-face"]
    faults = parse_cell_faults("ft.silent@0.1:0.3")
    config = CellConfig(
        scenario, ("127.0.0.1", 9), CanLink.parse("virtual:cell-silence"), None, faults=faults
    )
    with Cell(config) as cell, can.Bus(interface="virtual", channel="cell-silence") as bus:
        request = can.Message(arbitration_id=0x200, is_extended_id=False)
        cell.wait(0.15)
        bus.send(request)
        silent = bus.recv(0.1)
        cell.wait(0.4)
        bus.send(request)
        answered = bus.recv(COME_S)
    assert silent is None
    assert answered is not None


def test_fault_spec_splits_robot_and_sensor_faults():
    faults = parse_cell_faults("drop@100:5, ft.bias=500@2.5, ft.status=0x0004@1:0.5")
    assert [f.kind for f in faults.robot] == [SendFaultKind.DROP]
    assert faults.ft == (
        FtFault(FtFaultKind.BIAS, 2.5, None, 500.0),
        FtFault(FtFaultKind.STATUS, 1.0, 0.5, 4.0),
    )


@pytest.mark.parametrize(
    "spec",
    ["ft.silent", "ft.bias@1", "ft.silent=3@1", "ft.hangup@1:2", "ft.melt@1", "ft.status=zz@1"],
)
def test_fault_spec_errors_name_the_item(spec):
    with pytest.raises(ValueError, match=re.escape(spec)):
        parse_cell_faults(spec)


def test_fault_schedule_starts_and_ends_in_time_order():
    early = FtFault(FtFaultKind.SILENT, 1.0, 0.5)
    late = FtFault(FtFaultKind.DROP_SECOND, 1.2)
    schedule = FaultSchedule((late, early))
    assert schedule.due(0.9) == []
    assert schedule.due(1.3) == [(early, True), (late, True)]
    assert schedule.due(2.0) == [(early, False)]
    assert schedule.due(9.0) == []


def test_command_line_prints_the_endpoints_and_stops(tmp_path):
    truth = tmp_path / "truth.jsonl"
    done = subprocess.run(
        [
            sys.executable, "-m", "fakes.cell", "--scenario", "end-onto-face", "--fast",
            "--rsi", "127.0.0.1:9", "--can", "socketcand:127.0.0.1:0", "--camera-port", "0",
            "--seconds", "0.05", "--truth", str(truth),
        ],
        capture_output=True, text=True, timeout=300, check=True,
    )  # fmt: skip
    lines = dict(line.split(": ", 1) for line in done.stdout.splitlines())
    assert lines["rsi"] == "robot sends to 127.0.0.1:9"
    assert lines["can"].startswith("socketcand:127.0.0.1:")
    assert lines["camera"].startswith("http://127.0.0.1:")
    assert truth.read_text().startswith('{"t": 0.0, "state": "N"')


def test_command_line_refuses_a_bad_link():
    done = subprocess.run(
        [sys.executable, "-m", "fakes.cell", "--scenario", "end-onto-face", "--can", "can0"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 2
    assert "can0" in done.stderr
