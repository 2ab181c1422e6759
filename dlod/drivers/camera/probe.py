"""Open a camera as the cell would and watch its frames: rate, drops, reconnects, frame age.

Prints a line once a second and a summary at the end (``--json``: one JSON object a line, the
last with ``"final": true``). ``--snapshot OUT.png`` writes the last frame seen. The source is
``--source`` (device index, /dev path, URL or recording) or the ``[camera]`` section of
``--config CELL.toml``; ``--fourcc`` and the other format flags override either.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time
from pathlib import Path
from typing import Any

import cv2

from dlod.config import load_section, validate
from dlod.drivers.camera.config import CameraConfig
from dlod.drivers.camera.driver import Camera
from dlod.drivers.camera.source import CameraStats, Frame
from dlod.errors import DeviceTimeoutError, LinkLostError, OutputError

HELP = "bring-up: a camera's frame rate, drops, reconnects and frame age"
REPORT_EVERY_S = 1.0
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
    """Watch the camera for ``--seconds``; 0 when frames came."""
    config = _config(args)
    seen, last, stats, elapsed_s = asyncio.run(_watch(config, args.seconds, args.json))
    snapshot = _write_snapshot(args.snapshot, last) if args.snapshot is not None else None
    summary = _summary(config, elapsed_s, seen, stats, snapshot)
    if args.json:
        _print(json.dumps({"final": True, **summary}))
    else:
        _print(_summary_text(summary))
    return 0 if seen else 1


def _config(args: argparse.Namespace) -> CameraConfig:
    """The [camera] section or --source, with the format flags applied."""
    if args.config is not None:
        data = load_section(args.config, "camera", CameraConfig).model_dump(exclude_unset=True)
    else:
        data = {"source": args.source}
    data.update({k: getattr(args, k) for k in _OVERRIDES if getattr(args, k) is not None})
    return validate(args.config, "camera", data, CameraConfig)


async def _watch(
    config: CameraConfig, seconds: float, as_json: bool
) -> tuple[int, Frame | None, CameraStats, float]:
    """Take every frame for ``seconds`` (or until a recording ends), reporting once a second;
    (seen, last, final stats, seconds watched)."""
    seen, last = 0, None
    async with Camera(config) as camera:
        started_s = time.monotonic()
        end_s, report_s = started_s + seconds, started_s + REPORT_EVERY_S
        while (now_s := time.monotonic()) < end_s:
            try:
                last = await camera.next_frame(max(_MIN_WAIT_S, min(report_s, end_s) - now_s))
                seen += 1
            except DeviceTimeoutError:
                pass
            except LinkLostError:  # the recording ended
                break
            if time.monotonic() >= report_s:
                _report(report_s - started_s, camera.stats(), as_json)
                report_s += REPORT_EVERY_S
        return seen, last, camera.stats(), time.monotonic() - started_s


def _report(t_s: float, stats: CameraStats, as_json: bool) -> None:
    """One line of the live view."""
    if as_json:
        _print(json.dumps({"t_s": round(t_s, 3), **stats.as_dict()}))
        return
    _print(
        f"{t_s:5.1f} s  {stats.frames:6d} frames  {stats.rate_hz:5.1f} Hz  "
        f"dropped {stats.dropped}  reconnects {stats.reconnects}  "
        f"age {_ms(stats.age_s)}  {stats.width_px}x{stats.height_px} {stats.fourcc}  "
        f"{stats.state}"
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


def _summary(
    config: CameraConfig, seconds: float, seen: int, stats: CameraStats, snapshot: str | None
) -> dict[str, Any]:
    """The run's result, as the final JSON line; ``seconds``: how long it watched."""
    return {
        "source": config.source,
        "seconds": seconds,
        "seen": seen,
        "mean_rate_hz": seen / seconds if seconds > 0 else 0.0,
        "snapshot": snapshot,
        **stats.as_dict(),
    }


def _summary_text(summary: dict[str, Any]) -> str:
    """The summary for people."""
    interval = summary["interval"]
    lines = [
        f"camera {summary['source']}: {summary['width_px']}x{summary['height_px']} "
        f"{summary['fourcc'] or '?'}, {summary['source_fps_hz']:.1f} Hz reported, "
        f"{summary['state']}",
        f"frames    {summary['seen']} taken in {summary['seconds']:.1f} s "
        f"({summary['mean_rate_hz']:.1f} Hz); {summary['frames']} captured, "
        f"{summary['dropped']} dropped",
        f"interval  p50 {interval['p50_ms']:.1f} ms  p99 {interval['p99_ms']:.1f} ms  "
        f"max {interval['max_ms']:.1f} ms",
        f"link      reconnects {summary['reconnects']}, open failures "
        f"{summary['open_failures']}, read failures {summary['read_failures']}, stale "
        f"{summary['stale_events']}",
        f"newest    {_ms(summary['age_s'])} old",
    ]
    if summary["last_error"]:
        lines.append(f"last error  {summary['last_error']}")
    if summary["snapshot"]:
        lines.append(f"snapshot  {summary['snapshot']}")
    return "\n".join(lines)


def _ms(age_s: float | None) -> str:
    """An age in milliseconds; "-" when there is none."""
    return "-" if age_s is None or age_s == float("inf") else f"{age_s * 1000:.0f} ms"


def _print(line: str) -> None:
    """One line to stdout, flushed (the probe is watched live)."""
    sys.stdout.write(line + "\n")
    sys.stdout.flush()
