"""dlod run's progress: step lines when the output is not a terminal, a live panel when it is."""

from __future__ import annotations

import io
import os
import pty

from dlod.skills.progress import Progress
from dlod.skills.runner import StepResult


def result(ok: bool) -> StepResult:
    return StepResult(
        index=0,
        label="step 1 'down'",
        skill="establish_contact",
        transition="N -> E/F",
        expected="E/F",
        ok=ok,
        reason="recognised" if ok else "no transition within 8 mm",
        recognised="E/F" if ok else None,
        duration_s=2.5,
    )


def test_a_pipe_gets_one_line_per_step():
    out = io.StringIO()
    with Progress(out, title="t", steps=["step 1 'down'"]) as progress:
        progress.step_ended(result(False))
    assert out.getvalue() == result(False).line() + "\n"
    assert "FAIL 1 establish_contact" in out.getvalue()
    assert "no transition within 8 mm" in out.getvalue()


def test_a_terminal_gets_the_live_panel():
    leader, follower = pty.openpty()
    with os.fdopen(follower, "w") as terminal:
        with Progress(terminal, title="demo", steps=["step 1 'down'", "step 2 'up'"]) as progress:
            progress.step_ended(result(True))
        terminal.flush()
        drawn = os.read(leader, 65536).decode(errors="replace")
    os.close(leader)
    assert "demo" in drawn
    assert "step 1 'down'" in drawn
    assert "step 2 'up'" in drawn
    assert "E/F" in drawn
