"""Fixtures every driver test may use."""

from __future__ import annotations

import asyncio
import gc
import os
import threading
import time
from collections.abc import AsyncIterator, Iterator

import pytest

LEAK_GRACE_S = 1.0  # threads and sockets a test closed get this long to be gone


OPT_IN = {
    "hardware": "needs real hardware: run with --hardware",
    "long_hil": "minutes in real time, needs a machine the fake cell keeps pace on: --long-hil",
}
"""The markers whose tests run only when asked for, and why they are skipped otherwise."""


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--hardware",
        action="store_true",
        help="also run the tests marked hardware (they need the cell's real devices)",
    )
    parser.addoption(
        "--long-hil",
        action="store_true",
        help="also run the tests marked long_hil (the groove task on the fake cell, 2.5 min)",
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Skip the tests of each opt-in marker unless its option was given."""
    for marker, reason in OPT_IN.items():
        if config.getoption(f"--{marker.replace('_', '-')}"):
            continue
        skip = pytest.mark.skip(reason=reason)
        for item in items:
            if marker in item.keywords:
                item.add_marker(skip)


def open_sockets() -> set[str]:
    """The sockets this process holds, as ``socket:[inode]`` (Linux /proc)."""
    found = set()
    for fd in os.listdir("/proc/self/fd"):
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:  # closed meanwhile (the listing's own fd among them)
            continue
        if target.startswith("socket:"):
            found.add(target)
    return found


@pytest.fixture
async def no_pending_tasks() -> AsyncIterator[None]:
    """Fail the test if it leaves an asyncio task of its loop pending (checked on that loop)."""
    before = asyncio.all_tasks()
    yield
    await asyncio.sleep(0)  # tasks cancelled at the very end get their last step
    current = asyncio.current_task()
    left = asyncio.all_tasks() - before - {current}
    pending = sorted(task.get_name() for task in left if not task.done())
    assert not pending, f"asyncio tasks left pending: {pending}"


@pytest.fixture
def no_leaks(no_pending_tasks: None) -> Iterator[None]:
    """Fail the test if it leaves an asyncio task pending, a thread running or a socket open."""
    threads = set(threading.enumerate())
    sockets = open_sockets()
    yield
    deadline = time.monotonic() + LEAK_GRACE_S
    while True:
        gc.collect()
        left_threads = [t.name for t in threading.enumerate() if t not in threads and t.is_alive()]
        left_sockets = open_sockets() - sockets
        if (not left_threads and not left_sockets) or time.monotonic() > deadline:
            break
        time.sleep(0.02)
    assert not left_threads, f"threads left running: {left_threads}"
    assert not left_sockets, f"sockets left open: {sorted(left_sockets)}"
