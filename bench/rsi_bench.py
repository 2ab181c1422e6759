"""RSI reply latency at 4 ms: the endpoint against the fake controller in another process.

    python bench/rsi_bench.py [--cycles 10000] [--cycle-ms 4] [--only idle|load] [--rt]

For each scenario the fake robot (``fakes.robot.FakeRobot``, PACED on the wall clock) runs in a
child process and sends ``--cycles`` datagrams; this process runs ``RsiEndpoint`` answering
each from a precomputed trajectory (a 1 mm sine on X, as the control layer would). ``load``
adds a third process spinning a core. Reported: receive-to-send latency inside the endpoint
(p50/p99/p99.9/max), the robot's late answers (its deadline: before its next cycle) and its own
overruns (ticks the fake missed; those are not late answers). ``gc.freeze()`` after start-up,
as the service does. ``--rt`` runs the endpoint and the fake robot under SCHED_FIFO (the spinner
stays SCHED_OTHER), as the systemd unit allows.
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dlod.drivers.kuka_rsi import RobState, RsiConfig, RsiEndpoint  # noqa: E402

SPIN = "while True: pass"
RT_PRIORITY = 50


def real_time() -> None:
    """SCHED_FIFO for this process (threads started later inherit it)."""
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(RT_PRIORITY))


def robot_child(port: int, cycles: int, cycle_s: float, rt: bool) -> None:
    """The fake controller's process: run, then print its counters as JSON."""
    from fakes.robot import FakeRobot, RobotConfig

    if rt:
        real_time()
    config = RobotConfig(address=("127.0.0.1", port), cycle_s=cycle_s)
    with FakeRobot(config, max_cycles=cycles) as robot:
        robot.wait()
        status = robot.status()
    stats = status.stats
    print(
        json.dumps(
            {
                "cycles": stats.cycles,
                "answers": stats.answers,
                "late": stats.late,
                "overruns": stats.overruns,
                "ended": status.ended.message if status.ended else None,
            }
        )
    )


def trajectory(cycles: int, period_cycles: int = 500) -> list[tuple[float, ...]]:
    """Per-cycle increments of a 1 mm sine on X (relative mode), computed beforehand."""
    x = [math.sin(2 * math.pi * k / period_cycles) for k in range(cycles + 2)]
    return [(x[k + 1] - x[k], 0.0, 0.0, 0.0, 0.0, 0.0) for k in range(cycles + 1)]


async def scenario(cycles: int, cycle_ms: float, load: bool, rt: bool) -> dict[str, object]:
    """One run of ``cycles`` cycles; the endpoint's and the robot's numbers."""
    steps = trajectory(cycles)
    first: list[int] = []

    def command(state: RobState) -> tuple[float, ...]:
        if not first:
            first.append(state.ipoc_number)
        return steps[min(state.ipoc_number - first[0], cycles)]

    config = RsiConfig(
        listen_host="127.0.0.1", listen_port=0, cycle_ms=cycle_ms, reply_warn_ms=cycle_ms
    )
    try:
        async with RsiEndpoint(config, command) as endpoint:
            gc.collect()
            gc.freeze()
            port = endpoint.local_address[1]
            child = await asyncio.create_subprocess_exec(
                sys.executable,
                __file__,
                "--robot-child",
                str(port),
                "--cycles",
                str(cycles),
                "--cycle-ms",
                str(cycle_ms),
                *(["--rt"] if rt else []),
                stdout=asyncio.subprocess.PIPE,
            )
            out, _ = await child.communicate()
            stats = endpoint.stats()
    finally:
        gc.unfreeze()
    robot = json.loads(out)
    latency = stats.latency.as_ms()
    name = ("load" if load else "idle") + (", SCHED_FIFO" if rt else "")
    return {"scenario": name, **latency, **robot, "over_cycle": stats.slow_replies}


def report(rows: list[dict[str, object]], cycle_ms: float) -> None:
    """A Markdown table of the runs."""
    print(f"RSI reply latency, {cycle_ms:g} ms cycle, Python {platform.python_version()}")
    print(
        "| scenario | replies | p50 ms | p99 ms | p99.9 ms | max ms | replies > cycle "
        "| robot late | fake overruns |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['scenario']} | {r['count']} | {r['p50_ms']:.3f} | {r['p99_ms']:.3f} | "
            f"{r['p99.9_ms']:.3f} | {r['max_ms']:.3f} | {r['over_cycle']} | {r['late']} | "
            f"{r['overruns']} |"
        )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=10_000)
    parser.add_argument("--cycle-ms", type=float, default=4.0)
    parser.add_argument("--only", choices=["idle", "load"])
    parser.add_argument("--robot-child", type=int, metavar="PORT", help=argparse.SUPPRESS)
    parser.add_argument("--json", action="store_true", help="one JSON line per scenario")
    parser.add_argument("--rt", action="store_true", help="SCHED_FIFO for endpoint and robot")
    args = parser.parse_args()
    if args.robot_child is not None:
        robot_child(args.robot_child, args.cycles, args.cycle_ms / 1e3, args.rt)
        return 0
    if args.rt:
        real_time()
    loads = [False, True] if args.only is None else [args.only == "load"]
    rows = []
    for load in loads:
        started = time.monotonic()
        spinner = subprocess.Popen([sys.executable, "-c", SPIN]) if load else None
        try:
            row = asyncio.run(scenario(args.cycles, args.cycle_ms, load, args.rt))
        finally:
            if spinner is not None:
                spinner.kill()
                spinner.wait()
        row["wall_s"] = round(time.monotonic() - started, 1)
        rows.append(row)
        if args.json:
            print(json.dumps(row))
    if not args.json:
        report(rows, args.cycle_ms)
    return 0 if all(r["late"] == 0 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
