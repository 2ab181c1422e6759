"""Each scenario as a task file: its moves as guarded moves that stop at their transitions.

A scenario scripts the flange's moves and lists the contact states they produce; the task does
the same experiment the way a robot programmer would, by skills: each transition of the
scenario's recorded ground truth (settled, between stable states, through an unstable one where
the path goes that way) becomes a guarded move along the move it starts in, at its speed, with
the move's length as ``max_travel_mm``, that ends at that transition (``establish_contact``;
``retreat`` for a transition to N, which goes its whole way). Detection is the F/T sensor's
with the ``derived`` preset, the settings the F/T table was derived with.
"""

from __future__ import annotations

import math
from typing import Any

from dlod.contact import ContactState
from fakes.plant.motion import Move
from fakes.scenarios.ft_replay import TruthTransition, truth_transitions
from fakes.scenarios.recorded import recorded
from fakes.scenarios.scenario import Scenario, ScenarioRun

FEATURES = ("ft.M_abs", "ft.F_abs")


def scenario_task(scenario: Scenario, run: ScenarioRun | None = None) -> dict[str, Any]:
    """The task file (as a dict) of ``scenario``; its transitions from ``run`` (the recorded
    one): one step per ground-truth transition, along the move it happens in."""
    run = run or recorded(scenario)
    steps = [
        _step(k, scenario.moves[index], transition.path[-1])
        for k, (index, transition) in enumerate(_transitions_by_move(scenario, run))
    ]
    material = scenario.material.name
    workpiece: dict[str, Any] = {"material": material, "length_mm": 300, "diameter_mm": 6}
    if material == "hose":
        workpiece["inner_diameter_mm"] = 4
    elif material == "wire":
        workpiece["diameter_mm"] = 1
    return {
        "version": 1,
        "description": f"the {scenario.name} scenario by skills: {scenario.note}",
        "cell": {"name": "simulated-cell", "simulation": scenario.name},
        "workpiece": workpiece,
        "obstacles": [
            {"name": o.name, "kind": "hull", "primitives": [{"name": "F1", "type": "F"}]}
            for o in scenario.obstacles
        ],
        "initial_state": "N",
        "steps": steps,
    }


def _step(index: int, move: Move, after: str) -> dict[str, Any]:
    length_mm = 1000.0 * math.hypot(*move.offset_m)
    direction = [c / math.hypot(*move.offset_m) for c in move.offset_m]
    common = {
        "name": f"to {after} ({index + 1})",
        "direction": direction,
        "speed_mm_s": 1000.0 * move.speed_m_s,
        "accel_mm_s2": 1000.0 * move.acceleration_m_s2,
    }
    detect = {"features": list(FEATURES), "preset": "derived"}
    if after == "N":
        return {"skill": "retreat", **common, "distance_mm": length_mm, "detect": detect}
    return {
        "skill": "establish_contact",
        **common,
        "max_travel_mm": length_mm,
        "detect": detect,
        "expect": after,
    }


def _transitions_by_move(scenario: Scenario, run: ScenarioRun) -> list[tuple[int, TruthTransition]]:
    """Each settled transition (ending in a stable state) with the index of the move it
    starts in."""
    starts = [0.0]
    for move in scenario.moves:
        starts.append(starts[-1] + move.duration_s())
    found = []
    for transition in truth_transitions(run):
        if not transition.in_graph or not ContactState(transition.path[-1]).is_stable:
            continue
        index = max(k for k in range(len(scenario.moves)) if starts[k] <= transition.start_s)
        found.append((index, transition))
    return found
