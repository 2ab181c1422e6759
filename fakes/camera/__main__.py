"""``python -m fakes.camera``: serve the demo scene (a hose swaying above a box) as MJPEG."""

from __future__ import annotations

import argparse
import contextlib
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import cv2

from fakes.camera.demo import demo_camera, demo_scene
from fakes.camera.render import RenderConfig, Renderer
from fakes.camera.source import DEFAULT_RATE_HZ, FakeCamera
from fakes.camera.stream import MjpegServer


def main(argv: Sequence[str] | None = None) -> int:
    """Serve until interrupted (or for --seconds); --snapshot writes one frame and its truth."""
    args = _parser().parse_args(argv)
    renderer = Renderer(demo_camera(), RenderConfig(seed=args.seed))
    if args.snapshot is not None:
        return _snapshot(renderer, args.snapshot)
    started = time.monotonic()
    camera = FakeCamera(lambda: demo_scene(time.monotonic() - started), renderer, rate_hz=args.rate)
    with camera, MjpegServer(camera, port=args.port) as server:
        sys.stdout.write(f"fake camera: {server.url}\n")
        sys.stdout.flush()
        with contextlib.suppress(KeyboardInterrupt):
            threading.Event().wait(args.seconds)
    return 0


def _snapshot(renderer: Renderer, prefix: Path) -> int:
    rendering = renderer.render(demo_scene(0.0))
    for name, image in (
        ("frame", rendering.image_bgr),
        ("reference", rendering.reference_bgr),
        ("mask", rendering.mask),
    ):
        path = prefix.with_name(f"{prefix.name}{name}.png")
        if not cv2.imwrite(str(path), image):
            sys.stderr.write(f"fake camera: cannot write {path}\n")
            return 1
        sys.stdout.write(f"{path}\n")
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m fakes.camera", description=__doc__)
    parser.add_argument("--port", type=int, default=8081, help="0 picks a free port")
    parser.add_argument("--rate", type=float, default=DEFAULT_RATE_HZ, help="frames per second")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--seconds", type=float, default=None, help="stop after this long")
    parser.add_argument(
        "--snapshot", type=Path, metavar="PREFIX", help="write PREFIXframe.png, ...; no server"
    )
    return parser


if __name__ == "__main__":
    sys.exit(main())
