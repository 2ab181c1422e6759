"""Open the F/T sensor as the cell would and watch it: rate, latency, per-axis mean and noise
sigma of the tared wrench, status bits, sample age, timeouts and link events. Prints a line a
second and a summary at the end; output and exit codes as for every probe
(:mod:`dlod.drivers.probe`)."""

from __future__ import annotations

import argparse
import asyncio
from pathlib import Path
from typing import Any

import numpy as np

from dlod.config import load_section
from dlod.drivers.ft_sensor.config import BusConfig, FtConfig
from dlod.drivers.ft_sensor.driver import (
    FtDeviceInfo,
    FtDriver,
    FtSample,
    FtStats,
    status_names,
)
from dlod.drivers.probe import ProbeOutput, Watched, check_seconds, ms, watch
from dlod.errors import ConfigError

HELP = "bring-up of the CAN force/torque sensor: rate, noise, status, age, timeouts"
AXES = ("Fx_N", "Fy_N", "Fz_N", "Tx_Nm", "Ty_Nm", "Tz_Nm")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The probe's options."""
    parser.add_argument("--config", type=Path, metavar="CELL.toml", help="the cell's [ft] section")
    parser.add_argument(
        "--bus",
        metavar="SPEC",
        help="instead of the config's bus: socketcand:HOST:PORT[:CAN], slcan:PORT, "
        "socketcan:can0, virtual:NAME or any INTERFACE:CHANNEL",
    )
    parser.add_argument("--bitrate", type=int, help="bit rate for interfaces that set it")
    parser.add_argument("--seconds", type=float, default=5.0, help="how long to watch (5)")
    parser.add_argument("--rate", type=float, metavar="HZ", help="poll rate instead of config's")
    parser.add_argument(
        "--stream", type=int, metavar="MS", help="stream every MS milliseconds (not ATI)"
    )
    parser.add_argument("--tare", action="store_true", help="tare before watching")
    parser.add_argument("--json", action="store_true", help="one JSON object per line")


def run(args: argparse.Namespace) -> int:
    """Watch the sensor; 0 when samples came and the link is up at the end, 1 if not, 130 if
    interrupted."""
    config = probe_config(args)
    check_seconds(args.seconds)
    out = ProbeOutput("ft", args.json)
    watched, stats, summary = asyncio.run(_watch(config, args, out))
    out.report(
        watched.seconds,
        stats,
        _format_summary(watched.seconds, stats, summary),
        final=True,
        summary=summary,
    )
    return out.exit_code(watched, came=bool(stats.received and stats.link_up))


def parse_bus(spec: str, bitrate: int | None = None) -> BusConfig:
    """A bus from ``INTERFACE:CHANNEL`` or ``socketcand:HOST:PORT[:CAN]``.

    :raises ~dlod.errors.ConfigError: the spec does not parse.
    """
    interface, _, rest = spec.partition(":")
    if not interface or not rest:
        raise ConfigError(None, f"--bus {spec!r} is not INTERFACE:CHANNEL", key="bus")
    if interface == "socketcand":
        host, _, tail = rest.partition(":")
        port, _, channel = tail.partition(":")
        if not port.isdigit():
            raise ConfigError(None, f"--bus {spec!r} is not socketcand:HOST:PORT[:CAN]", key="bus")
        return BusConfig(
            interface=interface,
            channel=channel or "can0",
            host=host,
            port=int(port),
            bitrate=bitrate,
        )
    options: dict[str, str | int | float | bool] = {"sleep_after_open": 0}
    return BusConfig(
        interface=interface,
        channel=rest,
        bitrate=bitrate,
        options=options if interface == "slcan" else {},
    )


def probe_config(args: argparse.Namespace) -> FtConfig:
    """The config the probe runs with: the cell's, or defaults, with the flags on top."""
    if args.config is None and args.bus is None:
        raise ConfigError(None, "give --config CELL.toml or --bus SPEC", key="bus")
    config = load_section(args.config, "ft", FtConfig) if args.config else FtConfig()
    changes: dict[str, Any] = {}
    if args.bus:
        changes["bus"] = parse_bus(args.bus, args.bitrate)
    if args.rate:
        changes["poll_rate_hz"] = args.rate
        changes["mode"] = "poll"
    if args.stream:
        changes["stream_period_s"] = args.stream / 1000.0
        changes["mode"] = "stream"
    return FtConfig.model_validate({**config.model_dump(), **changes})


async def _watch(
    config: FtConfig, args: argparse.Namespace, out: ProbeOutput
) -> tuple[Watched, FtStats, dict[str, Any]]:
    """Run the driver for --seconds, reporting each second; the final stats and summary."""
    wrenches: list[np.ndarray] = []

    def keep(sample: FtSample) -> None:
        wrenches.append(sample.tared.as_array())

    async with FtDriver(config) as ft:
        if args.tare:
            await ft.tare()
        ft.add_callback(keep)
        first = ft.stats().received

        def report(t_s: float) -> None:
            stats = ft.stats()
            out.report(t_s, stats, _format_line(t_s, stats))

        watched = await watch(args.seconds, report)
        stats = ft.stats()
        events = ft.pending_events()
        info = ft.info
    counts: dict[str, int] = {}
    for event in events:
        counts[event.kind.value] = counts.get(event.kind.value, 0) + 1
    elapsed = watched.seconds
    summary = {
        "sensor": _device(info),
        "config": {"mode": config.mode, "bus": config.bus.kwargs()},
        "achieved_rate_hz": (stats.received - first) / elapsed if elapsed > 0 else 0.0,
        "axes": _axes(wrenches, tared=bool(args.tare or config.tare_on_start)),
        "events": counts,
        "last_events": [f"{e.kind.value}: {e.message}" for e in events[-5:]],
    }
    return watched, stats, summary


def _device(info: FtDeviceInfo | None) -> dict[str, Any] | None:
    """What the start-up read."""
    if info is None:
        return None
    return {
        "serial_number": info.serial_number,
        "firmware": str(info.firmware),
        "calibration_slot": info.calibration_slot,
        "counts_per_force": info.counts.counts_per_force,
        "counts_per_torque": info.counts.counts_per_torque,
    }


def _axes(wrenches: list[np.ndarray], *, tared: bool) -> dict[str, Any]:
    """Per-axis mean and standard deviation."""
    if not wrenches:
        return {"tared": tared, "mean": {}, "sigma": {}}
    values = np.array(wrenches)
    mean, sigma = values.mean(axis=0), values.std(axis=0)
    return {
        "tared": tared,
        "mean": dict(zip(AXES, mean.tolist(), strict=True)),
        "sigma": dict(zip(AXES, sigma.tolist(), strict=True)),
    }


def _format_line(t_s: float, stats: FtStats) -> str:
    """One status line."""
    latency = stats.latency.as_ms()
    flags = ",".join(status_names(stats.status)) or "ok"
    return (
        f"t={t_s:4.1f}s samples={stats.received} rate={stats.rate_hz:.0f} Hz "
        f"latency p50={latency['p50_ms']:.2f} p99={latency['p99_ms']:.2f} "
        f"max={latency['max_ms']:.2f} ms age={ms(stats.age_s)} timeouts={stats.timeouts} "
        f"incomplete={stats.incomplete} status={flags} link={'up' if stats.link_up else 'LOST'}"
    )


def _format_summary(seconds: float, stats: FtStats, summary: dict[str, Any]) -> str:
    """The end-of-run summary as text."""
    lines = []
    device = summary["sensor"]
    if device:
        lines.append(
            f"sensor {device['serial_number']} firmware {device['firmware']} "
            f"slot {device['calibration_slot']} CpF {device['counts_per_force']} "
            f"CpT {device['counts_per_torque']}"
        )
    lines.append(
        f"total {seconds:.1f} s: {stats.received} samples, {summary['achieved_rate_hz']:.1f} Hz; "
        f"timeouts {stats.timeouts}, incomplete {stats.incomplete}, protocol errors "
        f"{stats.protocol_errors}, saturated {stats.saturated_samples}, jumps {stats.jumps}, "
        f"link losses {stats.link_losses}"
    )
    axes = summary["axes"]
    kind = "tared" if axes["tared"] else "raw (not tared)"
    lines.append(f"per axis, {kind}:      mean        sigma")
    lines.extend(
        f"  {axis:6s} {axes['mean'][axis]:12.5f} {axes['sigma'][axis]:12.6f}"
        for axis in AXES
        if axis in axes["mean"]
    )
    flags = ", ".join(status_names(stats.status)) or "none"
    lines.append(
        f"status {int(stats.status):#06x} ({flags}); link {'up' if stats.link_up else 'LOST'}"
    )
    lines.extend(f"event {text}" for text in summary["last_events"])
    return "\n".join(lines)
