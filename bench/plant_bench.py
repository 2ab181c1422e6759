"""How much faster than real time the simulated cell runs on one core.

For each hose scenario: the physics at 1 ms steps with the ground-truth classifier after every
step, alone, and then with the fakes' own work in the same thread: an F/T gauge reading every
step (1 kHz, the most a host can poll), one RSI cycle every 12 ms (``<Rob>`` written, a ``<Sen>``
answer parsed and judged, the servo stepped) and one camera frame every 40 ms (25 Hz, rendered
with noise and blur). The process is pinned to one core. Sockets and threads are left out: they
cost the same whatever the physics does.

    python bench/plant_bench.py           # every hose scenario, ~2 min
    python bench/plant_bench.py --quick   # two scenarios
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import mujoco

from fakes.camera import Renderer
from fakes.ft_sensor.device import FakeFtSensor
from fakes.plant.materials import HOSE
from fakes.plant.motion import targets
from fakes.robot import RobotConfig, RsiController
from fakes.scenarios.catalog import scenarios
from fakes.scenarios.frames import FRAME_PERIOD_S, cell_camera
from fakes.scenarios.scenario import Scenario, rest, start

CYCLE_S = 0.012


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    hose = [s for s in scenarios().values() if s.material is HOSE]
    if args.quick:
        hose = hose[:2]
    for scenario in hose:
        rest(scenario.material, scenario.pitch_deg)  # settle (and cache) outside the timing
    machine = platform.processor() or platform.machine()
    print(f"{machine}, {os.cpu_count()} cores, mujoco {mujoco.__version__}")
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
    for k, target in enumerate(targets(plant.flange_target_w_m(), scenario.moves, period)):
        if k >= steps:
            break
        plant.command_flange(target)
        plant.step()
        wrench = tuple(float(v) for v in plant.wrench_sensor())
        plant.ground_truth()
        if with_fakes:
            sensor.gauges()
            if k % cycle_steps == 0:
                _rsi_cycle(controller)
            if k % frame_steps == 0:
                renderer.render(plant.scene())
    return steps * period, time.perf_counter() - started


def _rsi_cycle(controller: RsiController) -> None:
    rob = controller.rob()
    ipoc = rob.split(b"<IPOC>")[1].split(b"</IPOC>")[0].decode()
    answer = (
        f'<Sen Type="ImFree"><RKorr X="0" Y="0" Z="0" A="0" B="0" C="0"/><IPOC>{ipoc}</IPOC></Sen>'
    )
    controller.judge(answer.encode())
    controller.finish_cycle()


if __name__ == "__main__":
    main()
