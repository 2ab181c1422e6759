"""The cell's fault spec: robot send faults by cycle, F/T sensor faults by scenario time.

``--faults`` takes comma-separated items. Items starting with ``ft.`` are the F/T sensor's,
``ft.KIND[=VALUE]@AT_S[:FOR_S]`` with times in seconds of scenario time (without ``:FOR_S`` a
fault lasts to the end); every other item is the robot's, as
:func:`fakes.robot.parse_send_faults` reads them (``drop@100:5``, cycles of the first RSI run
that the peer answers). F/T kinds:

- ``silent``: the board answers nothing and streams nothing (power lost);
- ``drop-second``: gauge readings lose their second frame;
- ``status=BITS``: these status bits are set (``status=0x0004``);
- ``delay=MS``: replies come this late;
- ``bias=COUNTS``: every gauge offset steps by COUNTS, once (a knock on the sensor);
- ``hangup``: the CAN link drops its clients once (socketcand hub or slcan adapter).
"""

from __future__ import annotations

import enum
import math
import re
from dataclasses import dataclass, replace

from fakes.ft_sensor.device import FakeFtSensor
from fakes.robot import SendFault, parse_send_faults


class FtFaultKind(enum.Enum):
    """What an F/T fault does."""

    SILENT = "silent"
    DROP_SECOND = "drop-second"
    STATUS = "status"
    DELAY = "delay"
    BIAS = "bias"
    HANGUP = "hangup"


ONCE = frozenset({FtFaultKind.BIAS, FtFaultKind.HANGUP})  # happen at an instant, no duration
NEEDS_VALUE = frozenset({FtFaultKind.STATUS, FtFaultKind.DELAY, FtFaultKind.BIAS})

_ITEM = re.compile(
    r"ft\.(?P<kind>[a-z-]+)(=(?P<value>[0-9a-fA-Fx.+-]+))?@(?P<at>[0-9.]+)(:(?P<for>[0-9.]+))?"
)


@dataclass(frozen=True)
class FtFault:
    """One F/T sensor fault: from ``at_s`` for ``for_s`` (None: to the end) of scenario time."""

    kind: FtFaultKind
    at_s: float
    for_s: float | None = None
    value: float = 0.0

    def apply(self, sensor: FakeFtSensor, active: bool) -> None:
        """Start (``active``) or end the fault on the board; HANGUP is the link's, not here."""
        faults = sensor.faults
        if self.kind is FtFaultKind.SILENT:
            faults.silent = active
        elif self.kind is FtFaultKind.DROP_SECOND:
            faults.drop_second_gauge_frame = active
        elif self.kind is FtFaultKind.STATUS:
            bits = int(self.value)
            faults.status_bits = faults.status_bits | bits if active else faults.status_bits & ~bits
        elif self.kind is FtFaultKind.DELAY:
            faults.reply_delay_s = self.value / 1000.0 if active else 0.0
        elif self.kind is FtFaultKind.BIAS and active:
            sensor.step_bias([self.value] * 6)


@dataclass(frozen=True)
class CellFaults:
    """Everything ``--faults`` asked for."""

    robot: tuple[SendFault, ...] = ()
    ft: tuple[FtFault, ...] = ()


def parse_cell_faults(spec: str) -> CellFaults:
    """The faults of a ``--faults`` spec.

    :raises ValueError: naming the item that does not parse.
    """
    robot_items, ft = [], []
    for item in filter(None, (part.strip() for part in spec.split(","))):
        if item.startswith("ft."):
            ft.append(_ft_fault(item))
        else:
            robot_items.append(item)
    return CellFaults(parse_send_faults(",".join(robot_items)), tuple(ft))


def _ft_fault(item: str) -> FtFault:
    match = _ITEM.fullmatch(item)
    kinds = {k.value: k for k in FtFaultKind}
    if match is None or match["kind"] not in kinds:
        raise ValueError(
            f"fault {item!r} is not ft.KIND[=VALUE]@AT_S[:FOR_S], KIND in {list(kinds)}"
        )
    kind = kinds[match["kind"]]
    if (match["value"] is None) == (kind in NEEDS_VALUE):
        need = "needs" if kind in NEEDS_VALUE else "takes no"
        raise ValueError(f"fault {item!r}: {kind.value} {need} a value")
    if kind in ONCE and match["for"] is not None:
        raise ValueError(f"fault {item!r}: {kind.value} happens once and has no duration")
    try:
        value = (
            float(int(match["value"], 0))
            if kind is FtFaultKind.STATUS
            else float(match["value"] or 0)
        )
        fault = FtFault(
            kind, float(match["at"]), None if match["for"] is None else float(match["for"])
        )
    except ValueError as error:
        raise ValueError(f"fault {item!r}: {error}") from None
    return replace(fault, value=value)


class FaultSchedule:
    """When each F/T fault starts and ends, as scenario time passes."""

    def __init__(self, faults: tuple[FtFault, ...]) -> None:
        self._events = sorted(
            [(f.at_s, True, n, f) for n, f in enumerate(faults)]
            + [
                (f.at_s + f.for_s, False, n, f) for n, f in enumerate(faults) if f.for_s is not None
            ],
            key=lambda event: (event[0], event[2], not event[1]),
        )
        self._next = 0

    def next_s(self) -> float:
        """When the next start or end is due (scenario time; inf when none is left)."""
        return self._events[self._next][0] if self._next < len(self._events) else math.inf

    def due(self, time_s: float) -> list[tuple[FtFault, bool]]:
        """The starts (True) and ends (False) at or before ``time_s`` not yet returned."""
        found = []
        while self._next < len(self._events) and self._events[self._next][0] <= time_s:
            _, active, _, fault = self._events[self._next]
            found.append((fault, active))
            self._next += 1
        return found
