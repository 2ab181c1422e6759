"""Serve the fake F/T sensor alone: ``python -m fakes.ft_sensor socketcand|slcan [options]``.

Prints one line saying where it listens, then serves until interrupted (SIGINT or SIGTERM).
"""

from __future__ import annotations

import argparse
import asyncio
import signal
import sys
from collections.abc import Sequence
from typing import Literal

from fakes.ft_sensor.device import FakeFtSensor, FtSensorConfig
from fakes.ft_sensor.slcan import SlcanAdapter
from fakes.ft_sensor.socketcand import DEFAULT_PORT, SocketcandHub


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the command line and serve until interrupted."""
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        wrench = tuple(float(x) for x in args.wrench.split(","))
    except ValueError:
        wrench = ()
    if len(wrench) != 6:
        parser.error("--wrench takes six numbers: Fx,Fy,Fz,Tx,Ty,Tz")
    config = FtSensorConfig(base_id=args.base_id, seed=args.seed, streaming=not args.no_streaming)
    sensor = FakeFtSensor(lambda: wrench, config)
    server: SocketcandHub | SlcanAdapter
    if args.transport == "socketcand":
        port = DEFAULT_PORT if args.port is None else args.port
        server = SocketcandHub(sensor, host=args.host, port=port, bus=args.bus)
    else:
        link: Literal["pty", "tcp"] = "pty" if args.pty else "tcp"
        server = SlcanAdapter(sensor, link=link, host=args.host, port=args.port or 0)
    asyncio.run(_serve(server))
    return 0


async def _serve(server: SocketcandHub | SlcanAdapter) -> None:
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for signum in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(signum, stop.set)
    async with server:
        if isinstance(server, SocketcandHub):
            where = f"socketcand hub on {server.host}:{server.port}, bus {server.bus}"
        else:
            where = f"slcan adapter, channel {server.channel}"
        sys.stdout.write(f"fake F/T sensor: {where}\n")
        sys.stdout.flush()
        await stop.wait()


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m fakes.ft_sensor", description=__doc__)
    parser.add_argument("transport", choices=["socketcand", "slcan"])
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument(
        "--port",
        type=int,
        default=None,
        help=f"default: {DEFAULT_PORT} for socketcand, free for slcan",
    )
    parser.add_argument("--bus", default="can0", help="socketcand bus name to open")
    parser.add_argument("--pty", action="store_true", help="slcan on a pty instead of TCP")
    parser.add_argument("--base-id", type=lambda text: int(text, 0), default=0x20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--wrench", default="0,0,0,0,0,0", help="constant load, N and N·m")
    parser.add_argument("--no-streaming", action="store_true", help="ignore opcodes 0xA/0xB")
    return parser


if __name__ == "__main__":
    sys.exit(main())
