"""Live progress of a task run: a rich panel on a terminal, plain lines otherwise.

On a terminal (``out.isatty()``) a panel redrawn a few times a second shows the running step,
the motion (phase, travel, speed), the newest |M| and |F|, the last recognition and the steps
done; elsewhere (a log, a pipe, journald) each step's line is printed as it ends. Both get the
final report.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, TextIO

from dlod.control.loop import TickContext
from dlod.skills.runner import StepResult

if TYPE_CHECKING:
    from rich.live import Live
    from rich.panel import Panel

REFRESH_S = 0.2  # wall time between redraws of the panel


class Progress:
    """Step lines, or a live panel on a terminal; a loop listener (``__call__``) and the
    runner's ``on_step``."""

    def __init__(self, out: TextIO, *, title: str, steps: Sequence[str]) -> None:
        self.out = out
        self.title = title
        self.steps = list(steps)
        self.done: list[StepResult] = []
        self._live: Live | None = None
        self._drawn_s = 0.0
        self._context: TickContext | None = None
        if out.isatty():
            from rich.console import Console
            from rich.live import Live

            self._live = Live(console=Console(file=out), auto_refresh=False, transient=True)

    def __enter__(self) -> Progress:
        if self._live is not None:
            self._live.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._live is not None:
            self._live.stop()

    def __call__(self, context: TickContext) -> None:
        """After a tick: redraw the panel now and then."""
        self._context = context
        now = time.monotonic()
        if self._live is not None and now - self._drawn_s >= REFRESH_S:
            self._drawn_s = now
            self._live.update(self._panel(), refresh=True)

    def step_ended(self, result: StepResult) -> None:
        """A step's end: its line (plain), or the panel's list (live)."""
        self.done.append(result)
        if self._live is None:
            self.out.write(result.line() + "\n")
            self.out.flush()
        else:
            self._live.update(self._panel(), refresh=True)

    def _panel(self) -> Panel:
        from rich.panel import Panel
        from rich.table import Table

        table = Table.grid(padding=(0, 2))
        for k, name in enumerate(self.steps):
            if k < len(self.done):
                result = self.done[k]
                mark = "[green]ok[/]" if result.ok else "[red]FAIL[/]"
                table.add_row(mark, name, result.recognised or "-", f"{result.duration_s:.1f} s")
            elif k == len(self.done):
                table.add_row("[yellow]>>[/]", name, self._motion(), "")
            else:
                table.add_row("", f"[dim]{name}[/]", "", "")
        return Panel(table, title=self.title)

    def _motion(self) -> str:
        context = self._context
        if context is None:
            return ""
        sampler = context.sampler
        parts = [f"{sampler.phase.value} {sampler.travel:.2f} at {sampler.speed:.2f}"]
        for name in ("ft.M_abs", "ft.F_abs"):
            sample = context.stream.latest(name)
            if sample is not None:
                parts.append(f"{name.split('.')[-1]} {sample.value:.2e}")
        return "  ".join(parts)
