"""The wrist wrench of scenarios with their ground truth, as a PNG (``fakes/README.md``'s plot).

    python -m fakes.scenarios.plot --out fakes/wrench.png [NAME ...]

Without names: a V/F press (``end-onto-face``) and a slide-off (``end-slides-off-side``, the
paper's Figure 10). One column per scenario: the force Fz and the moment Ty (sensor frame),
tared at the start, with the settled contact states shaded.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import matplotlib as mpl

mpl.use("Agg")
from matplotlib import pyplot as plt
from matplotlib.axes import Axes

from fakes.scenarios.catalog import scenarios
from fakes.scenarios.scenario import MIN_DWELL_S, ScenarioRun, run

DEFAULT = ("end-onto-face", "end-slides-off-side")
SHADES = {"N": "white", "V/F": "#dbe9f6", "V/E": "#fde0c5", "E/E": "#d9f0d3", "E/F": "#e7d4e8"}


def main(argv: Sequence[str] | None = None) -> None:
    """Run the scenarios and write the figure."""
    parser = argparse.ArgumentParser(prog="python -m fakes.scenarios.plot", description=__doc__)
    parser.add_argument("names", nargs="*", default=list(DEFAULT))
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    found = scenarios()
    runs = [run(found[name]) for name in args.names]
    figure, axes = plt.subplots(2, len(runs), figsize=(5.5 * len(runs), 5.5), squeeze=False)
    for column, result in enumerate(runs):
        _plot(result, axes[0, column], axes[1, column])
    figure.tight_layout()
    figure.savefig(args.out, dpi=110)


def _plot(result: ScenarioRun, force: Axes, moment: Axes) -> None:
    t = result.wrench[:, 0]
    tared = result.wrench[:, 1:] - result.wrench[0, 1:]
    force.plot(t, 1000 * tared[:, 2], color="black", linewidth=0.8)
    moment.plot(t, 1000 * tared[:, 4], color="black", linewidth=0.8)
    force.set_title(
        f"{result.scenario.name} ({result.scenario.material.name}): {result.scenario.row}"
    )
    force.set_ylabel("Fz - Fz(0) (mN)")
    moment.set_ylabel("Ty - Ty(0) (mN·m)")
    moment.set_xlabel("t (s)")
    for axes in (force, moment):
        _shade_states(result, axes)
    force.legend(loc="best", fontsize=7)


def _shade_states(result: ScenarioRun, axes: Axes) -> None:
    end = float(result.wrench[-1, 0])
    changes = result.changes
    labelled = set()
    for j, (start, truth) in enumerate(changes):
        stop = changes[j + 1][0] if j + 1 < len(changes) else end
        name = truth.to_dict()["state"]
        if stop - start < MIN_DWELL_S or not isinstance(name, str):
            continue
        label = None if name in labelled else name
        labelled.add(name)
        axes.axvspan(start, stop, color=SHADES.get(name, "#eeeeee"), label=label, linewidth=0)


if __name__ == "__main__":
    main()
