"""What the detectors report: one event per detected characteristic change."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal


@dataclass(frozen=True, slots=True, kw_only=True)
class TransitionEvent:
    """A characteristic change of one feature signal (paper Table 1).

    ``index`` is the 0-based count of the sample whose update reported the event;
    ``change_index`` is the estimated sample of the change itself (i0, t0).
    """

    kind: Literal["L", "P"]
    index: int
    change_index: int
    signature: tuple[int, ...]

    def to_dict(self) -> dict[str, object]:
        """Plain fields for JSON; the signature as a list."""
        fields = dataclasses.asdict(self)
        fields["signature"] = list(self.signature)
        return fields


@dataclass(frozen=True, slots=True, kw_only=True)
class SlopeChangeEvent(TransitionEvent):
    """An L(a, b, c, d) change: a jump and/or a change of slope.

    Slopes and jump come from the lines fitted to the window before and the window after the
    change (less the junction margin); slopes in the feature's unit per sample, ``jump`` in its
    unit. The signature's signs: a = jump (0 below ``jump_min`` plus what a kink could explain),
    b / c = slope before / after (0 below ``dm_min``), d = slope change (0 below ``dm_min``).
    """

    kind: Literal["L"] = field(default="L", init=False)
    signature: tuple[int, int, int, int]
    slope_before: float
    slope_after: float
    dm_ratio: float  # (slope_after - slope_before) / max(|slope_before|, dm_min)
    jump: float  # line after minus line before, at the change sample


@dataclass(frozen=True, slots=True, kw_only=True)
class OscillationEvent(TransitionEvent):
    """A damped oscillation P(a, b, c): level before, amplitude and damping.

    The signature is (s, w, q): s = sign of the shift of the oscillation's centre from the level
    before (0 below a_min / 2), w = sign of the first swing, q = +1 decaying, -1 growing,
    0 sustained (amplitude ratio per half period within 5 % of 1).
    """

    kind: Literal["P"] = field(default="P", init=False)
    signature: tuple[int, int, int]
    level_before: float  # a: mean of t_min samples ending at change_index
    level_after: float  # the centre the oscillation settles to
    amplitude: float  # b, signed like the first swing (see dlod.detect.oscillation)
    damping: float  # c, per sample: amplitude ~ exp(-damping * samples)
    period: float  # samples
    extrema: int  # extrema counted when the event was reported (n_min)
