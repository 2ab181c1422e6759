"""Real-time scheduling for the control thread, where the service may have it."""

from __future__ import annotations

import ctypes
import os

_MCL_CURRENT, _MCL_FUTURE = 1, 2  # <sys/mman.h>


def enter_realtime(priority: int) -> list[str]:
    """SCHED_FIFO at ``priority`` for the calling thread (children start with the normal
    policy: SCHED_RESET_ON_FORK) and every page locked in memory; what was refused."""
    refused = []
    try:
        policy = os.SCHED_FIFO | os.SCHED_RESET_ON_FORK
        os.sched_setscheduler(0, policy, os.sched_param(priority))
    except OSError as error:
        refused.append(f"SCHED_FIFO {priority}: {error.strerror} (LimitRTPRIO)")
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
        reason = os.strerror(ctypes.get_errno())
        refused.append(f"mlockall: {reason} (LimitMEMLOCK)")
    return refused
