"""A clock and a wrench source the F/T tests hold in their hands."""

from __future__ import annotations


class Clock:
    """Simulated time in seconds."""

    def __init__(self, start_s: float = 100.0) -> None:
        self.now_s = start_s

    def __call__(self) -> float:
        return self.now_s

    def advance(self, dt_s: float) -> None:
        self.now_s += dt_s


class Load:
    """A wrench source the test sets."""

    def __init__(self) -> None:
        self.wrench = (0.0,) * 6

    def __call__(self) -> tuple[float, ...]:
        return self.wrench
