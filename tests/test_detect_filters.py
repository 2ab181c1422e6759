"""The moving-average low-pass filter."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dlod.detect import MovingAverage
from dlod.errors import InvalidSampleError


@given(
    length=st.integers(1, 40),
    samples=st.lists(st.floats(-1e6, 1e6), min_size=1, max_size=200),
)
def test_equals_the_mean_of_the_last_samples(length, samples):
    average = MovingAverage(length)
    for j, x in enumerate(samples):
        window = samples[max(0, j - length + 1) : j + 1]
        assert average.update(x) == pytest.approx(math.fsum(window) / len(window), abs=1e-6)


def test_no_drift_after_many_samples():
    average = MovingAverage(10)
    rng = np.random.default_rng(0)
    for x in (1e8 + rng.normal(0, 1, 200_000)).tolist():
        average.update(x)
    for _ in range(10):
        value = average.update(0.5)
    assert value == 0.5


def test_invalid_sample_raises_and_leaves_the_filter_unchanged():
    average = MovingAverage(3)
    average.update(1.0)
    with pytest.raises(InvalidSampleError):
        average.update(math.nan)
    assert average.update(2.0) == 1.5


def test_length_must_be_positive():
    with pytest.raises(ValueError, match="at least 1"):
        MovingAverage(0)
