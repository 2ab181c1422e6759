"""What every driver is: a device opened and closed by ``async with``."""

from __future__ import annotations

import abc
from types import TracebackType
from typing import Self


class Device(abc.ABC):
    """A device driver: :meth:`open` brings the device up, :meth:`close` (safe to call twice)
    takes it down; ``async with driver:`` does both."""

    @abc.abstractmethod
    async def open(self) -> None:
        """Open the link and bring the device up."""

    @abc.abstractmethod
    async def close(self) -> None:
        """Take the device down and release everything; safe to call more than once."""

    async def __aenter__(self) -> Self:
        await self.open()
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        await self.close()
