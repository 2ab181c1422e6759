"""How much faster than real time the simulated cell runs on one core.

Two measurements, both with the process pinned to one core:

1. **In one thread**, for each hose scenario's moves: the physics at 1 ms steps with the wrist
   wrench and the ground truth after every step, alone; then with the fakes' own work in the
   same thread: an F/T gauge reading every step (1 kHz, the most a host can poll), one RSI
   cycle every 12 ms (``<Rob>`` written, a ``<Sen>`` answer parsed and judged, the servo
   stepped) and one camera frame every 40 ms (25 Hz, rendered with noise and blur, and
   JPEG-encoded as the stream does). Reported as simulated / wall time.
2. **The whole cell** (``--cell``): ``fakes.cell.Cell`` paced to the wall clock, its sockets and
   threads included, with real clients in a child process on the other core (an RSI driver
   answering every cycle, a python-can socketcand client polling gauges every millisecond,
   OpenCV reading the MJPEG stream). Reported as the share of its core the cell used while
   keeping real time, its physics process (which shares the core) included; ``1 / share`` is
   how much faster it could run.

    python bench/plant_bench.py           # every hose scenario in one thread, ~2 min
    python bench/plant_bench.py --quick   # two scenarios
    python bench/plant_bench.py --cell    # the whole cell, 20 s
"""

from __future__ import annotations

import argparse
import os
import platform
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import mujoco

from fakes.camera import Renderer
from fakes.ft_sensor.device import FakeFtSensor
from fakes.plant.materials import HOSE
from fakes.plant.motion import poses
from fakes.robot import RobotConfig, RsiController
from fakes.scenarios.catalog import scenarios
from fakes.scenarios.frames import FRAME_PERIOD_S, cell_camera
from fakes.scenarios.scenario import Scenario, rest, start

CYCLE_S = 0.012
CELL_SECONDS = 20.0
JPEG_QUALITY = 90  # the MJPEG server's default


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="two scenarios only")
    parser.add_argument("--cell", action="store_true", help="the whole cell with real clients")
    parser.add_argument("--clients", nargs=3, help=argparse.SUPPRESS)  # the child process
    args = parser.parse_args()
    if args.clients:
        _clients(*args.clients)
        return
    cores = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cores[0]})
    hose = [s for s in scenarios().values() if s.material is HOSE]
    for scenario in hose:
        rest(scenario.material, scenario.pitch_deg, scenario.yaw_joint)  # settle (and cache) first
    machine = platform.processor() or platform.machine()
    print(f"{machine}, {os.cpu_count()} cores, mujoco {mujoco.__version__}")
    if args.cell:
        _bench_cell(hose[0], cores[-1])
    else:
        _bench_thread(hose[:2] if args.quick else hose)


def _bench_thread(hose: list[Scenario]) -> None:
    print("| scenario | simulated s | physics alone, x real time | physics + fakes, x real time |")
    print("|---|---|---|---|")
    ratios = []
    for scenario in hose:
        simulated, alone = _physics(scenario, with_fakes=False)
        _, together = _physics(scenario, with_fakes=True)
        ratios.append((simulated / alone, simulated / together))
        print(f"| {scenario.name} | {simulated:.1f} | {ratios[-1][0]:.2f} | {ratios[-1][1]:.2f} |")
    worst = min(r[1] for r in ratios)
    print(f"slowest with fakes: {worst:.2f}x real time (target: at least 1.5x)")


def _physics(scenario: Scenario, with_fakes: bool) -> tuple[float, float]:
    """Simulated and wall seconds of one run of the scenario's moves."""
    import cv2

    plant = start(scenario)
    period = plant.model.opt.timestep
    wrench = tuple(float(v) for v in plant.wrench_sensor())
    sensor = FakeFtSensor(lambda: wrench, clock=lambda: plant.time_s)
    controller = RsiController(RobotConfig())
    controller.activate()
    renderer = Renderer(cell_camera())
    steps = round(sum(m.duration_s() for m in scenario.moves) / period)
    cycle_steps = round(CYCLE_S / period)
    frame_steps = round(FRAME_PERIOD_S / period)
    started = time.perf_counter()
    for k, (target, yaw) in enumerate(poses(plant.flange_target_w_m(), scenario.moves, period)):
        if k >= steps:
            break
        plant.command_flange(target, yaw if scenario.yaw_joint else None)
        plant.step()
        wrench = tuple(float(v) for v in plant.wrench_sensor())
        plant.ground_truth()
        if with_fakes:
            sensor.gauges()
            if k % cycle_steps == 0:
                _rsi_cycle(controller)
            if k % frame_steps == 0:
                image = renderer.render(plant.scene()).image_bgr
                cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    return steps * period, time.perf_counter() - started


def _rsi_cycle(controller: RsiController) -> None:
    rob = controller.rob()
    controller.judge(_answer(rob))
    controller.finish_cycle()


def _answer(rob: bytes) -> bytes:
    ipoc = rob.split(b"<IPOC>")[1].split(b"</IPOC>")[0].decode()
    text = (
        f'<Sen Type="ImFree"><RKorr X="0" Y="0" Z="0" A="0" B="0" C="0"/><IPOC>{ipoc}</IPOC></Sen>'
    )
    return text.encode()


def _bench_cell(scenario: Scenario, client_core: int) -> None:
    from fakes.cell import CanLink, Cell, CellConfig

    rsi = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rsi.bind(("127.0.0.1", 0))
    port = rsi.getsockname()[1]
    rsi.close()  # the child binds it again at once
    config = CellConfig(
        scenario, ("127.0.0.1", port), CanLink.parse("socketcand:127.0.0.1:0"), 0, realtime=True
    )
    with Cell(config) as cell:
        can_port = cell.endpoints["can"].split()[0].rsplit(":", 1)[1]
        command = [
            sys.executable,
            __file__,
            "--clients",
            str(port),
            can_port,
            cell.endpoints["camera"],
        ]
        child = subprocess.Popen(command)
        os.sched_setaffinity(child.pid, {client_core})
        cell.wait(2.0)  # clients connected
        physics = cell.physics_pid
        cpu, wall, steps = _cpu_s(physics), time.monotonic(), cell.now_s()
        cell.wait(CELL_SECONDS)
        cpu, wall = _cpu_s(physics) - cpu, time.monotonic() - wall
        simulated = cell.now_s() - steps
        late, runs = cell.late_s, len(cell.robot_runs)
        child.terminate()
        child.wait()
    share = cpu / wall
    print(f"cell ({scenario.name}), {wall:.1f} s wall, {simulated:.1f} s simulated")
    print(f"CPU share of its core: {share:.2f}, so {1 / share:.2f}x real time possible")
    print(f"physics at most {1000 * late:.1f} ms behind the wall clock; RSI runs ended: {runs}")


def _cpu_s(physics_pid: int | None) -> float:
    """CPU seconds of this process and of the cell's physics process (Linux ``/proc``)."""
    cpu = time.process_time()
    if physics_pid is not None:
        fields = Path(f"/proc/{physics_pid}/stat").read_text().rpartition(")")[2].split()
        cpu += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime
    return cpu


def _clients(rsi_port: str, can_port: str, camera_url: str) -> None:
    """The child process: an RSI driver, an F/T poller and a stream reader until killed."""
    threads = [
        threading.Thread(target=_answer_rsi, args=(int(rsi_port),), daemon=True),
        threading.Thread(target=_poll_ft, args=(int(can_port),), daemon=True),
        threading.Thread(target=_read_stream, args=(camera_url,), daemon=True),
    ]
    for thread in threads:
        thread.start()
    threads[0].join()


def _answer_rsi(port: int) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", port))
        while True:
            data, source = sock.recvfrom(65535)
            sock.sendto(_answer(data), source)


def _poll_ft(port: int) -> None:
    import can

    with can.Bus(interface="socketcand", host="127.0.0.1", port=port, channel="can0") as bus:
        request = can.Message(arbitration_id=0x200, is_extended_id=False)
        while True:
            bus.send(request)
            bus.recv(0.01)
            bus.recv(0.01)
            time.sleep(0.001)


def _read_stream(url: str) -> None:
    import cv2

    capture = cv2.VideoCapture(url)
    while capture.read()[0]:
        pass


if __name__ == "__main__":
    main()
