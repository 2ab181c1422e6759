"""Running a scenario's task (``fakes.scenarios.tasks``) on the simulated cell, and judging it.

``python -m fakes.scenarios.skills [NAME ...] [--markdown]`` runs every scenario (or those
named) as a task of guarded moves, in simulated time, and prints per step its skill, the
expected state, the recognised one, the ground truth at the step's end, the overshoot and the
result (``ok`` only when the recognised state is the truth); ``docs/skills.md`` keeps its
output. ``--step-servos``: the simulated servos take each robot cycle's target as a step
instead of interpolating it over the cycle (``fakes.sim.SimCell``).
``tests/test_skill_scenarios.py`` asserts on the scenarios that pass.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass

from dlod.control.safety import ControlConfig
from dlod.skills.runner import StepResult, TaskReport, TaskRunner
from dlod.skills.task_file import parse_task
from fakes.scenarios.catalog import scenarios
from fakes.scenarios.scenario import Scenario
from fakes.scenarios.tasks import scenario_task
from fakes.sim import SimCell


@dataclass
class SkillRun:
    """A scenario's task run: the task, its report, the cell (with its truth)."""

    scenario: Scenario
    task: dict[str, object]
    report: TaskReport
    cell: SimCell

    @property
    def expected(self) -> list[str]:
        """The state each step should end in (a move_keeping's: the one it keeps)."""
        steps = self.task["steps"]
        assert isinstance(steps, list)  # noqa: S101 - built by scenario_task
        states, state = [], str(self.task["initial_state"])
        for step in steps:
            state = state if step["skill"] == "move_keeping" else str(step.get("expect", "N"))
            states.append(state)
        return states

    @property
    def recognised(self) -> list[str | None]:
        """The state recognition believes in after each step run: what it recognised, or for a
        move_keeping that saw no transition, the state it kept."""
        return [
            self.expected[r.index] if r.skill == "move_keeping" and r.ok else r.recognised
            for r in self.report.steps
        ]

    @property
    def followed(self) -> bool:
        """Every step succeeded, and recognised what the truth says at its end."""
        return self.report.ok and all(
            state is not None and state == r.truth
            for state, r in zip(self.recognised, self.report.steps, strict=True)
        )


async def run_skills(scenario: Scenario, *, fine_interpolation: bool = True) -> SkillRun:
    """Run the scenario's task on its simulated cell (``SimCell``'s ``fine_interpolation``)."""
    task = scenario_task(scenario)
    loaded = parse_task(json.dumps(task))
    cell = SimCell(scenario, fine_interpolation=fine_interpolation)
    runner = TaskRunner(
        cell.control_loop(ControlConfig()),
        material=scenario.material.name,
        truth=lambda t: _state(cell, t),
    )
    report = await runner.run(loaded.model)
    return SkillRun(scenario, task, report, cell)


def _state(cell: SimCell, t_s: float) -> str:
    state = cell.truth_at(t_s).state
    return "double" if state is None else state.value


def table(runs: Sequence[SkillRun], markdown: bool = False) -> str:
    """One row per step of every run."""
    head = "| scenario | step | skill | expected | recognised | truth | overshoot mm | result |"
    lines = [head, "|---|---|---|---|---|---|---|---|"] if markdown else []
    for run in runs:
        steps = run.task["steps"]
        assert isinstance(steps, list)  # noqa: S101 - built by scenario_task
        for k, expected in enumerate(run.expected):
            result = run.report.steps[k] if k < len(run.report.steps) else None
            recognised = run.recognised[k] if result else None
            cells = [
                run.scenario.name,
                str(k + 1),
                str(steps[k]["skill"]),
                expected,
                (recognised or "-") if result else "not run",
                (result.truth or "-") if result else "-",
                f"{result.overshoot:.2f}" if result and result.overshoot is not None else "-",
                _verdict(result, recognised) if result else "-",
            ]
            lines.append("| " + " | ".join(cells) + " |" if markdown else "  ".join(cells))
    followed = sum(r.followed for r in runs)
    lines.append(f"\nfollowed to the end, recognised = truth at every step: {followed}/{len(runs)}")
    return "\n".join(lines)


def _verdict(result: StepResult, recognised: str | None) -> str:
    """``ok`` only for a step that succeeded and recognised the truth."""
    if not result.ok:
        return f"failed: {result.reason[:70]}"
    if recognised is None:
        return "succeeded, nothing recognised"
    if recognised != result.truth:
        return f"succeeded, but recognised {recognised}, truth {result.truth}"
    return "ok"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fakes.scenarios.skills")
    parser.add_argument("names", nargs="*", help="scenarios (default: all)")
    parser.add_argument("--markdown", action="store_true")
    parser.add_argument(
        "--step-servos",
        action="store_true",
        help="the simulated servos take each cycle's target as a step (see fakes.sim.SimCell)",
    )
    args = parser.parse_args(argv)
    found = scenarios()
    names = args.names or list(found)
    fine = not args.step_servos
    runs = [asyncio.run(run_skills(found[name], fine_interpolation=fine)) for name in names]
    sys.stdout.write(table(runs, args.markdown) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
