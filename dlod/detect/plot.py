"""Plots of a detection run in the style of the paper's Figures 8 and 9 (extra ``plot``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from dlod.detect.events import SlopeChangeEvent
from dlod.detect.offline import DetectionRun
from dlod.errors import MissingExtraError, OutputError

if TYPE_CHECKING:
    from matplotlib.axes import Axes


def plot_run(run: DetectionRun, path: Path, title: str = "", online: Sequence[int] = ()) -> None:
    """Draw the signal with the MSLs at each L event, the MSL slope and Δm_ratio, to ``path``.

    ``online`` are the change samples of events detected elsewhere (a recording's online
    events, for ``dlod replay``), marked on the signal to compare with the run's.

    :raises MissingExtraError: without matplotlib.
    :raises OutputError: if the file cannot be written.
    """
    try:
        import matplotlib as mpl

        mpl.use("Agg")
        from matplotlib import pyplot as plt
    except ImportError:
        raise MissingExtraError("--plot", "plot", "matplotlib") from None
    figure, (top, middle, bottom) = plt.subplots(3, 1, sharex=True, figsize=(10, 7.5))
    samples = np.arange(len(run.signal))
    top.plot(samples, run.signal, color="black", linewidth=0.8, label="f")
    _draw_events(top, run)
    top.plot([], [], color="tab:orange", linewidth=1.6, label="MSL before / after an L event")
    top.plot([], [], color="tab:red", linewidth=0.6, label="change (solid), detection (dotted)")
    marked = [c for c in online if 0 <= c < len(run.signal)]
    if marked:
        top.plot(
            marked,
            run.signal[marked],
            linestyle="none",
            marker="v",
            markersize=7,
            markerfacecolor="none",
            color="tab:blue",
            label="change detected online",
        )
    top.legend(loc="upper left", fontsize=8)
    top.set_ylabel("f")
    top.set_title(title)
    middle.plot(samples, run.slope, color="tab:blue", linewidth=0.8)
    middle.set_ylabel("m_MSL (per sample)")
    bottom.plot(samples, run.dm_ratio, color="tab:green", linewidth=0.8)
    bottom.set_ylabel("Δm_ratio")
    bottom.set_xlabel("sample i")
    if run.slope_params is not None:
        for level in (-run.slope_params.dm_ratio_min, run.slope_params.dm_ratio_min):
            bottom.axhline(level, color="tab:green", linestyle=":", linewidth=0.8)
        finite = run.dm_ratio[np.isfinite(run.dm_ratio)]
        if finite.size:
            limit = max(
                4 * run.slope_params.dm_ratio_min, float(np.percentile(np.abs(finite), 99.5))
            )
            bottom.set_ylim(-1.1 * limit, 1.1 * limit)
    for axes in (top, middle, bottom):
        for event in run.events:
            axes.axvline(event.change_index, color="tab:red", linewidth=0.6, alpha=0.6)
        axes.grid(alpha=0.3)
    figure.tight_layout()
    try:
        figure.savefig(path, dpi=120)
    except (OSError, ValueError) as error:  # no such folder, no permission, unknown format
        raise OutputError(path, str(error)) from None
    finally:
        plt.close(figure)


def _draw_events(axes: Axes, run: DetectionRun) -> None:
    """MSL before and after each L event, markers and signature labels for every event."""
    k = run.slope_params.k if run.slope_params is not None else 0
    for event in run.events:
        c = event.change_index
        label = f"{event.kind}({','.join(str(s) for s in event.signature)})"
        if isinstance(event, SlopeChangeEvent) and k:
            for start, stop in ((c - k - 1, c - 1), (c, c + k)):
                x = np.arange(start, stop + 1)
                line = np.polyval(np.polyfit(x, run.signal[start : stop + 1], 1), x)
                axes.plot(x, line, color="tab:orange", linewidth=1.6)
        axes.axvline(event.index, color="tab:red", linestyle=":", linewidth=0.8)
        axes.annotate(
            label,
            (c, run.signal[c]),
            textcoords="offset points",
            xytext=(4, 8),
            fontsize=8,
            color="tab:red",
        )
