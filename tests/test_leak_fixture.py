"""The leak fixture catches what it should: an open socket, a running thread."""

from __future__ import annotations

import asyncio
import socket
import threading
from collections.abc import Iterator

import pytest

from tests import conftest
from tests.conftest import open_sockets


def test_open_sockets_sees_a_socket_and_its_close():
    before = open_sockets()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    assert len(open_sockets() - before) == 1
    sock.close()
    assert open_sockets() - before == set()


def test_a_clean_test_passes(no_leaks):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM):
        pass
    thread = threading.Thread(target=lambda: None)
    thread.start()
    thread.join()


def _leak_check() -> Iterator[None]:
    """The fixture's generator, run by hand so that its failure can be caught."""
    generator: Iterator[None] = conftest.no_leaks.__wrapped__(None)  # type: ignore[attr-defined]
    return generator


def test_the_fixture_fails_on_a_leaked_thread():
    stop = threading.Event()
    check = _leak_check()
    next(check)
    thread = threading.Thread(target=stop.wait, name="leaky")
    thread.start()
    try:
        with pytest.raises(AssertionError, match="threads left running: \\['leaky'\\]"):
            next(check)
    finally:
        stop.set()
        thread.join()


def test_the_fixture_fails_on_a_leaked_socket():
    check = _leak_check()
    next(check)
    with (
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM),
        pytest.raises(AssertionError, match="sockets left open"),
    ):
        next(check)


async def test_the_fixture_fails_on_a_pending_task():
    check = conftest.no_pending_tasks.__wrapped__()  # type: ignore[attr-defined]
    await check.__anext__()
    stop = asyncio.Event()
    task = asyncio.get_running_loop().create_task(stop.wait(), name="forgotten")
    try:
        with pytest.raises(AssertionError, match="asyncio tasks left pending: \\['forgotten'\\]"):
            await check.__anext__()
    finally:
        stop.set()
        await task
