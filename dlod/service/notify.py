"""systemd's notification protocol (sd_notify): ``READY=1``, ``STATUS=``, ``WATCHDOG=1``,
``STOPPING=1`` as datagrams to ``$NOTIFY_SOCKET``.

Written here, not taken from a library: the protocol is one ``sendto`` of ``KEY=value`` lines
on a Unix datagram socket (``sd_notify(3)``); systemd's own Python bindings need libsystemd's
headers to build, and the small PyPI clients add nothing to those ten lines. Without
``$NOTIFY_SOCKET`` (not started by systemd) every call does nothing.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping

STATE_WAIT_S = 1.0
"""READY and STOPPING wait this long for room in systemd's queue; STATUS and WATCHDOG, sent
from the control loop, never wait (dropped when the queue is full)."""


class Notifier:
    """Tells systemd how the service is; every method returns whether a message was sent."""

    def __init__(self, environ: Mapping[str, str] | None = None) -> None:
        env = os.environ if environ is None else environ
        self.address = _address(env.get("NOTIFY_SOCKET", ""))
        self.watchdog_interval_s = _watchdog_interval_s(env)
        self._socket: socket.socket | None = None
        if self.address is not None:
            self._socket = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)

    def ready(self, status: str = "") -> bool:
        """The devices are open: systemd starts the units that wait for this one."""
        fields = {"READY": "1", **({"STATUS": status} if status else {})}
        return self.send(wait_s=STATE_WAIT_S, **fields)

    def status(self, text: str) -> bool:
        """One line for ``systemctl status``."""
        return self.send(STATUS=text)

    def watchdog(self) -> bool:
        """The control loop is alive (at least every ``watchdog_interval_s``)."""
        return self.send(WATCHDOG="1")

    def stopping(self, status: str = "") -> bool:
        """The service is shutting down."""
        fields = {"STOPPING": "1", **({"STATUS": status} if status else {})}
        return self.send(wait_s=STATE_WAIT_S, **fields)

    def send(self, wait_s: float = 0.0, **fields: str) -> bool:
        """``KEY=value`` lines in one datagram; False without a socket, or if systemd's queue
        is still full after ``wait_s``."""
        if self._socket is None or self.address is None:
            return False
        text = "\n".join(f"{key}={value}" for key, value in fields.items())
        self._socket.settimeout(wait_s)  # 0.0: never waits
        try:
            self._socket.sendto(text.encode(), self.address)
        except (BlockingIOError, TimeoutError, ConnectionRefusedError, FileNotFoundError):
            return False
        return True

    def close(self) -> None:
        """Close the socket."""
        if self._socket is not None:
            self._socket.close()
            self._socket = None

    def __enter__(self) -> Notifier:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


def _address(text: str) -> str | None:
    """``$NOTIFY_SOCKET``: a path, or ``@name`` for Linux's abstract namespace."""
    if not text:
        return None
    return "\0" + text[1:] if text.startswith("@") else text


def _watchdog_interval_s(env: Mapping[str, str]) -> float | None:
    """Half of ``$WATCHDOG_USEC`` (sd_watchdog_enabled's advice), if it is meant for us."""
    usec, pid = env.get("WATCHDOG_USEC", ""), env.get("WATCHDOG_PID", "")
    if not usec.isdigit() or int(usec) == 0 or (pid and pid != str(os.getpid())):
        return None
    return int(usec) / 2e6
