"""``dlod ctl``: submit a task to ``dlod serve``, ask its status, abort the running task.

One connection per command; requests and replies are :mod:`.protocol` lines. Exit codes:
``submit --wait`` and ``wait`` end with the run's own (0 succeeded, 1 failed, 130 aborted);
2 for a task the daemon found invalid; 1 when the daemon cannot be reached or says no.
"""

from __future__ import annotations

import asyncio
import json
import sys
from pathlib import Path
from typing import Any, TextIO

from dlod.errors import ProtocolError, ServiceError
from dlod.service.protocol import MAX_LINE_BYTES, decode_reply, encode

EXIT_OK, EXIT_REFUSED, EXIT_INVALID = 0, 1, 2


async def request(socket: Path, message: dict[str, Any]) -> dict[str, Any]:
    """One request and its reply.

    :raises ~dlod.errors.ServiceError: the daemon cannot be reached, hung up, or replied
        something that is not the protocol.
    """
    try:
        reader, writer = await asyncio.open_unix_connection(str(socket), limit=MAX_LINE_BYTES)
    except OSError as error:
        why = error.strerror or str(error)
        raise ServiceError(socket, f"cannot reach dlod serve: {why}") from error
    try:
        writer.write(encode(message))
        await writer.drain()
        line = await reader.readline()
    except (ConnectionError, ValueError) as error:
        raise ServiceError(socket, f"the connection failed: {error}") from error
    finally:
        writer.close()
    if not line:
        raise ServiceError(socket, "dlod serve hung up without a reply")
    try:
        return decode_reply(line)
    except ProtocolError as error:
        raise ServiceError(socket, str(error)) from error


async def submit(socket: Path, task: Path, *, wait: bool, out: TextIO, err: TextIO) -> int:
    """Submit ``task`` (an absolute path: the daemon has its own working folder); with
    ``wait`` follow it to its end."""
    reply = await request(socket, {"op": "submit", "task": str(task)})
    if not reply["ok"]:
        for line in reply.get("errors", []):
            err.write(f"{line}\n")
        err.write(f"dlod ctl: {reply['error']}\n")
        return EXIT_INVALID if reply.get("errors") else EXIT_REFUSED
    for line in reply.get("warnings", []):
        err.write(f"{line}\n")
    out.write(f"run {reply['run']}: submitted {task}\n")
    if not wait:
        return EXIT_OK
    return await wait_for(socket, int(reply["run"]), out=out, err=err)


async def wait_for(socket: Path, run: int, *, out: TextIO, err: TextIO) -> int:
    """Wait for run ``run`` to end; print its report; its exit code."""
    reply = await request(socket, {"op": "wait", "run": run})
    if not reply["ok"]:
        err.write(f"dlod ctl: {reply['error']}\n")
        return EXIT_REFUSED
    result = reply["result"]
    for line in result["lines"]:
        out.write(f"{line}\n")
    recording = f"; recording {result['recording']}" if result["recording"] else ""
    out.write(f"run {run}: {result['outcome']} (exit {result['exit_code']}){recording}\n")
    return int(result["exit_code"])


async def status(socket: Path, *, as_json: bool, out: TextIO) -> int:
    """Print the daemon's status."""
    reply = await request(socket, {"op": "status"})
    found = reply["status"]
    if as_json:
        out.write(json.dumps(found, indent=2) + "\n")
        return EXIT_OK
    state = found["state"]
    if found["run"] is not None:
        state += f": run {found['run']} ({found['task']}), step {found['step'] or '-'}"
    out.write(f"{state}\n")
    for device, link in found["links"].items():
        out.write(f"  {device}: {'up' if link['up'] else 'LOST'}, newest {link['age_ms']} ms old\n")
    if found["idle_trip"]:
        out.write(f"  idle: {found['idle_trip']}\n")
    last = found["last"]
    if last is not None:
        out.write(f"  last: run {last['run']} {last['outcome']} ({last['task']})\n")
    return EXIT_OK


async def abort(socket: Path, *, out: TextIO) -> int:
    """Stop the running task with a ramp."""
    reply = await request(socket, {"op": "abort"})
    run = reply.get("run")
    out.write("nothing was running\n" if run is None else f"run {run}: abort requested\n")
    return EXIT_OK


def main(socket: Path, action: str, args: Any) -> int:  # noqa: ANN401 - argparse's namespace
    """``dlod ctl ACTION``: run it; a daemon that cannot be reached is one line, exit 1."""
    out, err = sys.stdout, sys.stderr
    calls = {
        "submit": lambda: submit(socket, args.task.resolve(), wait=args.wait, out=out, err=err),
        "wait": lambda: wait_for(socket, args.run, out=out, err=err),
        "status": lambda: status(socket, as_json=args.json, out=out),
        "abort": lambda: abort(socket, out=out),
    }
    try:
        return asyncio.run(calls[action]())
    except ServiceError as error:
        err.write(f"dlod ctl: error: {error}\n")
        return EXIT_REFUSED
