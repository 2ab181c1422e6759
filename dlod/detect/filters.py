"""Low-pass filtering before detection (paper section 4.2.2)."""

from __future__ import annotations

import math

from dlod.errors import InvalidSampleError


class MovingAverage:
    """Mean of the last ``length`` samples, O(1) per sample.

    Until ``length`` samples have arrived it is the mean of those seen so far. The running
    sum is recomputed exactly from the buffer once per ``length`` samples, so rounding errors
    never accumulate, however long it runs.
    """

    def __init__(self, length: int) -> None:
        if length < 1:
            raise ValueError(f"moving average length must be at least 1, not {length}")
        self.length = length
        self.reset()

    def reset(self) -> None:
        """Forget all samples."""
        self._buffer = [0.0] * self.length
        self._count = 0
        self._sum = 0.0

    def update(self, x: float) -> float:
        """Add a sample and return the current mean.

        :raises InvalidSampleError: for NaN, inf or |x| > 1e15; the filter is unchanged.
        """
        InvalidSampleError.check(x, self._count)
        slot = self._count % self.length
        self._sum += x - self._buffer[slot]
        self._buffer[slot] = x
        self._count += 1
        if slot == self.length - 1:
            self._sum = math.fsum(self._buffer)
        return self._sum / min(self._count, self.length)
