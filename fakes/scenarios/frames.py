"""Camera frames of a scenario run with their ground truth, written as image files."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TextIO

import cv2

from fakes.camera import PinholeCamera, Renderer
from fakes.plant.plant import Plant

FRAME_PERIOD_S = 0.04  # the fake camera's 25 Hz


def cell_camera() -> PinholeCamera:
    """The cell's camera: 0.6 m in front of the DLO's plane (-y), looking at its reach."""
    return PinholeCamera().looking_at(eye_w_m=(0.15, -0.60, 0.30), target_w_m=(0.15, 0.0, 0.22))


class FrameWriter:
    """A step observer: every ``period_s`` it renders the plant and writes the frame (PNG), its
    DLO mask (PNG, 255 = DLO) and a line of ``frames.jsonl`` (time, files, centre line in
    pixels); the first call also writes ``reference.png``, the cell without the DLO."""

    def __init__(self, out: Path, renderer: Renderer, period_s: float = FRAME_PERIOD_S) -> None:
        self.out = out
        self.renderer = renderer
        self.period_s = period_s
        self.count = 0
        self._index: TextIO | None = None

    def __call__(self, time_s: float, plant: Plant) -> None:
        if time_s + 1e-9 < self.count * self.period_s:
            return
        rendering = self.renderer.render(plant.scene())
        if self._index is None:
            self.out.mkdir(parents=True, exist_ok=True)
            self._index = (self.out / "frames.jsonl").open("w")
            _write_png(self.out / "reference.png", rendering.reference_bgr)
        name = f"{self.count:06d}"
        _write_png(self.out / f"frame_{name}.png", rendering.image_bgr)
        _write_png(self.out / f"mask_{name}.png", rendering.mask)
        line = {
            "index": self.count,
            "t": round(time_s, 6),
            "frame": f"frame_{name}.png",
            "mask": f"mask_{name}.png",
            "centreline_px": [
                [round(float(u), 2), round(float(v), 2)] if visible else None
                for (u, v), visible in zip(
                    rendering.centreline_px, rendering.centreline_visible, strict=True
                )
            ],
        }
        self._index.write(json.dumps(line) + "\n")
        self.count += 1

    def close(self) -> None:
        """Finish ``frames.jsonl``."""
        if self._index is not None:
            self._index.close()
            self._index = None


def _write_png(path: Path, image: cv2.typing.MatLike) -> None:
    if not cv2.imwrite(str(path), image):
        raise OSError(f"could not write {path}")
