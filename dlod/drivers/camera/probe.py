"""Open a camera as the cell would and watch its frames: rate, drops, reconnects, frame age.

Prints a line once a second and a summary at the end; output and exit codes as for every
probe (:mod:`dlod.drivers.probe`). ``--snapshot OUT.png`` writes the last frame seen. The source is
``--source`` (device index, /dev path, URL or recording) or the ``[camera]`` section of
``--config CELL.toml``; ``--fourcc`` and the other format flags override either.
"""

from __future__ import annotations

import argparse
import asyncio
import time
from pathlib import Path
from typing import Any

import cv2

from dlod.config import load_section, validate
from dlod.drivers.camera.config import CameraConfig
from dlod.drivers.camera.driver import Camera, CameraStats
from dlod.drivers.camera.source import Frame
from dlod.drivers.probe import ProbeOutput, Watched, check_seconds, ms, watch
from dlod.errors import DeviceTimeoutError, LinkLostError, OutputError

HELP = "bring-up: a camera's frame rate, drops, reconnects and frame age"
_MIN_WAIT_S = 0.001  # never ask the driver for a frame with no time at all
_OVERRIDES = {  # config field: (flag, type, metavar)
    "fourcc": ("--fourcc", str, "CODE"),
    "width_px": ("--width", int, "PX"),
    "height_px": ("--height", int, "PX"),
    "fps_hz": ("--fps", float, "HZ"),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The probe's flags."""
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--source", help='device index ("0"), /dev/videoN, URL or recording file')
    where.add_argument("--config", type=Path, metavar="CELL.toml", help="use its [camera]")
    parser.add_argument("--seconds", type=float, default=5.0, help="how long to watch (5)")
    parser.add_argument("--json", action="store_true", help="JSON lines instead of text")
    parser.add_argument("--snapshot", type=Path, metavar="OUT.png", help="write the last frame")
    for name, (flag, kind, metavar) in _OVERRIDES.items():
        parser.add_argument(
            flag, type=kind, dest=name, metavar=metavar, help=f"ask the device for this {name}"
        )


def run(args: argparse.Namespace) -> int:
    """Watch the camera for ``--seconds``; 0 when frames came, 1 if none, 130 if interrupted."""
    config = _config(args)
    check_seconds(args.seconds)
    out = ProbeOutput("camera", args.json)
    watched, seen, last, stats = asyncio.run(_watch(config, args.seconds, out))
    snapshot = _write_snapshot(args.snapshot, last) if args.snapshot is not None else None
    summary = {
        "source": config.source,
        "seen": seen,
        "mean_rate_hz": seen / watched.seconds if watched.seconds > 0 else 0.0,
        "snapshot": snapshot,
    }
    text = _summary_text(watched.seconds, stats, summary)
    out.report(watched.seconds, stats, text, final=True, summary=summary)
    return out.exit_code(watched, came=bool(seen))


def _config(args: argparse.Namespace) -> CameraConfig:
    """The [camera] section or --source, with the format flags applied."""
    if args.config is not None:
        data = load_section(args.config, "camera", CameraConfig).model_dump(exclude_unset=True)
    else:
        data = {"source": args.source}
    data.update({k: getattr(args, k) for k in _OVERRIDES if getattr(args, k) is not None})
    return validate(args.config, "camera", data, CameraConfig)


async def _watch(
    config: CameraConfig, seconds: float, out: ProbeOutput
) -> tuple[Watched, int, Frame | None, CameraStats]:
    """Take every frame for ``seconds`` (or until a recording ends), reporting once a second;
    (how it ended, frames seen, the last, the final stats)."""
    seen, last = 0, None
    async with Camera(config) as camera:

        async def take(until_s: float) -> bool:
            nonlocal seen, last
            try:
                last = await camera.next_frame(max(_MIN_WAIT_S, until_s - time.monotonic()))
            except DeviceTimeoutError:
                return True
            except LinkLostError:  # the recording ended
                return False
            seen += 1
            return True

        def report(t_s: float) -> None:
            stats = camera.stats()
            out.report(t_s, stats, _line(t_s, stats))

        watched = await watch(seconds, report, take)
        return watched, seen, last, camera.stats()


def _line(t_s: float, stats: CameraStats) -> str:
    """One line of the live view."""
    return (
        f"{t_s:5.1f} s  {stats.received:6d} frames  {stats.rate_hz:5.1f} Hz  "
        f"dropped {stats.dropped}  reconnects {stats.reconnects}  "
        f"age {ms(stats.age_s, 0)}  latency p50 {ms(stats.latency.p50_s)}  "
        f"{stats.width_px}x{stats.height_px} {stats.fourcc}  {stats.state.value}"
    )


def _write_snapshot(path: Path, frame: Frame | None) -> str:
    """Write the frame as an image (format by suffix); the path written."""
    if frame is None:
        raise OutputError(path, "no frame arrived")
    try:
        ok = cv2.imwrite(str(path), frame.image)
    except cv2.error as error:
        raise OutputError(path, f"OpenCV: {error}") from error
    if not ok:
        raise OutputError(path, "OpenCV could not write it (is the suffix an image format?)")
    return str(path)


def _summary_text(seconds: float, stats: CameraStats, summary: dict[str, Any]) -> str:
    """The summary for people."""
    interval, latency = stats.interval, stats.latency
    lines = [
        f"camera {summary['source']}: {stats.width_px}x{stats.height_px} "
        f"{stats.fourcc or '?'}, {stats.source_fps_hz:.1f} Hz reported, {stats.state.value}",
        f"frames    {summary['seen']} taken in {seconds:.1f} s "
        f"({summary['mean_rate_hz']:.1f} Hz); {stats.received} captured, "
        f"{stats.dropped} dropped",
        f"interval  p50 {ms(interval.p50_s)}  p99 {ms(interval.p99_s)}  max {ms(interval.max_s)}",
        f"latency   capture to probe p50 {ms(latency.p50_s)}  p99 {ms(latency.p99_s)}  "
        f"max {ms(latency.max_s)}",
        f"link      reconnects {stats.reconnects}, open failures {stats.open_failures}, "
        f"read failures {stats.read_failures}, stale {stats.link_losses}",
        f"newest    {ms(stats.age_s, 0)} old",
    ]
    if stats.last_error:
        lines.append(f"last error  {stats.last_error}")
    if summary["snapshot"]:
        lines.append(f"snapshot  {summary['snapshot']}")
    return "\n".join(lines)
