"""Real-time priority for the fake cell's devices, so that they keep pace on a busy machine.

A real cell's robot controller and F/T board have processors of their own; the fake cell's
share the machine with the controller under test. On a 2-core machine the fakes and dlod need
about 1.5 cores, and at the usual priority the physics fell up to 0.5 s behind the wall clock
in a groove run (``README.md``, hardware in the loop). With ``python -m fakes.cell --priority
PRIO`` the robot's and the F/T board's threads run at SCHED_FIFO ``PRIO`` and the physics at
``PRIO - PHYSICS_BELOW``: the robot's and the board's short answers with deadlines come first,
the physics, which catches up by stepping back to back, next. Pick ``PRIO`` below the
controller's (``dlod run --realtime`` takes 50), which is the part under test. The camera's
rendering stays at the usual priority: at 25 frames a second it would take the physics' core.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator

logger = logging.getLogger(__name__)
PHYSICS_BELOW = 5
"""How far below the robot's and the board's priority the physics runs."""


def enter_fifo(priority: int) -> str | None:
    """SCHED_FIFO at ``priority`` for the calling thread and the threads it starts from now
    on; why it was refused, or None."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as error:
        return f"SCHED_FIFO {priority} refused: {error.strerror}"
    return None


@contextlib.contextmanager
def threads_at_fifo(priority: int | None) -> Iterator[None]:
    """Threads started inside run at SCHED_FIFO ``priority`` (inherited from the calling
    thread, which is back at the usual policy afterwards); None: nothing changes. Refused, it
    warns and they run at the usual policy."""
    if priority is None:
        yield
        return
    before = os.sched_getscheduler(0), os.sched_getparam(0)
    refused = enter_fifo(priority)
    if refused is not None:
        logger.warning("fake cell: %s; the devices run at the usual priority", refused)
    try:
        yield
    finally:
        if refused is None:
            os.sched_setscheduler(0, *before)
