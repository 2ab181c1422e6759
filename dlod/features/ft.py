"""Force/torque features (paper section 4.2.2): filtered components, |F| and |M|, tare.

Every F/T sample (500-1000 Hz, from :class:`~dlod.drivers.ft_sensor.FtDriver` or plain
arrays) goes through a moving average per component, O(1) with no array allocated: six
:class:`dlod.detect.filters.MovingAverage`, the same filter the detectors' smoothing uses (one
implementation). The features are taken at the control rate: :meth:`FtFeatures.take` at each
control tick gives the newest filtered value, the mean of the ``window_samples`` samples ending
with the newest one received, never an older one. A window of one control period (10 samples at
1 kHz, 5 at 500 Hz) averages every sample into some tick, and its zeros fall on the multiples of
the 100 Hz tick rate, where aliasing would come from; it rounds a corner over less than one tick
on each side, so the slope detector's default ``junction_margin`` of 1 holds.

Features, in :data:`~dlod.features.names.FT_FEATURES` order: the six components Fx, Fy, Fz,
Mx, My, Mz of the filtered wrench minus the tare offset (N, N·m, sensor frame S), and |F| and
|M|, the absolute values of those filtered vectors (the paper's order: filter, then magnitude).
The driver's ``tared`` wrench is the input: its bias (and the tool's modelled weight, when
configured) is already out; configure the driver's own filter as ``none``, or the samples are
smoothed twice.

**Gravity is an offset, so features are relative.** While the gripper only translates, the
weight of tool and DLO is constant in S: a constant offset on every component (paper 4.2.2;
footnote 5 restricts guarded moves to translations for this reason). The detectors look only at
changes (slopes, jumps between fitted lines, distances between extrema), never at absolute
thresholds, so the offset drops out of the components. |F| and |M| are not offset-invariant
(|F + G| changes by roughly the part of a contact force along G, not by its size), so
:meth:`FtFeatures.tare` in a state without contact (N, gripper at rest) before a move: it
averages the next N usable samples and subtracts them from then on, which removes gravity
exactly and leaves contact forces only, "zero when the DLO is in state N" as the paper assumes.
Tare again after any rotation.

**Validity.** The features of a tick are invalid when a sample since the previous tick was
unusable (saturated gauge or critical status, as the driver's ``FtSample.usable`` says, or not
finite), when the newest sample is older than ``max_age_s`` at the tick, while the moving
average is not full (at the start, and after an unusable sample, since it forgets what it held:
an unusable sample leaves a hole in time), and at the first tick after the offset changed (a
tare: the features jump there, and the invalid tick restarts the detectors instead of showing
them a jump).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

from pydantic import BaseModel, ConfigDict, Field

from dlod.detect.filters import MovingAverage
from dlod.errors import MAX_SAMPLE_MAGNITUDE

LIMIT = MAX_SAMPLE_MAGNITUDE
"""Samples whose components sum to more than this in magnitude are unusable (and NaN is)."""
UNUSABLE = "unusable F/T sample since the last tick (saturation, critical status or non-finite)"
FILLING = "moving average not full yet (start, reset or after an unusable sample)"
NEW_OFFSET = "the offset changed since the last tick (a tare): the features jump"


class WrenchLike(Protocol):
    """Force in N and moment in N·m, frame S (the driver's ``Wrench``)."""

    @property
    def force_n(self) -> tuple[float, float, float]: ...

    @property
    def moment_nm(self) -> tuple[float, float, float]: ...


class FtSampleLike(Protocol):
    """What the features take from an F/T sample (the driver's ``FtSample`` is one)."""

    @property
    def stamp_s(self) -> float: ...  # time.monotonic() at receipt

    @property
    def tared(self) -> WrenchLike: ...

    @property
    def usable(self) -> bool: ...


class FtFeatureConfig(BaseModel):
    """The F/T feature path: filter length, the age a sample may have at a tick, tare length."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    window_samples: int = Field(10, ge=1, le=10_000)
    """Moving-average length in F/T samples (at the sensor's rate, not the control rate)."""
    max_age_s: float = Field(0.05, gt=0.0, le=60.0)
    """A tick whose newest sample is older is invalid (the driver's stale_max_age_s default)."""
    tare_samples: int = Field(100, ge=1, le=100_000)
    """Usable samples a tare averages by default (0.1 s at 1 kHz)."""


@dataclass(frozen=True, slots=True)
class FtFeatureValues:
    """The F/T features at one tick: ``values`` in FT_FEATURES order, stamped ``t_s``, the
    newest sample's receipt time (repeated when no sample came since the previous tick)."""

    t_s: float
    values: tuple[float, ...]
    valid: bool
    reason: str = ""


class FtFeatures:
    """The per-sample F/T path: moving average, tare offset, magnitudes. Not thread-safe
    (:class:`~dlod.features.stream.FeatureStream` locks around it)."""

    def __init__(self, config: FtFeatureConfig | None = None) -> None:
        self.config = config or FtFeatureConfig()
        self._averages = [MovingAverage(self.config.window_samples) for _ in range(6)]
        self._filtered = [math.nan] * 6
        self._offset: tuple[float, ...] = (0.0,) * 6
        self._tare_sum = [0.0] * 6
        self._tare_left = 0
        self._tare_count = 0
        self._newest_s = -math.inf
        self._filled = 0  # samples in the moving average (up to its length) since emptied
        self._unusable = False  # an unusable sample came since the last take()
        self._new_offset = False  # the offset changed since the last take()
        self.samples = 0  # samples pushed, usable or not
        self.out_of_order = 0  # samples refused: stamped before the newest

    # Samples in (hot path: 500-1000 per second)

    def push_sample(self, sample: FtSampleLike) -> None:
        """Take one driver sample: its tared wrench, stamp and usability."""
        wrench = sample.tared
        f, m = wrench.force_n, wrench.moment_nm
        self._push(sample.stamp_s, f[0], f[1], f[2], m[0], m[1], m[2], sample.usable)

    def push(self, stamp_s: float, wrench: Sequence[float], usable: bool = True) -> None:
        """Take one sample: Fx, Fy, Fz (N), Mx, My, Mz (N·m) in S, stamped in monotonic s.

        A sample stamped before the newest is refused and counted (``out_of_order``); a
        non-finite or absurd one (components summing to more than 1e15 in magnitude) counts as
        unusable.
        """
        fx, fy, fz, mx, my, mz = wrench
        self._push(stamp_s, fx, fy, fz, mx, my, mz, usable)

    def _push(  # the components one by one: no tuple per sample
        self,
        stamp_s: float,
        fx: float,
        fy: float,
        fz: float,
        mx: float,
        my: float,
        mz: float,
        usable: bool,
    ) -> None:
        if stamp_s < self._newest_s:
            self.out_of_order += 1
            return
        self._newest_s = stamp_s
        self.samples += 1
        if not (usable and abs(fx) + abs(fy) + abs(fz) + abs(mx) + abs(my) + abs(mz) <= LIMIT):
            self._unusable = True
            self._empty_filter()
            return
        a, f = self._averages, self._filtered
        f[0] = a[0].update(fx)
        f[1] = a[1].update(fy)
        f[2] = a[2].update(fz)
        f[3] = a[3].update(mx)
        f[4] = a[4].update(my)
        f[5] = a[5].update(mz)
        if self._filled < self.config.window_samples:
            self._filled += 1
        if self._tare_left:
            self._add_to_tare((fx, fy, fz, mx, my, mz))

    # Ticks (the control rate)

    def take(self, now_s: float) -> FtFeatureValues | None:
        """The features from the newest sample at the tick ``now_s`` (None before any sample);
        starts the next tick's interval (validity looks at the samples since this one)."""
        if self._newest_s == -math.inf:
            return None
        o, f = self._offset, self._filtered
        fx, fy, fz = f[0] - o[0], f[1] - o[1], f[2] - o[2]
        mx, my, mz = f[3] - o[3], f[4] - o[4], f[5] - o[5]
        values = (fx, fy, fz, mx, my, mz, math.hypot(fx, fy, fz), math.hypot(mx, my, mz))
        reason = ""
        if self._unusable:
            reason = UNUSABLE
        elif self._new_offset:
            reason = NEW_OFFSET
        elif now_s - self._newest_s > self.config.max_age_s:
            age_ms = (now_s - self._newest_s) * 1e3
            reason = f"stale: newest F/T sample {age_ms:.0f} ms old at the tick"
        elif self._filled < self.config.window_samples:
            reason = FILLING
        self._unusable = self._new_offset = False
        return FtFeatureValues(self._newest_s, values, not reason, reason)

    # Tare

    def tare(self, samples: int | None = None) -> None:
        """Average the next ``samples`` usable samples (default ``tare_samples``) and subtract
        them from then on; the old offset stays until they have arrived (see :attr:`taring`)."""
        count = samples if samples is not None else self.config.tare_samples
        if count < 1:
            raise ValueError(f"a tare averages at least 1 sample, not {count}")
        self._tare_sum = [0.0] * 6
        self._tare_left = self._tare_count = count

    @property
    def taring(self) -> bool:
        """A tare is collecting samples."""
        return self._tare_left > 0

    @property
    def offset(self) -> tuple[float, ...]:
        """The wrench subtracted from the filtered samples (N, N·m, frame S)."""
        return self._offset

    def set_offset(self, offset: Sequence[float]) -> None:
        """Subtract ``offset`` (Fx..Mz) from now on (restores an earlier tare; cancels one)."""
        values = tuple(float(x) for x in offset)
        if len(values) != 6 or not all(math.isfinite(x) for x in values):
            raise ValueError(f"an offset is six finite numbers, not {offset!r}")
        self._offset = values
        self._new_offset = True
        self._tare_left = 0

    def reset(self) -> None:
        """Forget the filter's samples and any tare in progress (keeps the offset)."""
        self._empty_filter()
        self._tare_left = 0

    def _empty_filter(self) -> None:
        for average in self._averages:
            average.reset()
        self._filtered = [math.nan] * 6
        self._filled = 0

    def _add_to_tare(self, wrench: tuple[float, ...]) -> None:
        total = self._tare_sum
        for j, x in enumerate(wrench):
            total[j] += x
        self._tare_left -= 1
        if self._tare_left == 0:
            self._offset = tuple(x / self._tare_count for x in total)
            self._new_offset = True
