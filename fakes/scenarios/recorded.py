"""Scenario runs kept on disk, and variants of a scenario for held-out evaluation.

A run of every scenario takes minutes; the recognition benchmarks (``bench/derive_ft_table.py``,
``bench/recognition_confusion.py``) read the same runs many times. :func:`recorded` runs a
scenario once and keeps ``truth.jsonl`` and ``wrench.npy`` (:meth:`ScenarioRun.write`) under
``$DLOD_CACHE/runs/`` (default ``~/.cache/dlod/runs``), keyed by a hash of the scenario (moves,
obstacles, material) and of the plant's model and MuJoCo's version: the physics is
deterministic, the files only save the time.

:func:`slower` is the same experiment at a fraction of its speeds (cruise and acceleration):
the same contacts in the same order, at other times and with other force rates, which the
confusion table uses as data the F/T table was not derived from.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np

from dlod.contact import Contact
from fakes.plant.truth import GroundTruth
from fakes.scenarios.scenario import Scenario, ScenarioRun, _cache_dir, _model_key, run


def slower(scenario: Scenario, factor: float) -> Scenario:
    """The scenario with every move's speed and acceleration times ``factor`` (0 < factor)."""
    if not factor > 0:
        raise ValueError(f"a speed factor is positive, not {factor}")
    moves = tuple(
        dataclasses.replace(
            m, speed_m_s=m.speed_m_s * factor, acceleration_m_s2=m.acceleration_m_s2 * factor
        )
        for m in scenario.moves
    )
    return dataclasses.replace(scenario, moves=moves)


def run_key(scenario: Scenario) -> str:
    """A name for this scenario's run: its name and a hash of everything that makes it."""
    text = f"{scenario!r}|{_model_key(scenario.config())}"
    return f"{scenario.name}-{hashlib.sha256(text.encode()).hexdigest()[:12]}"


def recorded(scenario: Scenario, root: Path | None = None) -> ScenarioRun:
    """The scenario's run, from ``root`` (default ``$DLOD_CACHE/runs``) or run and kept there."""
    folder = (root or _cache_dir() / "runs") / run_key(scenario)
    try:
        return load(scenario, folder)
    except (OSError, ValueError, KeyError):
        pass
    result = run(scenario)
    result.write(folder)
    return result


def load(scenario: Scenario, folder: Path) -> ScenarioRun:
    """A run written by :meth:`ScenarioRun.write` (solver warnings are not kept).

    :raises OSError: a file is missing.
    :raises ValueError: a file is malformed.
    """
    wrench = np.load(folder / "wrench.npy")
    if wrench.ndim != 2 or wrench.shape[1] != 7:
        raise ValueError(f"{folder}: wrench.npy is {wrench.shape}, not (n, 7)")
    changes = []
    for line in (folder / "truth.jsonl").read_text().splitlines():
        item = json.loads(line)
        contacts = frozenset(Contact.parse(c) for c in item["contacts"])
        changes.append((float(item["t"]), GroundTruth(contacts)))
    return ScenarioRun(scenario, wrench, changes)


def source_revision(root: Path, paths: tuple[str, ...] = ("dlod", "fakes", "bench")) -> str:
    """``c5f5dac``, or ``c5f5dac + working-tree changes`` when ``paths`` differ from it: for
    the provenance line of a benchmark's output ("unknown" outside a git checkout)."""
    git = shutil.which("git")
    if git is None:
        return "unknown"
    head = subprocess.run(  # noqa: S603 - git itself, fixed arguments
        [git, "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=root, check=False
    ).stdout.strip()
    dirty = subprocess.run(  # noqa: S603 - git itself, fixed arguments
        [git, "status", "--porcelain", *paths],
        capture_output=True,
        text=True,
        cwd=root,
        check=False,
    ).stdout.strip()
    return f"{head or 'unknown'}{' + working-tree changes' if dirty else ''}"
