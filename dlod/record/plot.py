"""The plot of a task run from its recording: |M| with the detected changes, the steps and the
states (recognised, and the ground truth when simulated), like the paper's Figures 9 and 12
over a whole task.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from dlod.errors import MissingExtraError, OutputError
from dlod.record.reader import Recording, read_recording
from dlod.record.schema import EVENTS, STATE, TRUTH, feature_topic

if TYPE_CHECKING:
    from matplotlib.axes import Axes

STATE_COLOURS = {
    "N": "#ffffff",
    "V/F": "#fde0c5",
    "V/E": "#fbb4b9",
    "E/E": "#c6dbef",
    "E/F": "#c7e9c0",
    "E/V": "#dadaeb",
    "double": "#fff2ae",
}


def plot_task_run(
    path: Path | str, out: Path | str, *, feature: str = "ft.M_abs", title: str = ""
) -> None:
    """Draw ``feature`` over time with the events, the steps' ends and the true states.

    :raises MissingExtraError: without matplotlib.
    :raises OutputError: if the file cannot be written.
    :raises ~dlod.errors.RecordingFileError: if the recording cannot be read.
    """
    try:
        import matplotlib as mpl

        mpl.use("Agg")
        from matplotlib import pyplot as plt
    except ImportError:
        raise MissingExtraError("the plot", "plot", "matplotlib") from None
    recording = read_recording(path, [feature_topic(feature), EVENTS, STATE, TRUTH])
    t, value = _series(recording, feature)
    figure, (signal, states) = plt.subplots(
        2, 1, sharex=True, figsize=(11, 5.5), gridspec_kw={"height_ratios": [4, 1]}
    )
    t0 = float(t[0]) if len(t) else 0.0
    signal.plot(t - t0, value * 1e3, color="black", linewidth=0.8, label=f"{feature} (mN·m)")
    _events(signal, recording, feature, t0)
    _steps(signal, recording, t0)
    _truth(states, recording, t0, float(t[-1] - t0) if len(t) else 1.0)
    signal.set_ylabel("|M| (mN·m)" if feature == "ft.M_abs" else feature)
    signal.legend(loc="upper left", fontsize=8)
    signal.set_title(title or str(path))
    states.set_xlabel("time (s)")
    states.set_yticks([])
    states.set_ylabel("truth", rotation=0, labelpad=20)
    figure.tight_layout()
    try:
        figure.savefig(out, dpi=110)
    except OSError as error:
        raise OutputError(out, str(error)) from error
    finally:
        plt.close(figure)


def _series(recording: Recording, feature: str) -> tuple[np.ndarray, np.ndarray]:
    rows = [
        (m.data["stamp_s"], m.data["value"])
        for m in recording.of(feature_topic(feature))
        if m.data.get("value") is not None
    ]
    if not rows:
        return np.zeros(0), np.zeros(0)
    array = np.array(rows, dtype=float)
    return array[:, 0], array[:, 1]


def _events(axes: Axes, recording: Recording, feature: str, t0: float) -> None:
    first = True
    for message in recording.of(EVENTS):
        data = message.data
        if data.get("feature") != feature or data.get("change_t_s") is None:
            continue
        label = "detected change" if first else None
        axes.axvline(data["change_t_s"] - t0, color="tab:red", linewidth=0.8, label=label)
        signature = "".join("+" if s > 0 else "-" if s < 0 else "0" for s in data["signature"])
        axes.annotate(
            f"{data['kind']}({signature})",
            (data["change_t_s"] - t0, 1.0),
            xycoords=("data", "axes fraction"),
            fontsize=7,
            color="tab:red",
            rotation=90,
            va="top",
        )
        first = False


def _steps(axes: Axes, recording: Recording, t0: float) -> None:
    first = True
    for message in recording.of(STATE):
        data = message.data
        t = data["stamp_s"] - t0
        label = "end of a step" if first else None
        colour = "tab:blue" if data.get("motion") != "fault" else "tab:orange"
        axes.axvline(t, color=colour, linestyle="--", linewidth=1.0, label=label)
        text = f"{data.get('task_step') or ''}: {data.get('contact_state') or '-'}"
        axes.annotate(
            text,
            (t, 0.02),
            xycoords=("data", "axes fraction"),
            fontsize=7,
            color=colour,
            rotation=90,
            ha="right",
        )
        first = False


def _truth(axes: Axes, recording: Recording, t0: float, end: float) -> None:
    changes = [(m.data["stamp_s"] - t0, m.data) for m in recording.of(TRUTH)]
    for k, (t, data) in enumerate(changes):
        t_next = changes[k + 1][0] if k + 1 < len(changes) else end
        state = str(data.get("state"))
        colour = STATE_COLOURS.get(state, "#eeeeee")
        axes.axvspan(t, t_next, color=colour, linewidth=0)
        if k > 0:
            axes.axvline(t, color="white", linewidth=0.5)  # a change within one state's colour
        label = contacts_label(data.get("contacts", []))
        if t_next - t > 0.02 * max(end, 1e-9):
            axes.text((t + t_next) / 2, 0.5, label, ha="center", va="center", fontsize=7)
        elif k == len(changes) - 1:  # where the run ended: labelled however short
            axes.text(end, 0.5, f"{label} ", ha="right", va="center", fontsize=7)
    axes.set_xlim(0, end)


def contacts_label(contacts: Sequence[str]) -> str:
    """``E/groove.F1 & V/groove.F2`` as ``E/F1 & V/F2`` (the obstacle left out), or ``N``."""
    short = [_without_obstacle(contact) for contact in contacts]
    return " & ".join(short) or "N"


def _without_obstacle(contact: str) -> str:
    kind, _, primitive = contact.rpartition("/")
    name = primitive.rsplit(".", 1)[-1]
    return f"{kind}/{name}" if kind else name
