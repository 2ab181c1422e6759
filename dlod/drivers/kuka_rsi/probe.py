"""Bind the RSI endpoint, hold the robot still, and print the link's statistics once a second.

The endpoint answers every ``<Rob>`` in relative mode with all corrections 0, whatever the cell
file's mode (at RSI start an absolute 0 is the start pose, so the robot holds still either way).
Each line gives packets and rate, inter-arrival p50 and jitter (p99 - p50), reply latency
p50/p99/max, late answers the robot counted (growth of ``Delay D``), and dropped datagrams from
other senders. Events (link lost, late, foreign senders) go to stderr as they happen; output
and exit codes as for every probe (:mod:`dlod.drivers.probe`).
"""

from __future__ import annotations

import argparse
import asyncio
from pathlib import Path

from dlod.config import load_section, validate
from dlod.drivers.kuka_rsi.config import RsiConfig
from dlod.drivers.kuka_rsi.driver import RsiEndpoint, RsiStats
from dlod.drivers.probe import ProbeOutput, check_seconds, watch
from dlod.errors import ConfigError

HELP = "KUKA RSI bring-up: hold the robot still, print rate, jitter, reply latency, late"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``dlod probe robot`` options."""
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--listen", metavar="HOST:PORT", help="address to bind, e.g. 0.0.0.0:49152")
    where.add_argument("--config", metavar="CELL.toml", type=Path, help="use the [robot] section")
    parser.add_argument("--robot", metavar="HOST", help="accept only this sender (an address)")
    parser.add_argument("--seconds", type=float, default=10.0, help="how long (default 10)")
    parser.add_argument("--json", action="store_true", help="one JSON object per line")


def run(args: argparse.Namespace) -> int:
    """Probe the robot link; 0 if the robot sent, 1 if nothing came, 130 if interrupted."""
    config = _config(args)
    return asyncio.run(_probe(config, check_seconds(args.seconds), ProbeOutput("robot", args.json)))


def _config(args: argparse.Namespace) -> RsiConfig:
    """The endpoint's settings from --config or --listen, forced to hold still."""
    if args.config is not None:
        config = load_section(args.config, "robot", RsiConfig)
        data = config.model_dump()
    else:
        host, _, port = str(args.listen).rpartition(":")
        if not host or not port.isdigit():
            raise ConfigError(None, f"--listen {args.listen!r} is not HOST:PORT")
        data = {"listen_host": host.strip("[]"), "listen_port": int(port)}
    if args.robot is not None:
        data["robot_host"] = args.robot
    data |= {"mode": "relative", "send_stop_on_close": False}
    return validate(args.config, "robot", data, RsiConfig)


async def _probe(config: RsiConfig, seconds: float, out: ProbeOutput) -> int:
    """Run the endpoint for ``seconds``, reporting every second and at the end."""
    async with RsiEndpoint(config) as endpoint:
        host, port = endpoint.local_address
        out.note(f"listening on {host}:{port} for {seconds:g} s, holding the robot still")

        def report(t_s: float) -> None:
            stats = endpoint.stats()
            out.report(t_s, stats, format_line(stats, t_s))

        watched = await watch(seconds, report)
        stats = endpoint.stats()
    out.report(watched.seconds, stats, format_line(stats, watched.seconds, final=True), final=True)
    if not stats.received:
        out.note(
            f"no <Rob> came to {host}:{port}: check the controller's IP_NUMBER and PORT "
            "(ETHERNET config), the cable and the PC's firewall"
        )
    return out.exit_code(watched, came=bool(stats.received))


def format_line(stats: RsiStats, elapsed_s: float, final: bool = False) -> str:
    """The human-readable line of ``stats``."""
    gap, reply = stats.interval, stats.latency
    rate_hz = stats.answered / elapsed_s if final and elapsed_s > 0 else stats.rate_hz
    delay = "-" if stats.delay is None else str(stats.delay)
    head = f"total {elapsed_s:5.1f} s" if final else f"{elapsed_s:5.1f} s"
    return (
        f"{head}: {stats.received} packets, {rate_hz:.1f} Hz | "
        f"interarrival p50 {gap.p50_s * 1e3:.2f} ms, jitter {(gap.p99_s - gap.p50_s) * 1e3:.2f} ms"
        f" | reply p50 {reply.p50_s * 1e3:.3f} p99 {reply.p99_s * 1e3:.3f} "
        f"max {reply.max_s * 1e3:.3f} ms | late {stats.late} (Delay {delay}) | "
        f"foreign {stats.foreign} | malformed {stats.malformed} | "
        f"link {'up' if stats.link_up else 'down'}"
    )
