"""What every ``dlod probe DEVICE`` shares: the watch loop, the output and the exit codes.

A probe opens its device as the cell would, then :func:`watch` runs for ``--seconds``, until
Ctrl-C or SIGTERM, or until the device has no more to give (a recording's end), and reports once
a second. :class:`ProbeOutput` prints each report as a text line or, with ``--json``, as one
JSON object a line: ``{"t_s": ..., "final": false, ...statistics}``, the last one with
``"final": true`` and the probe's summary. Notes go to stderr; so do the device's events, by
its log.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import sys
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass

from dlod.drivers.stats import DeviceStats
from dlod.errors import ConfigError
from dlod.signals import EXIT_INTERRUPTED, on_signals  # Ctrl-C, SIGTERM: after the report

REPORT_EVERY_S = 1.0
EXIT_OK = 0
EXIT_NOTHING_CAME = 1  # the device opened but sent nothing (or lost its link)

Work = Callable[[float], Awaitable[bool]]
"""``work(until_s)``: wait for the device's next value until the monotonic time ``until_s``;
False when no value can come any more."""


@dataclass(frozen=True)
class Watched:
    """How a watch ended."""

    seconds: float  # watched for
    interrupted: bool  # by Ctrl-C or SIGTERM


def check_seconds(seconds: float) -> float:
    """``--seconds``, positive and finite.

    :raises ~dlod.errors.ConfigError: otherwise.
    """
    if not (math.isfinite(seconds) and seconds > 0):
        raise ConfigError(None, f"--seconds must be positive, not {seconds}")
    return seconds


async def watch(
    seconds: float, report: Callable[[float], None], work: Work | None = None
) -> Watched:
    """Call ``report(t_s)`` every second for ``seconds`` (not at the end: the caller reports
    that), doing ``work`` in between; Ctrl-C and SIGTERM end it early."""
    interrupted = asyncio.Event()
    start_s = time.monotonic()
    end_s, report_s = start_s + seconds, start_s + REPORT_EVERY_S
    with on_signals(interrupted.set):
        while not interrupted.is_set() and (now_s := time.monotonic()) < end_s:
            until_s = min(report_s, end_s)
            if work is None:
                await _sleep_unless(interrupted, until_s - now_s)
            elif not await _work_unless(interrupted, work, until_s):
                break
            if time.monotonic() >= report_s:
                report(report_s - start_s)
                report_s += REPORT_EVERY_S
    return Watched(time.monotonic() - start_s, interrupted.is_set())


class ProbeOutput:
    """A probe's reports on stdout (text or JSON lines) and its notes on stderr."""

    def __init__(self, device: str, as_json: bool) -> None:
        self.device = device
        self.as_json = as_json

    def report(
        self,
        t_s: float,
        stats: DeviceStats,
        text: str,
        *,
        final: bool = False,
        summary: dict[str, object] | None = None,
    ) -> None:
        """One report: ``text``, or the JSON line of ``stats`` (and the ``summary``)."""
        if self.as_json:
            record = {"t_s": round(t_s, 3), "final": final} | stats.as_dict() | (summary or {})
            text = json.dumps(record)
        sys.stdout.write(text + "\n")
        sys.stdout.flush()

    def note(self, text: str) -> None:
        """A line for the person watching, on stderr."""
        sys.stderr.write(f"dlod probe {self.device}: {text}\n")

    def exit_code(self, watched: Watched, came: bool) -> int:
        """0 when values came, 1 when none did, 130 when interrupted."""
        if watched.interrupted:
            return EXIT_INTERRUPTED
        return EXIT_OK if came else EXIT_NOTHING_CAME


def ms(seconds: float | None, digits: int = 1) -> str:
    """A duration in milliseconds for people; "-" when there is none."""
    if seconds is None or math.isinf(seconds):
        return "-"
    return f"{seconds * 1e3:.{digits}f} ms"


async def _sleep_unless(event: asyncio.Event, seconds: float) -> None:
    with contextlib.suppress(TimeoutError):
        await asyncio.wait_for(event.wait(), max(0.0, seconds))


async def _work_unless(event: asyncio.Event, work: Work, until_s: float) -> bool:
    """``work(until_s)``, cut short by the event; its answer (True when cut short)."""
    doing = asyncio.ensure_future(work(until_s))
    stopping = asyncio.ensure_future(event.wait())
    try:
        await asyncio.wait({doing, stopping}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in (doing, stopping):
            task.cancel()
        await asyncio.gather(doing, stopping, return_exceptions=True)
    return doing.cancelled() or doing.result()
