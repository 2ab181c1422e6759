"""Real-time priority for the fake cell's devices, so that they keep pace on a busy machine.

A real cell's robot controller and F/T board have processors of their own; the fake cell's
share the machine with the controller under test. On a 2-core machine the fakes and dlod need
about 1.5 cores, and at the usual priority the physics fell up to 0.5 s behind the wall clock
in a groove run (``README.md``, hardware in the loop). With ``python -m fakes.cell --priority
PRIO`` every thread of the cell runs at SCHED_FIFO ``PRIO`` and the physics at ``PRIO -
PHYSICS_BELOW``: the robot's and the F/T board's short answers with deadlines come first, the
physics, which catches up by stepping back to back, next. Pick ``PRIO`` below the controller's
(``dlod run --realtime`` takes 50), which is the part under test.

Every thread, not only the devices': they share the cell's GIL. A thread at the usual priority
that holds it while real-time threads take both cores stalls the others: in a run with the
main thread at the usual priority the fake robot fell 93 ms behind (7 ticks). And the follower (the
thread that records the physics' changes of contacts and applies the faults) is in the chain:
when it falls behind, the physics' events pipe fills and the physics waits for it. At the usual
priority it once logged the truth 20 s late, and the physics fell 1.2 s behind.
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
