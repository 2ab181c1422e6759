"""A scenario: a cell, a flange motion and the contact states it should produce; and its run."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import mujoco
import numpy as np

from dlod.contact import parse_contact_expression
from fakes.plant.materials import Material
from fakes.plant.model import PlantConfig, build_mjcf
from fakes.plant.motion import Move, tool_poses
from fakes.plant.obstacles import Obstacle
from fakes.plant.plant import Plant
from fakes.plant.truth import GroundTruth
from fakes.scene import Points

MIN_DWELL_S = 0.05
"""States shorter than this are bounces (an end that hits a face rebounds for a few tens of ms);
the settled sequence leaves them out. truth.jsonl keeps every change."""

SETTLE_STEP_S = 0.5
SETTLED_M = 2e-6
"""The DLO is at rest when its free end moved less than this in the last ``SETTLE_STEP_S``
(the hose creeps for ten seconds before it gets there)."""
SETTLE_MAX_S = 60.0


@dataclass(frozen=True)
class Scenario:
    """One reproducible experiment of the paper's kind."""

    name: str
    row: str  # the Table 2 row it produces, "N->V/F" or "V/F->V/E->N"; "task" for the groove
    material: Material
    obstacles: tuple[Obstacle, ...]
    moves: tuple[Move, ...]
    expected: tuple[str, ...]  # settled states ("N", "V/F"); for the task contact expressions
    pitch_deg: float = 0.0
    note: str = ""  # how the experiment works, for fakes/README.md
    yaw_joint: bool = False  # the tool can turn about the vertical (moves with ``yaw_deg``)
    tilt_joint: bool = False  # the tool can tilt (moves with ``tilt_deg``)
    tilt_axis: tuple[float, float, float] = (0.0, 1.0, 0.0)  # PlantConfig.tilt_axis

    def __post_init__(self) -> None:
        if not self.yaw_joint and any(move.yaw_deg for move in self.moves):
            raise ValueError(f"scenario {self.name}: a move turns the tool, but no yaw_joint")
        if not self.tilt_joint and any(move.tilt_deg for move in self.moves):
            raise ValueError(f"scenario {self.name}: a move tilts the tool, but no tilt_joint")

    def config(self) -> PlantConfig:
        """The plant of this scenario."""
        return PlantConfig(
            material=self.material,
            obstacles=self.obstacles,
            pitch_deg=self.pitch_deg,
            yaw_joint=self.yaw_joint,
            tilt_joint=self.tilt_joint,
            tilt_axis=self.tilt_axis,
        )

    @property
    def obstacle_names(self) -> str:
        """The obstacles, comma-separated."""
        return ",".join(o.name for o in self.obstacles)


@dataclass(frozen=True)
class Unproducible:
    """A Table 2 row the plant cannot produce, and the physical reason."""

    row: str
    reason: str


@dataclass
class ScenarioRun:
    """What a run recorded: the wrench at every physics step and every change of contacts."""

    scenario: Scenario
    wrench: Points  # (n, 7): t (s), Fx, Fy, Fz (N), Tx, Ty, Tz (N·m), sensor frame, noise-free
    changes: list[tuple[float, GroundTruth]] = field(default_factory=list)
    solver_warnings: int = 0

    def settled(self, min_dwell_s: float = MIN_DWELL_S) -> list[GroundTruth]:
        """The contact sets that lasted at least ``min_dwell_s``, repeats merged."""
        end = float(self.wrench[-1, 0]) if len(self.wrench) else 0.0
        times = [t for t, _ in self.changes] + [end]
        lasting = [
            truth
            for j, (_, truth) in enumerate(self.changes)
            if times[j + 1] - times[j] >= min_dwell_s
        ]
        return [truth for j, truth in enumerate(lasting) if j == 0 or truth != lasting[j - 1]]

    def settled_sequence(self, min_dwell_s: float = MIN_DWELL_S) -> list[str]:
        """The states that lasted at least ``min_dwell_s``, repeats merged ("double" for two)."""
        names = [_name(truth) for truth in self.settled(min_dwell_s)]
        return [n for j, n in enumerate(names) if j == 0 or n != names[j - 1]]

    def follows(self, expressions: Sequence[str], min_dwell_s: float = MIN_DWELL_S) -> bool:
        """Whether the settled contact sets, in order, split into runs that match the contact
        expressions one after another (``"N"``, ``"E/E1"``, ``"E/E1 & (E/E2 | E/E3)"``), each
        expression at least one set. A set may match two neighbouring expressions (every set
        that matches ``E/E1 & E/E3`` matches ``E/E1``), so every split is tried."""
        steps = [parse_contact_expression(text) for text in expressions]
        sets = [truth.contacts for truth in self.settled(min_dwell_s)]
        if not steps or not sets or not steps[0].matches(sets[0]):
            return False
        at = {0}  # the steps the sets so far can end in
        for contacts in sets[1:]:
            stay = {j for j in at if steps[j].matches(contacts)}
            advance = {j + 1 for j in at if j + 1 < len(steps) and steps[j + 1].matches(contacts)}
            at = stay | advance
        return len(steps) - 1 in at

    def write(self, out: Path) -> None:
        """``truth.jsonl`` (one line per change) and ``wrench.npy`` into ``out``."""
        out.mkdir(parents=True, exist_ok=True)
        with (out / "truth.jsonl").open("w") as file:
            for t, truth in self.changes:
                file.write(json.dumps({"t": round(t, 6), **truth.to_dict()}) + "\n")
        np.save(out / "wrench.npy", self.wrench)


@dataclass(frozen=True)
class Rest:
    """The DLO at rest, hanging free from the clamp at the start pose."""

    state: Points  # Plant.state(): the same for every obstacle layout
    points_w_m: Points  # (n, 3) centre line, clamp to free end
    radius_m: float  # half the DLO's height: its radius, half the thickness of a strip

    def height_at(self, x_m: float) -> float:
        """Height of the centre line where it passes ``x_m`` (world x, m)."""
        order = np.argsort(self.points_w_m[:, 0])
        return float(np.interp(x_m, self.points_w_m[order, 0], self.points_w_m[order, 2]))

    def below(self, x_m: float, gap_m: float) -> float:
        """The height ``gap_m`` under the DLO's underside where it passes ``x_m``."""
        return self.height_at(x_m) - self.radius_m - gap_m

    def above(self, x_m: float, gap_m: float) -> float:
        """The height ``gap_m`` over the DLO's top where it passes ``x_m``."""
        return self.height_at(x_m) + self.radius_m + gap_m

    @property
    def tip_w_m(self) -> Points:
        """The free end."""
        tip: Points = self.points_w_m[-1]
        return tip


@cache
def rest(
    material: Material,
    pitch_deg: float = 0.0,
    yaw_joint: bool = False,
    tilt_joint: bool = False,
    tilt_axis: tuple[float, float, float] = (0.0, 1.0, 0.0),
) -> Rest:
    """The DLO come to rest without obstacles: every scenario starts from it.

    Settling takes seconds of computing (the hose creeps for ten seconds of simulated time),
    so the result is kept in ``$DLOD_CACHE`` (default ``~/.cache/dlod``) under a hash of the
    MuJoCo model and version: the physics is deterministic, the file only saves the time. A
    plant with a yaw (or tilt) joint has a state of its own (one more joint), so a rest of its own.
    """
    config = PlantConfig(
        material=material,
        pitch_deg=pitch_deg,
        yaw_joint=yaw_joint,
        tilt_joint=tilt_joint,
        tilt_axis=tilt_axis,
    )
    path = _cache_dir() / f"rest-{_model_key(config)}.npz"
    try:
        with np.load(path) as saved:
            return Rest(saved["state"], saved["points"], material.outer_radius_m)
    except (OSError, KeyError, ValueError):
        pass
    plant = _settled(config)
    found = Rest(plant.state(), plant.dlo_points_w_m(), material.outer_radius_m)
    _save(path, {"state": found.state, "points": found.points_w_m})
    return found


def _settled(config: PlantConfig) -> Plant:
    plant = Plant(config)
    moved = np.inf
    while moved > SETTLED_M:
        if plant.time_s > SETTLE_MAX_S:
            raise RuntimeError(f"{config.material.name} does not come to rest in {SETTLE_MAX_S} s")
        before = plant.dlo_points_w_m()[-1]
        plant.advance(SETTLE_STEP_S)
        moved = float(np.linalg.norm(plant.dlo_points_w_m()[-1] - before))
    return plant


def _cache_dir() -> Path:
    return Path(os.environ.get("DLOD_CACHE", Path.home() / ".cache" / "dlod"))


def _model_key(config: PlantConfig) -> str:
    text = f"{build_mjcf(config)}|{mujoco.__version__}|{SETTLED_M}|{SETTLE_STEP_S}"
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _save(path: Path, arrays: dict[str, Points]) -> None:
    """Write atomically; a cache that cannot be written is only slower."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, suffix=".npz", delete=False) as file:
            np.savez(file, allow_pickle=False, **arrays)
        os.replace(file.name, path)
    except OSError:
        pass


def start(scenario: Scenario) -> Plant:
    """The scenario's plant with the DLO at rest (obstacles are placed clear of it)."""
    plant = Plant(scenario.config())
    at = rest(
        scenario.material,
        scenario.pitch_deg,
        scenario.yaw_joint,
        scenario.tilt_joint,
        scenario.tilt_axis,
    )
    plant.restore(at.state)
    if plant.raw_contacts():
        raise ValueError(f"scenario {scenario.name}: an obstacle touches the DLO at rest")
    return plant


StepObserver = Callable[[float, Plant], None]
"""Called after every physics step with the scenario time (s) and the plant."""


def run(
    scenario: Scenario, realtime: bool = False, observer: StepObserver | None = None
) -> ScenarioRun:
    """Start at rest, then drive the flange through the moves; paced to the wall clock if asked."""
    plant = start(scenario)
    period = plant.model.opt.timestep
    moves = list(scenario.moves)
    total = round(sum(m.duration_s() for m in moves) / period)
    wrench = np.empty((total, 7))
    result = ScenarioRun(scenario, wrench)
    start_wall, start_sim = time.monotonic(), plant.time_s
    last: GroundTruth | None = None
    yaw, tilt = plant.yaw_target_rad(), plant.tilt_target_rad()
    for k, (target, yaw_rad, tilt_rad) in enumerate(
        tool_poses(plant.flange_target_w_m(), moves, period, yaw, tilt)
    ):
        if k >= total:
            break
        plant.command_flange(
            target,
            yaw_rad if scenario.yaw_joint else None,
            tilt_rad if scenario.tilt_joint else None,
        )
        plant.step()
        wrench[k, 0] = plant.time_s - start_sim
        wrench[k, 1:] = plant.wrench_sensor()
        truth = plant.ground_truth()
        if last is None or truth.contacts != last.contacts:
            result.changes.append((wrench[k, 0], truth))
            last = truth
        if observer is not None:
            observer(float(wrench[k, 0]), plant)
        if realtime:
            _pace(start_wall + wrench[k, 0])
    result.wrench = wrench[: k + 1]
    result.solver_warnings = plant.solver_warnings
    return result


def _pace(deadline: float) -> None:
    delay = deadline - time.monotonic()
    if delay > 0:
        time.sleep(delay)


def _name(truth: GroundTruth) -> str:
    state = truth.state
    return state.value if state is not None else "double"
