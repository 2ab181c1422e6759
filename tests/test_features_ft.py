"""F/T features: moving average, magnitudes, tare, gravity as an offset, validity, the driver."""

from __future__ import annotations

import asyncio
import math
import time
import tracemalloc
from collections.abc import AsyncIterator, Iterator

import numpy as np
import pytest

from dlod.drivers.ft_sensor import FtConfig, FtDriver, FtSample, Status
from dlod.drivers.ft_sensor.codec import Wrench
from dlod.drivers.ft_sensor.config import BusConfig
from dlod.features import FeatureStream, FeatureStreamConfig, FtFeatureConfig, FtFeatures
from dlod.features.ft import FILLING, NEW_OFFSET, UNUSABLE, FtSampleLike
from dlod.features.names import FT_FEATURES
from fakes.ft_sensor import FakeFtSensor, VirtualBusSensor
from tests.ft_doubles import Load

RATE_HZ = 1000.0
T0 = 1000.0  # s, a monotonic-clock-like start


def stamps(n: int, start: float = T0) -> np.ndarray:
    return start + np.arange(n) / RATE_HZ


def features(window: int = 10, **fields: float) -> FtFeatures:
    return FtFeatures(FtFeatureConfig(window_samples=window, **fields))


def take_each(path: FtFeatures, t: np.ndarray, wrenches: np.ndarray) -> np.ndarray:
    """Push every sample and take the features right after it: (n, 8)."""
    out = np.empty((len(t), 8))
    for j, (stamp, wrench) in enumerate(zip(t.tolist(), wrenches.tolist(), strict=True)):
        path.push(stamp, wrench)
        taken = path.take(stamp)
        assert taken is not None
        out[j] = taken.values
    return out


# Moving average


@pytest.mark.parametrize("window", [1, 4, 10, 37])
def test_moving_average_equals_numpy_convolution(window):
    rng = np.random.default_rng(window)
    n = 2000
    wrenches = rng.normal(0.0, 1.0, (n, 6)) + rng.normal(0.0, 50.0, 6)
    values = take_each(features(window), stamps(n), wrenches)
    for j in range(6):
        expected = np.convolve(wrenches[:, j], np.ones(window) / window, mode="valid")
        np.testing.assert_allclose(values[window - 1 :, j], expected, rtol=0, atol=1e-12)
    # before the window is full: the mean of the samples so far
    partial = np.cumsum(wrenches[: window - 1], axis=0) / np.arange(1, window)[:, None]
    np.testing.assert_allclose(values[: window - 1, :6], partial, atol=1e-12)


def test_validity_waits_for_a_full_window():
    path = features(window=5)
    flags = []
    for j, stamp in enumerate(stamps(7).tolist()):
        path.push(stamp, (float(j),) * 6)
        taken = path.take(stamp)
        assert taken is not None
        flags.append((taken.valid, taken.reason))
    assert flags[:4] == [(False, FILLING)] * 4
    assert flags[4:] == [(True, "")] * 3


def test_no_growth_per_sample():
    # O(1) state: after a warm-up, a further 40 000 samples (and 4000 ticks) allocate nothing
    # that stays; the history is the configured number of samples whatever the run length
    stream = FeatureStream(FeatureStreamConfig(history_s=2.0))
    rng = np.random.default_rng(0)
    wrenches = rng.normal(0.0, 1.0, (50_000, 6)).tolist()
    t = stamps(50_000).tolist()

    def run(first: int, last: int) -> None:
        for j in range(first, last):
            stream.push_wrench(t[j], wrenches[j])
            if j % 10 == 9:
                stream.tick(t[j])

    run(0, 10_000)
    tracemalloc.start()
    try:
        before, _ = tracemalloc.get_traced_memory()
        run(10_000, 50_000)
        after, _ = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert after - before < 4096, f"{after - before} bytes kept by 40 000 samples"
    assert len(stream.series("ft.Fz")) == 200  # 2 s at 100 Hz
    assert stream.ft.samples == 50_000


# Magnitudes


def test_absolute_values_of_force_and_moment():
    path = features(window=1)
    path.push(T0, (3.0, -4.0, 12.0, 1.0, -2.0, 2.0))
    taken = path.take(T0)
    assert taken is not None
    assert taken.values == (3.0, -4.0, 12.0, 1.0, -2.0, 2.0, 13.0, 3.0)


def test_magnitudes_are_of_the_filtered_vectors():
    # the paper filters F and M, then takes |F| and |M|: not the mean of |F|
    rng = np.random.default_rng(1)
    wrenches = rng.normal(0.0, 1.0, (300, 6))
    values = take_each(features(window=8), stamps(300), wrenches)
    np.testing.assert_allclose(values[:, 6], np.linalg.norm(values[:, 0:3], axis=1), rtol=1e-14)
    np.testing.assert_allclose(values[:, 7], np.linalg.norm(values[:, 3:6], axis=1), rtol=1e-14)
    mean_of_norms = np.convolve(np.linalg.norm(wrenches[:, :3], axis=1), np.ones(8) / 8, "valid")
    assert np.all(mean_of_norms > values[7:, 6])  # rectified noise would bias it upwards


# Tare


def test_tare_removes_the_offset():
    offset = np.array([2.0, -1.0, -9.0, 0.3, 0.1, -0.05])
    rng = np.random.default_rng(2)
    n = 1000
    signal = np.zeros((n, 6))
    signal[500:, 2] = np.linspace(0.0, 1.0, 500)  # contact force along z after 0.5 s
    noise = rng.normal(0.0, 1e-3, (n, 6))
    path = features(window=10)
    path.tare(200)
    taring = [path.taring]
    values = take_each(path, stamps(n), signal + offset + noise)
    taring.append(path.taring)
    assert taring == [True, False]
    np.testing.assert_allclose(path.offset, offset + noise[:200].mean(axis=0), atol=1e-12)
    assert values[100, 2] == pytest.approx(offset[2], abs=0.01)  # old (zero) offset until done
    np.testing.assert_allclose(values[210:500, :6], 0.0, atol=3e-3)
    newest_window = signal[-10:, 2].mean()  # the filter lags the ramp by 4.5 samples
    assert values[-1, 2] == pytest.approx(newest_window, abs=3e-3)
    assert values[-1, 6] == pytest.approx(newest_window, abs=3e-3)


def test_tare_skips_unusable_samples_and_set_offset_restores():
    path = features(window=1)
    path.tare(3)
    for j, (wrench, usable) in enumerate(
        [((1.0,) * 6, True), ((500.0,) * 6, False), ((3.0,) * 6, True), ((5.0,) * 6, True)]
    ):
        path.push(T0 + j * 1e-3, wrench, usable)
    assert path.offset == (3.0,) * 6
    path.set_offset((0.5, 0.0, 0.0, 0.0, 0.0, 0.0))
    taken = path.take(T0 + 0.003)
    assert taken is not None
    assert taken.values[0] == 4.5
    with pytest.raises(ValueError, match="six finite"):
        path.set_offset((math.nan,) * 6)
    with pytest.raises(ValueError, match="at least 1"):
        path.tare(0)


def test_the_tick_after_a_new_offset_is_invalid():
    # the features jump where a tare takes effect: that tick restarts the detectors
    path = features(window=1)
    t = stamps(5).tolist()
    path.push(t[0], (1.0,) * 6)
    path.tare(2)
    path.push(t[1], (3.0,) * 6)
    path.push(t[2], (5.0,) * 6)
    after_tare, next_tick = path.take(t[2]), path.take(t[2])
    path.set_offset((0.0,) * 6)
    after_set = path.take(t[2])
    assert after_tare is not None
    assert next_tick is not None
    assert after_set is not None
    assert (after_tare.valid, after_tare.reason) == (False, NEW_OFFSET)
    assert after_tare.values[:6] == (1.0,) * 6  # 5 - mean(3, 5)
    assert next_tick.valid
    assert (after_set.valid, after_set.values[0]) == (False, 5.0)


def test_under_translation_gravity_is_an_offset_and_the_tare_removes_it():
    # Tool and DLO weigh 0.4 N, centre of mass 0.1 m out along x: in S a constant wrench while
    # the gripper translates. A contact then pushes up at the DLO's end, 0.3 m out.
    n = 3000
    gravity_force = np.array([0.0, 0.0, -0.4])
    gravity = np.concatenate([gravity_force, np.cross([0.1, 0.0, 0.0], gravity_force)])
    contact = np.zeros((n, 6))
    push = np.concatenate([np.zeros(1000), np.linspace(0.0, 0.05, 2000)])  # N
    contact[:, 2] = push
    contact[:, 3:] = np.cross([0.3, 0.0, 0.0], contact[:, :3])
    noise = np.random.default_rng(3).normal(0.0, 1e-4, (n, 6))
    t = stamps(n)

    def run(wrenches: np.ndarray, tare: bool) -> np.ndarray:
        path = features(window=10)
        if tare:
            path.tare(500)  # in N, at rest
        return take_each(path, t, wrenches)

    with_gravity = run(contact + noise + gravity, tare=True)
    without = run(contact + noise, tare=True)
    tared = slice(500, None)  # once the tare has its samples: all 8 features alike
    np.testing.assert_allclose(with_gravity[tared], without[tared], rtol=0, atol=1e-12)
    # untared, the components still change alike (the offset drops out of every change) ...
    raw_with, raw_without = run(contact + noise + gravity, False), run(contact + noise, False)
    change = slice(600, None)
    np.testing.assert_allclose(
        raw_with[change, :6] - raw_with[600, :6],
        raw_without[change, :6] - raw_without[600, :6],
        atol=1e-12,
    )
    # ... but |F| and |M| do not: the reason to tare in N before a move
    rise_with = raw_with[-1, 6] - raw_with[600, 6]
    rise_without = raw_without[-1, 6] - raw_without[600, 6]
    assert rise_without == pytest.approx(0.05, abs=1e-3)
    assert rise_with == pytest.approx(-0.05, abs=1e-3)  # the push lifts part of the weight


# Validity


def test_an_unusable_sample_invalidates_the_tick_and_refills_the_window():
    path = features(window=3)
    t = stamps(20).tolist()
    for stamp in t[:5]:
        path.push(stamp, (1.0,) * 6)
    taken = path.take(t[4])
    assert taken is not None
    assert taken.valid
    path.push(t[5], (9.0,) * 6, usable=False)  # saturated
    path.push(t[6], (2.0,) * 6)
    taken = path.take(t[6])
    assert taken is not None
    assert (taken.valid, taken.reason) == (False, UNUSABLE)
    assert taken.values[0] == 2.0  # the saturated sample and what came before are forgotten
    path.push(t[7], (2.0,) * 6)
    taken = path.take(t[7])
    assert taken is not None
    assert (taken.valid, taken.reason) == (False, FILLING)
    path.push(t[8], (5.0,) * 6)
    taken = path.take(t[8])
    assert taken is not None
    assert taken.valid
    assert taken.values[0] == 3.0


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1e16])
def test_non_finite_samples_are_unusable(bad):
    path = features(window=1)
    path.push(T0, (0.0, 0.0, bad, 0.0, 0.0, 0.0))
    taken = path.take(T0)
    assert taken is not None
    assert not taken.valid
    assert math.isnan(taken.values[2])


def test_a_stale_sample_is_invalid_at_the_tick():
    path = features(window=1, max_age_s=0.05)
    path.push(T0, (1.0,) * 6)
    fresh, stale = path.take(T0 + 0.049), path.take(T0 + 0.051)
    assert fresh is not None
    assert stale is not None
    assert fresh.valid
    assert not stale.valid
    assert stale.reason.startswith("stale: newest F/T sample 51 ms old")
    assert stale.t_s == T0  # the sample's stamp, not the tick's
    assert stale.values == fresh.values


def test_nothing_before_the_first_sample_and_late_samples_are_refused():
    path = features(window=2)
    assert path.take(T0) is None
    path.push(T0, (1.0,) * 6)
    path.push(T0 - 0.001, (7.0,) * 6)
    assert path.out_of_order == 1
    assert path.samples == 1


def driver_sample(stamp_s: float, wrench: tuple[float, ...], saturated=()) -> FtSample:
    w = Wrench.from_array(np.array(wrench))
    return FtSample(stamp_s, 1, Status(0), (0,) * 6, tuple(saturated), w, w, w)


def test_driver_samples_are_taken_with_their_usability():
    sample: FtSampleLike = driver_sample(T0, (0.0, 0.0, 2.0, 0.0, 0.0, 0.0))
    path = features(window=1)
    path.push_sample(sample)
    taken = path.take(T0)
    assert taken is not None
    assert taken.valid
    assert taken.values[2] == 2.0
    path.push_sample(driver_sample(T0 + 0.001, (0.0,) * 6, saturated=(3,)))
    taken = path.take(T0 + 0.001)
    assert taken is not None
    assert not taken.valid


# The real driver against the fake sensor (python-can virtual bus)


@pytest.fixture
def load() -> Load:
    return Load()


@pytest.fixture
def served(load: Load, request: pytest.FixtureRequest, no_leaks: None) -> Iterator[str]:
    channel = f"ftfeat-{request.node.name}"
    with VirtualBusSensor(FakeFtSensor(load), channel):
        yield channel


@pytest.fixture
async def driver(served: str) -> AsyncIterator[FtDriver]:
    config = FtConfig(bus=BusConfig(interface="virtual", channel=served), poll_rate_hz=400.0)
    async with FtDriver(config) as ft:
        yield ft


async def ticks(stream: FeatureStream, seconds: float) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        await asyncio.sleep(0.01)
        stream.tick(time.monotonic())


async def test_driver_samples_through_the_stream(driver: FtDriver, load: Load):
    stream = FeatureStream(FeatureStreamConfig(ft=FtFeatureConfig(window_samples=4)))
    driver.add_callback(stream.push_ft)
    await ticks(stream, 0.1)
    stream.tare(40)  # the board's gauge offsets: the driver was not tared
    while stream.taring:
        await ticks(stream, 0.02)
    load.wrench = (1.0, -2.0, 30.0, 0.1, -0.2, 0.05)
    await ticks(stream, 0.15)
    start = time.monotonic()
    await ticks(stream, 0.3)
    for name, expected in zip(FT_FEATURES[:6], load.wrench, strict=True):
        series = stream.series(name, since_s=start)
        assert len(series) >= 20
        assert series.valid.all()
        assert series.value.mean() == pytest.approx(expected, abs=0.2), name
    newest = stream.latest("ft.M_abs")
    assert newest is not None
    assert newest.valid
    assert newest.value == pytest.approx(math.hypot(0.1, -0.2, 0.05), abs=0.05)
    assert time.monotonic() - newest.t_s < 0.05  # stamped by the driver at receipt
