"""Log lines for journald: stderr with ``<N>`` syslog priority prefixes (``sd-daemon(3)``)."""

from __future__ import annotations

import enum
import io
import logging
import sys
from typing import TextIO


class Priority(enum.IntEnum):
    """The syslog priorities dlod uses."""

    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


class Journal:
    """Writes prefixed lines to a stream (stderr by default)."""

    def __init__(self, stream: TextIO | None = None) -> None:
        self.stream = stream or sys.stderr

    def log(self, priority: Priority, text: str) -> None:
        """Each line of ``text`` at ``priority``."""
        for line in text.splitlines() or [""]:
            self.stream.write(f"<{int(priority)}>{line}\n")
        self.stream.flush()

    def take_logging(self, level: int = logging.INFO) -> None:
        """Send the ``logging`` records of every module (the drivers' events) here too."""
        handler = _Handler(self)
        handler.setLevel(level)
        root = logging.getLogger()
        root.addHandler(handler)
        root.setLevel(min(root.level or level, level))


class _Handler(logging.Handler):
    def __init__(self, journal: Journal) -> None:
        super().__init__()
        self.journal = journal

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self.journal.log(_priority(record.levelno), self.format(record))
        except Exception:  # noqa: BLE001 - logging's own rule: a handler never raises
            self.handleError(record)


def _priority(level: int) -> Priority:
    if level >= logging.ERROR:
        return Priority.ERROR
    if level >= logging.WARNING:
        return Priority.WARNING
    return Priority.INFO if level >= logging.INFO else Priority.DEBUG


class JournalOut(io.StringIO):
    """A text stream for a run's progress and report: each complete line goes to the journal
    at INFO and is kept in ``lines`` (the run's result carries them). A ``StringIO`` for its
    type only (what ``dlod run`` writes to is a ``TextIO``): its buffer stays empty."""

    def __init__(self, journal: Journal, prefix: str = "") -> None:
        super().__init__()
        self.journal = journal
        self.prefix = prefix
        self.lines: list[str] = []
        self._partial = ""

    def write(self, text: str) -> int:
        """Buffer ``text``; log the lines it completes."""
        *complete, self._partial = (self._partial + text).split("\n")
        for line in complete:
            self.lines.append(line)
            self.journal.log(Priority.INFO, self.prefix + line)
        return len(text)

    def isatty(self) -> bool:
        return False
