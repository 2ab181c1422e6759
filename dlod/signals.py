"""Ctrl-C and SIGTERM on the event loop: a callback instead of a KeyboardInterrupt.

::

    with on_signals(task.cancel):  # or stop_event.set
        await ...
"""

from __future__ import annotations

import asyncio
import contextlib
import signal
from collections.abc import Callable, Iterator

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
EXIT_INTERRUPTED = 130  # the exit status of a command one of them ended (128 + SIGINT)


@contextlib.contextmanager
def on_signals(callback: Callable[[], object]) -> Iterator[None]:
    """Call ``callback`` on SIGINT or SIGTERM while inside (where the loop can take signals:
    in the main thread; elsewhere nothing is installed)."""
    loop = asyncio.get_running_loop()
    taken = []
    for signum in STOP_SIGNALS:
        try:
            loop.add_signal_handler(signum, callback)
        except (NotImplementedError, RuntimeError, ValueError):  # not the main thread
            continue
        taken.append(signum)
    try:
        yield
    finally:
        for signum in taken:
            loop.remove_signal_handler(signum)
