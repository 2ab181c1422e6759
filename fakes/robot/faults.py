"""Faults of the controller's own sends, and the plan that turns them into send times.

Cycles are numbered from 0 at the controller's first datagram (the RSI 2 empty frame, when
configured, is cycle 0). A fault is active on ``cycles`` cycles from ``first_cycle`` on, each
with ``probability`` (drawn from the seeded generator, so runs repeat).

The spec string of :func:`parse_send_faults` (for command lines) is a comma-separated list of
``KIND[=MS]@FIRST[:COUNT][~PROBABILITY]``; COUNT ``*`` means to the end::

    drop@100:5, delay=30@200, jitter=2@0:*, silence@500:50, duplicate@10~0.5, reorder@20
"""

from __future__ import annotations

import enum
import math
import random
import re
from collections.abc import Sequence
from dataclasses import dataclass

REORDER_GAP_S = 1e-4
"""A reordered datagram leaves this long after the next cycle's one."""


class SendFaultKind(enum.Enum):
    """What goes wrong with a cycle's ``<Rob>``."""

    DROP = "drop"  # the datagram is lost
    DELAY = "delay"  # it leaves ``amount_s`` late (past the next cycle if longer than one)
    DUPLICATE = "duplicate"  # it leaves twice, back to back
    REORDER = "reorder"  # it leaves just after the next cycle's datagram
    JITTER = "jitter"  # it leaves up to ``amount_s`` late, uniformly drawn
    SILENCE = "silence"  # the link is down: nothing leaves, answers that arrive are lost


@dataclass(frozen=True)
class SendFault:
    """One fault, active on a stretch of cycles."""

    kind: SendFaultKind
    first_cycle: int = 0
    cycles: int | None = 1  # None: to the end of the run
    amount_s: float = 0.0  # DELAY: how late; JITTER: the maximum
    probability: float = 1.0

    def __post_init__(self) -> None:
        if self.first_cycle < 0 or (self.cycles is not None and self.cycles < 1):
            raise ValueError(f"a fault needs first_cycle >= 0 and cycles >= 1: {self}")
        if not (math.isfinite(self.amount_s) and self.amount_s >= 0):
            raise ValueError(f"amount_s must be finite and >= 0: {self}")
        if not 0.0 <= self.probability <= 1.0:
            raise ValueError(f"probability must be in [0, 1]: {self}")
        if self.kind in (SendFaultKind.DELAY, SendFaultKind.JITTER) and self.amount_s == 0:
            raise ValueError(f"{self.kind.value} needs an amount: {self}")

    def covers(self, cycle: int) -> bool:
        """Whether ``cycle`` is in this fault's stretch."""
        if cycle < self.first_cycle:
            return False
        return self.cycles is None or cycle < self.first_cycle + self.cycles


class SendPlan:
    """When each cycle's datagram leaves, as offsets from the cycle's start."""

    def __init__(self, faults: Sequence[SendFault], cycle_s: float, seed: int = 0) -> None:
        self._faults = tuple(faults)
        self._cycle_s = cycle_s
        self._rng = random.Random(seed)  # noqa: S311 (fault injection, not cryptography)
        self._silent_cycle = -1

    def offsets_s(self, cycle: int) -> list[float]:
        """Send offsets of ``cycle``'s datagram (empty: it never leaves); call once per cycle."""
        offsets = [0.0]
        for fault in self._faults:
            if fault.covers(cycle) and self._rng.random() < fault.probability:
                offsets = self._apply(fault, cycle, offsets)
        return offsets

    def silent(self, cycle: int) -> bool:
        """Whether the link is down in ``cycle``, the cycle whose offsets were drawn last."""
        return cycle == self._silent_cycle

    def _apply(self, fault: SendFault, cycle: int, offsets: list[float]) -> list[float]:
        kind = fault.kind
        if kind is SendFaultKind.SILENCE:
            self._silent_cycle = cycle
            return []
        if kind is SendFaultKind.DROP:
            return []
        if kind is SendFaultKind.DUPLICATE:
            return [t for t in offsets for _ in range(2)]
        if kind is SendFaultKind.DELAY:
            return [t + fault.amount_s for t in offsets]
        if kind is SendFaultKind.REORDER:
            return [t + self._cycle_s + REORDER_GAP_S for t in offsets]
        return [t + self._rng.uniform(0.0, fault.amount_s) for t in offsets]


_FAULT = re.compile(
    r"(?P<kind>[a-z]+)(?:=(?P<ms>\d+(?:\.\d*)?))?@(?P<first>\d+)"
    r"(?::(?P<count>\d+|\*))?(?:~(?P<p>\d*\.?\d+))?"
)


def parse_send_faults(spec: str) -> tuple[SendFault, ...]:
    """Faults from a spec string such as ``"drop@100:5,delay=30@200"`` (amounts in ms).

    :raises ValueError: naming the item that does not parse.
    """
    faults = []
    for item in filter(None, (part.strip() for part in spec.split(","))):
        match = _FAULT.fullmatch(item)
        kinds = {k.value: k for k in SendFaultKind}
        if match is None or match["kind"] not in kinds:
            raise ValueError(f"fault {item!r} is not KIND[=MS]@FIRST[:COUNT][~P], KIND in {kinds}")
        count = match["count"]
        faults.append(
            SendFault(
                kind=kinds[match["kind"]],
                first_cycle=int(match["first"]),
                cycles=None if count == "*" else int(count or 1),
                amount_s=float(match["ms"] or 0) / 1000.0,
                probability=float(match["p"] or 1.0),
            )
        )
    return tuple(faults)
