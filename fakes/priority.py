"""Real-time priority for the fake cell, so that it keeps pace on a busy machine.

A real cell's robot controller and F/T board have processors of their own, and its physics is
the world, which never waits; the fake cell's share the machine with the controller under
test. On a 2-core machine the fakes and dlod used 1.35 to 1.5 cores in the groove task's last
step (the physics alone 0.84), and the physics fell up to 1.3 s behind the wall clock: the
sensor then sees a world that slows down and catches up (``README.md``, hardware in the loop).

``python -m fakes.cell --priority PRIO --physics-priority PHYS`` runs every thread of the cell at
SCHED_FIFO ``PRIO`` and its physics process at ``PHYS``. The order the tests use:

- the physics above everything (60): a physics that waits corrupts what the sensor sees, and
  below the cell's threads and the controller it fell up to 1.3 s behind, above them at most
  0.24 s in 10 of 11 runs;
- the controller, the part under test (``dlod run --realtime``: 50);
- the cell's threads below it (45). Every thread, not only the devices': they share the cell's
  GIL, and a thread at the usual priority that holds it can be kept off the cores by real-time
  threads while the others wait for it. The follower (the thread that records the physics'
  changes of contacts and applies the faults) keeps the truth and the faults on time: at the
  usual priority it once logged the truth 20 s late, and the physics, which then sent its
  events itself, waited on the full pipe until 1.2 s behind (it now sends them from a thread).
  Even at 60, before its events had that thread, the physics once fell 0.67 s behind in step
  3 or 4 of the groove task; whether the pipe held it up was not found out.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator

logger = logging.getLogger(__name__)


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
        logger.warning("fake cell: %s; its threads run at the usual priority", refused)
    try:
        yield
    finally:
        if refused is None:
            os.sched_setscheduler(0, *before)
