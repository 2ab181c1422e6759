"""Real-time scheduling for the control process's threads, where the service may have it."""

from __future__ import annotations

import ctypes
import os
import threading

_MCL_CURRENT, _MCL_FUTURE = 1, 2  # <sys/mman.h>
DEFAULT_RT_PRIORITY = 50


def enter_realtime(priority: int) -> list[str]:
    """SCHED_FIFO at ``priority`` for every thread the process has now, and every page locked
    in memory; what was refused. Threads and processes started later get the normal policy
    (SCHED_RESET_ON_FORK, which Linux applies to threads too): the vision worker and the
    recorder's child never run at real-time priority, so call this once the devices are open.

    Every thread, not only the control loop's: the F/T driver's reader thread hands each CAN
    frame to the loop, which stamps it, so a reader starved by the machine's other processes
    ages the samples as much as a starved loop would (``ft_max_age_s`` trips either way).
    """
    refused = []
    policy = os.SCHED_FIFO | os.SCHED_RESET_ON_FORK
    for thread_id in _thread_ids():
        try:
            os.sched_setscheduler(thread_id, policy, os.sched_param(priority))
        except ProcessLookupError:  # the thread ended meanwhile
            continue
        except OSError as error:
            refused.append(f"SCHED_FIFO {priority}: {error.strerror} (LimitRTPRIO)")
            break
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
        reason = os.strerror(ctypes.get_errno())
        refused.append(f"mlockall: {reason} (LimitMEMLOCK)")
    return refused


def _thread_ids() -> list[int]:
    """The calling thread first, then the process's other threads (Linux: /proc/self/task)."""
    own = 0  # sched_setscheduler's "the calling thread"
    try:
        others = [int(name) for name in os.listdir("/proc/self/task")]
    except OSError:
        return [own]
    return [own, *(tid for tid in others if tid != threading.get_native_id())]
