"""F/T sample-to-availability latency and achieved poll rate over socketcand.

The fake sensor sits behind a socketcand hub in another process (``python -m fakes.ft_sensor
socketcand``); the driver polls it at ``--rate`` Hz (500 by default) for ``--seconds``.
Measured per sample:

- request -> sample: from the gauge request leaving the driver to the sample being built
  (the driver's own ``latency`` statistic; a full round trip through the hub);
- frame -> sample: from the hub writing the reading's last frame (its wall-clock stamp in the
  socketcand text) to the sample being built on the driver's loop;
- frame -> consumer: the same, to a task awaiting ``FtDriver.next_sample()`` waking up.

Run: ``python bench/ft_bench.py [--rate 500] [--seconds 10] [--stream MS] [--json]``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import subprocess
import sys
import time

import numpy as np

from dlod.drivers.ft_sensor import FtConfig, FtDriver, FtSample
from dlod.drivers.ft_sensor.config import BusConfig


def percentiles_ms(values: list[float]) -> dict[str, float]:
    data = np.array(values) * 1e3
    if not len(data):
        return {}
    p50, p99, p999 = np.percentile(data, [50, 99, 99.9])
    return {"p50_ms": p50, "p99_ms": p99, "p99.9_ms": p999, "max_ms": float(data.max())}


def start_hub() -> tuple[subprocess.Popen[str], int]:
    hub = subprocess.Popen(
        [sys.executable, "-m", "fakes.ft_sensor", "socketcand", "--port", "0"],
        stdout=subprocess.PIPE,
        text=True,
    )
    if hub.stdout is None:
        raise RuntimeError("no pipe to the hub")
    line = hub.stdout.readline()  # "fake F/T sensor: socketcand hub on 127.0.0.1:PORT, bus can0"
    port = int(line.split(":")[2].split(",")[0])
    return hub, port


async def measure(args: argparse.Namespace, port: int) -> dict[str, object]:
    bus = BusConfig(interface="socketcand", host="127.0.0.1", port=port)
    fields: dict[str, object] = {"bus": bus, "poll_rate_hz": args.rate}
    if args.stream:
        fields.update(mode="stream", stream_period_s=args.stream / 1000.0)
    config = FtConfig.model_validate(fields)
    in_driver: list[float] = []
    at_consumer: list[float] = []

    def on_sample(sample: FtSample) -> None:
        in_driver.append(time.time() - sample.bus_timestamp_s)

    async with FtDriver(config) as ft:
        await asyncio.sleep(0.5)  # warm-up
        ft.add_callback(on_sample)
        before = ft.stats()
        started = time.monotonic()
        while time.monotonic() - started < args.seconds:
            sample = await ft.next_sample()
            at_consumer.append(time.time() - sample.bus_timestamp_s)
        elapsed = time.monotonic() - started
        after = ft.stats()
    return {
        "mode": config.mode,
        "configured_rate_hz": 1.0 / config.sample_period_s,
        "seconds": elapsed,
        "samples": after.received - before.received,
        "achieved_rate_hz": (after.received - before.received) / elapsed,
        # poll mode only: streaming, the driver's latency is the hub's stamp to the sample,
        # the same as frame_to_sample here
        "request_to_sample": after.latency.as_ms() if config.mode == "poll" else {},
        "frame_to_sample": percentiles_ms(in_driver),
        "frame_to_consumer": percentiles_ms(at_consumer),
        "interval": after.interval.as_ms(),
        "timeouts": after.timeouts - before.timeouts,
        "incomplete": after.incomplete - before.incomplete,
    }


def report(result: dict[str, object]) -> str:
    lines = [
        f"mode {result['mode']} at {result['configured_rate_hz']:.0f} Hz for "
        f"{result['seconds']:.1f} s: {result['samples']} samples, achieved "
        f"{result['achieved_rate_hz']:.1f} Hz, timeouts {result['timeouts']}, "
        f"incomplete {result['incomplete']}",
        f"{'':20s}{'p50':>9s}{'p99':>9s}{'p99.9':>9s}{'max':>9s}  (ms)",
    ]
    for name in ("request_to_sample", "frame_to_sample", "frame_to_consumer", "interval"):
        row: dict[str, float] = result[name]  # type: ignore[assignment]
        cells = "".join(f"{row.get(k, float('nan')):9.3f}" for k in ("p50_ms", "p99_ms"))
        cells += "".join(f"{row.get(k, float('nan')):9.3f}" for k in ("p99.9_ms", "max_ms"))
        lines.append(f"{name.replace('_', ' '):20s}{cells}")
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=500.0, help="poll rate, Hz (500)")
    parser.add_argument("--seconds", type=float, default=10.0, help="measured time (10)")
    parser.add_argument(
        "--stream", type=int, metavar="MS", help="stream every MS milliseconds instead"
    )
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    hub, port = start_hub()
    try:
        result = asyncio.run(measure(args, port))
    finally:
        hub.terminate()
        hub.wait(5)
    print(json.dumps(result, indent=2) if args.json else report(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
