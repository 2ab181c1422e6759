"""Typed, validated parameters of the two detectors."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import ConfigDict, Field, model_validator
from pydantic.dataclasses import dataclass

_STRICT = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)

MAX_WINDOW = 10_000
"""Samples: 100 s at 100 Hz. Windows this long hold a few hundred kB; far longer is a typo."""

MAXDEV_MAX_FIGURE_12 = 6.0
"""Our choice of ``maxdev_max`` for the Figure 12 sets (the paper does not give one).

For k + 1 = 81 Gaussian residuals the largest exceeds 6 sigma in about one window in 10^7, so
white noise (and somewhat heavier-tailed sensor noise) does not invalidate windows, while one
spike of more than about 8 sigma does. The bend at the change itself is left out of the test
(``junction_margin``), so it does not need a looser value.
"""


@dataclass(frozen=True, config=_STRICT)
class SlopeChangeParams:
    """Parameters of :class:`~dlod.detect.SlopeChangeDetector` (paper section 4.4).

    Units follow the feature f: a level in f's unit (N·m for a moment), a slope in f's unit per
    sample (the paper writes Δm_min in N·m, per sample period Δt = 10 ms).

    :param k: each mean straight line (MSL) is fitted to k + 1 samples.
    :param eps_search: half width of the extremum search; detection comes k + eps_search
        samples after the change.
    :param sigma_max: largest RMS deviation of the samples from their MSL in a valid window.
    :param maxdev_max: largest deviation of one sample from the MSL, as a multiple of that RMS.
    :param dm_ratio_min: smallest relative slope change |Δm| / max(|m_before|, dm_min).
    :param dm_min: smallest absolute slope change |Δm|; slopes smaller than this count as 0.
    :param jump_min: smallest level jump between the two MSLs; None means
        2 * maxdev_max * sigma_max (see :attr:`jump_threshold`).
    :param junction_margin: samples of each MSL next to the change that IsValid leaves out
        (dlod.detect.slope, point 4): 1 for raw signals, (L + 1) // 2 after a moving average
        of L samples; 0 is the paper's test on all k + 1 samples.
    """

    k: Annotated[int, Field(ge=3, le=MAX_WINDOW)]
    eps_search: Annotated[int, Field(ge=1, le=MAX_WINDOW)]
    sigma_max: Annotated[float, Field(gt=0)]
    maxdev_max: Annotated[float, Field(ge=1)]
    dm_ratio_min: Annotated[float, Field(ge=0)]
    dm_min: Annotated[float, Field(gt=0)]
    jump_min: Annotated[float | None, Field(gt=0)] = None
    junction_margin: Annotated[int, Field(ge=0)] = 1

    @model_validator(mode="after")
    def _windows_fit(self) -> SlopeChangeParams:
        if self.eps_search > self.k:
            raise ValueError(f"eps_search ({self.eps_search}) is larger than k ({self.k})")
        if self.junction_margin > self.k - 2:
            raise ValueError(
                f"junction_margin ({self.junction_margin}) leaves fewer than 3 samples of k + 1"
            )
        return self

    @property
    def warm_up(self) -> int:
        """Samples after a reset before the first change can be reported: 2k + 2 eps + 1."""
        return 2 * self.k + 2 * self.eps_search + 1

    @property
    def jump_threshold(self) -> float:
        """The jump threshold in use.

        Over a continuous signal two valid windows can still show a step at their junction:
        each MSL may miss its samples by up to maxdev_max * sigma_max. The default is that bound,
        twice the largest deviation a valid window may have. The worst case measured, a gentle
        kink just inside one window, is about 6 sigma_max for maxdev_max = 6 (bench/README.md).
        """
        if self.jump_min is not None:
            return self.jump_min
        return 2.0 * self.maxdev_max * self.sigma_max

    @classmethod
    def ruler(cls, **overrides: float | None) -> SlopeChangeParams:
        """Figure 12, spring-steel ruler, on |M| in N·m sampled every 10 ms."""
        return cls(**{**_FIGURE_12, "dm_min": 1e-5, **overrides})

    @classmethod
    def hose(cls, **overrides: float | None) -> SlopeChangeParams:
        """Figure 12, pneumatic hose, on |M| in N·m sampled every 10 ms."""
        return cls(**{**_FIGURE_12, "dm_min": 2e-5, **overrides})


_FIGURE_12: dict[str, Any] = {
    "k": 80,
    "eps_search": 15,
    "sigma_max": 4e-5,
    "maxdev_max": MAXDEV_MAX_FIGURE_12,
    "dm_ratio_min": 0.5,
}

SLOPE_PRESETS = {"ruler": SlopeChangeParams.ruler, "hose": SlopeChangeParams.hose}


@dataclass(frozen=True, config=_STRICT)
class OscillationParams:
    """Parameters of :class:`~dlod.detect.OscillationDetector` (paper section 4.4).

    :param t_min: smallest distance in samples between consecutive extrema (T_min).
    :param a_min: smallest difference in f's unit between consecutive extrema (A_min). Noise
        must stay well below it: about a tenth of it (raw samples) produces no oscillations,
        a fifth already some.
    :param n_min: consecutive extrema that make an oscillation; three are the fewest that
        define one (two define only a swing).
    :param t_max: largest time in samples of a swing between consecutive extrema, or None.
        Without it, any slow back-and-forth motion (a roof, then a valley) also counts.
    """

    t_min: Annotated[int, Field(ge=1, le=MAX_WINDOW)]
    a_min: Annotated[float, Field(gt=0)]
    n_min: Annotated[int, Field(ge=3, le=MAX_WINDOW)]
    t_max: Annotated[int | None, Field(ge=1, le=MAX_WINDOW)] = None

    @model_validator(mode="after")
    def _t_max_not_below_t_min(self) -> OscillationParams:
        if self.t_max is not None and self.t_max < self.t_min:
            raise ValueError(f"t_max ({self.t_max}) is below t_min ({self.t_min})")
        return self
