"""Each scenario as a task file: its moves as guarded moves that stop at their transitions.

A scenario scripts the flange's moves and lists the contact states they produce; the task does
the same experiment the way a robot programmer would, by skills. Each move becomes, in order:

- for each transition of the scenario's recorded ground truth that starts in it (settled,
  between stable states, through an unstable one where the path goes that way), a guarded move
  along it, at its speed, that ends at that transition (``establish_contact``; ``retreat`` for
  a transition to N, which goes the rest of the move). Its ``max_travel_mm`` is the rest of the
  move plus the travel the detection may take (:func:`stop_mm`): room to see a transition near
  the move's end;
- then the rest of the move (``move_keeping``, which keeps the state): after a contact, the
  press on to the scenario's depth; a move without a transition, whole. The guarded move is
  taken to stop :func:`stop_mm` past where the truth's transition begins, so the press on
  reaches the scenario's depth less what the move stopped short of that bound.

The scenario is followed up to its first transition out of the graph (a double contact), which
a single contact's steps cannot express, or to its first move that turns or tilts the tool
(turns and tilts about a contact are not steps of this conversion). Detection is the F/T
sensor's with the ``derived`` preset, the settings the F/T table was derived with.
"""

from __future__ import annotations

import math
from typing import Any

from dlod.contact import ContactState
from dlod.control.safety import ControlConfig
from dlod.skills.recognition import FT_DETECTION, RecognitionConfig
from fakes.plant.motion import Move
from fakes.scenarios.ft_replay import TruthTransition, truth_transitions
from fakes.scenarios.recorded import recorded
from fakes.scenarios.scenario import Scenario, ScenarioRun

FEATURES = ("ft.M_abs", "ft.F_abs")
TICK_S = 0.01


def scenario_task(scenario: Scenario, run: ScenarioRun | None = None) -> dict[str, Any]:
    """The task file (as a dict) of ``scenario``; its transitions from ``run`` (the recorded
    one): per move, a step per ground-truth transition in it, then the rest of the move."""
    run = run or recorded(scenario)
    cut_s = _left_graph_s(run)
    by_move = _transitions_by_move(scenario, run, cut_s)
    material = scenario.material.name
    steps: list[dict[str, Any]] = []
    state = "N"
    for index, move in enumerate(scenario.moves):
        start_s = _start_s(scenario, index)
        if start_s > cut_s or move.yaw_deg or move.tilt_deg:
            break  # out of the graph, or a turn or tilt of the tool: no step for it here
        transitions = by_move.get(index, [])
        whole = start_s + move.duration_s() <= cut_s
        steps += _move_steps(move, transitions, start_s, material, state if whole else None)
        state = transitions[-1].path[-1] if transitions else state
    for k, step in enumerate(steps):
        step["name"] = f"{step['name']} ({k + 1})"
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


def stop_mm(speed_mm_s: float, material: str) -> float:
    """mm past a transition a guarded move stops within: at speed until the recogniser's wait
    (its detectors' latency and the grouping window, and two ticks) is over, then the stop
    ramp (``tests/test_skill_scenarios.py`` asserts the overshoot within it)."""
    wait_s = FT_DETECTION[material].latency_s + RecognitionConfig().group_window_s + 2 * TICK_S
    return speed_mm_s * wait_s + speed_mm_s**2 / (2 * ControlConfig().stop_decel_mm_s2)


def _move_steps(
    move: Move,
    transitions: list[TruthTransition],
    start_s: float,
    material: str,
    state: str | None,
) -> list[dict[str, Any]]:
    """The guarded moves to the move's transitions, then a move_keeping for the rest of it
    (unless ``state``, the one the move starts in, is None: the truth leaves the graph)."""
    length_mm = 1000.0 * math.hypot(*move.offset_m)
    speed_mm_s = 1000.0 * move.speed_m_s
    common = {
        "direction": [float(c) / math.hypot(*move.offset_m) for c in move.offset_m],
        "speed_mm_s": speed_mm_s,
        "accel_mm_s2": 1000.0 * move.acceleration_m_s2,
        "detect": {"features": list(FEATURES), "preset": "derived"},
    }
    steps = []
    at_mm = 0.0  # where the gripper is along the move
    for transition in transitions:
        after = transition.path[-1]
        rest_mm = length_mm - at_mm
        if after == "N":
            steps.append(_step("retreat", after, common, distance_mm=rest_mm))
            at_mm = length_mm
            continue
        travel_mm = rest_mm + stop_mm(speed_mm_s, material)
        steps.append(_step("establish_contact", after, common, max_travel_mm=travel_mm))
        steps[-1]["expect"] = after
        change_mm = 1000.0 * move.position_m(transition.start_s - start_s)
        at_mm = max(at_mm, change_mm) + stop_mm(speed_mm_s, material)
    rest_mm = length_mm - at_mm
    ramps_mm = speed_mm_s**2 / (1000.0 * move.acceleration_m_s2)  # to cruise and back
    if state is not None and rest_mm > ramps_mm:
        kept = transitions[-1].path[-1] if transitions else state
        steps.append(_step("move_keeping", kept, common, distance_mm=rest_mm))
    return steps


def _step(skill: str, after: str, common: dict[str, Any], **travel: float) -> dict[str, Any]:
    verb = "keep" if skill == "move_keeping" else "to"
    return {"skill": skill, "name": f"{verb} {after}", **common, **travel}


def _start_s(scenario: Scenario, index: int) -> float:
    """When move ``index`` starts (the moves and their pauses before it)."""
    return sum(move.duration_s() for move in scenario.moves[:index])


def _move_at(scenario: Scenario, t_s: float) -> int:
    """The index of the move (with its pause) going on at ``t_s``."""
    starts = [_start_s(scenario, k) for k in range(len(scenario.moves))]
    return max(k for k, start in enumerate(starts) if start <= t_s)


def _left_graph_s(run: ScenarioRun) -> float:
    """When the truth first leaves the graph (a double contact); inf if it never does."""
    out = [t.start_s for t in truth_transitions(run) if not t.in_graph]
    return out[0] if out else math.inf


def _transitions_by_move(
    scenario: Scenario, run: ScenarioRun, cut_s: float
) -> dict[int, list[TruthTransition]]:
    """Each settled transition (ending in a stable state) before ``cut_s``, by the index of the
    move it starts in."""
    found: dict[int, list[TruthTransition]] = {}
    for transition in truth_transitions(run):
        if transition.start_s >= cut_s:
            break
        if transition.in_graph and ContactState(transition.path[-1]).is_stable:
            found.setdefault(_move_at(scenario, transition.start_s), []).append(transition)
    return found
