"""A realistic NETCANOEM calibration, generated deterministically from a seed.

Six strain gauges on three spokes, as in ATI's Mini sensors: the even gauges (sg0, sg2, sg4 at
0°, 120°, 240°) carry Fz, Tx and Ty, the odd ones (sg1, sg3, sg5 at 90°, 210°, 330°) Fx, Fy and
Tz. The ideal matrix has the magnitudes of ATI's FT10484 calibration (Mini45 SI-580-20: Fz row
37692, 25, 40566, -2226, 38188, -319 at CpF = 1e6); the seed scales every gauge's sensitivity
by a few percent and adds cross-coupling of about 2 % of each row's dominant term, so the matrix
is non-diagonal, asymmetric and still well conditioned. Its entries are float32 values, so a
host that reads them over the wire gets exactly the matrix the fake inverts.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

_S = np.sin(np.radians(60.0))
_IDEAL = np.array(
    [
        # sg0      sg1      sg2      sg3      sg4      sg5
        [0.0, 0.0, 0.0, -34_000.0, 0.0, 34_000.0],  # Fx, counts -> N at CpF = 1e6
        [0.0, 39_000.0, 0.0, -19_500.0, 0.0, -19_500.0],  # Fy
        [37_700.0, 0.0, 40_500.0, 0.0, 38_200.0, 0.0],  # Fz
        [0.0, 0.0, -520.0 * _S, 0.0, 520.0 * _S, 0.0],  # Tx, counts -> N·m at CpT = 1e6
        [600.0, 0.0, -300.0, 0.0, -300.0, 0.0],  # Ty
        [0.0, 450.0, 0.0, 460.0, 0.0, 440.0],  # Tz
    ]
)
_GAIN_SPREAD = 0.04  # relative standard deviation of a gauge's sensitivity
_COUPLING = 0.02  # cross-coupling, relative to the row's dominant term
MAX_CONDITION = 20.0
"""Bound on the condition number of the row-normalised matrix (the ideal one has about 1.03)."""


@dataclass(frozen=True)
class Calibration:
    """One calibration slot: wrench = matrix · (sg − bias), forces / CpF, torques / CpT."""

    matrix: FloatArray  # (6, 6): rows Fx, Fy, Fz, Tx, Ty, Tz; columns sg0..sg5
    counts_per_force: int
    counts_per_torque: int

    @cached_property
    def counts_per_unit(self) -> FloatArray:
        """CpF three times, then CpT three times: the divisor of each wrench row."""
        return np.repeat([float(self.counts_per_force), float(self.counts_per_torque)], 3)

    def wrench(self, gauges_counts: FloatArray) -> FloatArray:
        """The wrench [N, N, N, N·m, N·m, N·m] for gauge readings already minus their bias."""
        return np.asarray(self.matrix @ gauges_counts / self.counts_per_unit, dtype=np.float64)

    def gauges(self, wrench: FloatArray) -> FloatArray:
        """The gauge counts (before bias, noise and rounding) that read as this wrench."""
        return np.asarray(self._inverse @ (wrench * self.counts_per_unit), dtype=np.float64)

    @cached_property
    def _inverse(self) -> FloatArray:
        """The matrix inverted once: a reading at 1 kHz should not solve a system each time."""
        return np.asarray(np.linalg.inv(self.matrix), dtype=np.float64)


def make_calibration(
    seed: int,
    counts_per_force: int = 1_000_000,
    counts_per_torque: int = 1_000_000,
    force_scale: float = 1.0,
    torque_scale: float = 1.0,
) -> Calibration:
    """A realistic calibration for this seed; the same arguments always give the same matrix.

    The physical sensitivity does not depend on CpF and CpT (the matrix follows them). A scale
    below 1 makes a finer sensor of smaller range: ``torque_scale=0.01`` resolves about 2e-5 N·m
    at 3 counts of noise, near the paper's sensor, and saturates at about 0.2 N·m.
    """
    rng = np.random.default_rng([seed, 0xCA1])
    scale = np.repeat(
        [force_scale * counts_per_force / 1e6, torque_scale * counts_per_torque / 1e6], 3
    )
    while True:
        gains = 1.0 + _GAIN_SPREAD * rng.standard_normal(6)
        dominant = np.abs(_IDEAL).max(axis=1, keepdims=True)
        coupling = _COUPLING * dominant * rng.standard_normal((6, 6))
        matrix = (_IDEAL * gains + np.where(_IDEAL == 0.0, coupling, 0.0)) * scale[:, None]
        matrix = matrix.astype(np.float32).astype(np.float64)
        if condition_number(matrix) <= MAX_CONDITION:
            return Calibration(matrix, counts_per_force, counts_per_torque)


def condition_number(matrix: FloatArray) -> float:
    """Condition number of the matrix with its rows scaled to unit norm (units drop out)."""
    rows = matrix / np.linalg.norm(matrix, axis=1, keepdims=True)
    return float(np.linalg.cond(rows))
