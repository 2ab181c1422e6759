"""The one feature stream: names, newest values, series, validity, detectors attached by name."""

from __future__ import annotations

import math
import re
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest

from dlod.contact import VISION_FEATURES
from dlod.detect import (
    OscillationDetector,
    OscillationParams,
    SlopeChangeDetector,
    SlopeChangeEvent,
    SlopeChangeParams,
    TransitionEvent,
)
from dlod.errors import InputError, UnknownFeatureError
from dlod.features import (
    FEATURES,
    TABLE_2_FEATURES,
    FeatureStream,
    FeatureStreamConfig,
    FtFeatureConfig,
    vision_values,
)
from dlod.features import names as names_module
from dlod.features.ft import UNUSABLE
from dlod.features.names import VISION_NAMES
from dlod.features.series import FeatureSample
from dlod.features.stream import NO_VALUE, FeatureEvent
from dlod.features.vision import VisionFeatures, VisionStatus

T0 = 1000.0
DT_S = 0.001  # F/T at 1 kHz


def ft_stream(window: int = 10, history_s: float = 10.0) -> FeatureStream:
    return FeatureStream(
        FeatureStreamConfig(history_s=history_s, ft=FtFeatureConfig(window_samples=window))
    )


class Recorder:
    """A detector that records what it is fed and reports an event where told to."""

    def __init__(self, fire_at: int | None = None, change_back: int = 0) -> None:
        self.calls: list[float | str] = []
        self.fire_at = fire_at
        self.change_back = change_back
        self._count = 0

    def update(self, x: float) -> TransitionEvent | None:
        self.calls.append(x)
        i, self._count = self._count, self._count + 1
        if i == self.fire_at:
            return TransitionEvent(
                kind="L", index=i, change_index=i - self.change_back, signature=()
            )
        return None

    def reset(self) -> None:
        self.calls.append("reset")
        self._count = 0


# The registry


def test_the_docstring_table_is_the_registry():
    rows = re.findall(r"^``(\S+)``\s+(\S+)\s+(.+)$", names_module.__doc__ or "", re.MULTILINE)
    assert [(n, FEATURES[n].unit, FEATURES[n].description) for n in FEATURES] == rows


def test_names_cover_table_2_and_the_signals_of_issue_5():
    assert set(TABLE_2_FEATURES) == set(VISION_FEATURES)
    assert {n for names in TABLE_2_FEATURES.values() for n in names} <= set(FEATURES)
    for name in ("ft.M_abs", "ft.F_abs", "ft.Fz", "vision.g", "vision.p_v", "vision.kappa_max"):
        assert name in FEATURES
    assert FEATURES["ft.M_abs"].unit == "N·m"
    assert FEATURES["vision.kappa_max"].unit == "1/px"
    assert FeatureStream().names == tuple(FEATURES)
    assert FEATURES["ft.M_abs"].source == "ft"
    assert FEATURES["vision.p_u"].symbol == "p_u"


def test_unknown_names_raise_a_clear_error():
    stream = FeatureStream()
    calls: list[Callable[[], object]] = [
        lambda: stream.latest("ft.Tz"),
        lambda: stream.series("vision.p"),
        lambda: stream.attach("M_abs", Recorder()),
        lambda: stream.spec("ft.m_abs"),
        lambda: stream.reset_detectors("nope"),
        lambda: stream.push_vision(T0, {"vision.q": 1.0}),
        lambda: stream.push_vision(T0, {"ft.Fz": 1.0}),  # not a vision feature
    ]
    for call in calls:
        with pytest.raises(UnknownFeatureError) as caught:
            call()
        assert isinstance(caught.value, KeyError)  # and so a DlodError and a ValueError
        assert isinstance(caught.value, InputError)
        assert re.match(r"unknown feature '\S+'; known: .*vision\.", str(caught.value))
    assert stream.latest("vision.l") is None  # the failed push appended nothing


# Newest value and decimation


def test_1khz_in_100hz_out_keeps_the_newest_sample():
    stream = ft_stream(window=10)
    rng = np.random.default_rng(0)
    n = 3000
    fz = np.cumsum(rng.normal(0.0, 1.0, n))
    t = T0 + np.arange(n) * DT_S
    gaps = rng.integers(0, 21, 400)  # samples between ticks: jitter, bursts, none at all
    pushed = ticks_with_samples = 0
    for gap in gaps.tolist():
        for j in range(pushed, min(pushed + gap, n)):
            stream.push_wrench(float(t[j]), (0.0, 0.0, float(fz[j]), 0.0, 0.0, 0.0))
        pushed = min(pushed + gap, n)
        stream.tick(float(t[pushed - 1]) + 0.0004 if pushed else T0)
        ticks_with_samples += pushed > 0
        if pushed < 10:
            continue
        newest = stream.latest("ft.Fz")
        assert newest is not None
        assert newest.t_s == t[pushed - 1]
        assert newest.value == pytest.approx(fz[pushed - 10 : pushed].mean(), abs=1e-9)
    # one sample per tick from the first F/T sample on, held when none came since the last
    assert len(stream.series("ft.Fz")) == ticks_with_samples > 300


def test_series_since_a_time():
    stream = ft_stream(window=1, history_s=0.5)  # 50 ticks
    for j in range(120):
        stamp = T0 + 0.01 * j
        stream.push_wrench(stamp, (float(j), 0.0, 0.0, 0.0, 0.0, 0.0))
        stream.tick(stamp)
    recent = stream.series("ft.Fx", since_s=T0 + 1.0)
    assert recent.complete
    np.testing.assert_array_equal(recent.value, np.arange(100, 120))
    np.testing.assert_allclose(recent.t_s, T0 + 0.01 * np.arange(100, 120))
    assert recent.valid.all()
    everything = stream.series("ft.Fx")  # older than the history: what is kept, incomplete
    assert not everything.complete
    np.testing.assert_array_equal(everything.value, np.arange(70, 120))
    boundary = stream.series("ft.Fx", since_s=float(everything.t_s[0]))
    assert boundary.complete  # nothing at or after the oldest kept sample was dropped
    assert len(boundary) == 50
    assert len(stream.series("ft.Fx", since_s=T0 + 5.0)) == 0
    recent.value[:] = -1.0  # a copy: the stream is unchanged
    assert stream.series("ft.Fx", since_s=T0 + 1.0).value[0] == 100.0


def test_series_before_the_history_wraps_is_complete():
    stream = ft_stream(window=1)
    stream.push_wrench(T0, (1.0,) * 6)
    stream.tick(T0)
    series = stream.series("ft.Mz")
    assert series.complete
    assert len(series) == 1


# Validity


def test_ft_validity_propagates_to_the_series_and_the_newest_sample():
    stream = ft_stream(window=1)
    stream.push_wrench(T0, (1.0,) * 6)
    stream.tick(T0)
    stream.push_wrench(T0 + 0.001, (1.0,) * 6, usable=False)
    stream.tick(T0 + 0.002)
    unusable = stream.latest("ft.Fz")
    assert unusable is not None
    assert (unusable.valid, unusable.reason) == (False, UNUSABLE)
    stream.tick(T0 + 0.2)  # no sample since: stale
    newest = stream.latest("ft.M_abs")
    assert newest is not None
    assert not newest.valid
    assert newest.reason.startswith("stale")
    np.testing.assert_array_equal(stream.series("ft.Fx").valid, [True, False, False])


@dataclass
class Features:
    """A stand-in for VisionFeatures with the attributes the adapter reads."""

    valid: bool = True
    reason: str = ""
    l: float | None = 412.0  # noqa: E741 - the paper's symbol
    a: float | None = 0.25
    p: tuple[float, float] | None = (310.0, 122.5)
    g: float | None = -0.4
    curvature_max: float | None = 0.02
    curvature_sum: float | None = 0.3
    u: float | None = 0.3
    n: float | None = 0.25


def test_the_pipelines_vision_features_become_named_scalars():
    features = VisionFeatures(
        VisionStatus.OK,
        base_points=np.array([[100.0, 50.0], [116.0, 50.0], [130.0, 58.0]]),
        curvature=np.array([0.0, 0.01, 0.0]),
        length_px=32.1,
        angle_rad=0.26,
        free_end_px=(130.0, 58.0),
        tangent_rad=0.5,
        curvature_max=0.01,
        curvature_sum=0.01,
    )
    values = vision_values(features)
    assert set(values) == set(VISION_NAMES)
    assert (values["vision.p_u"], values["vision.p_v"]) == (130.0, 58.0)
    assert values["vision.kappa_max"] == 0.01
    assert values["vision.n"] == features.n


def test_vision_features_become_named_scalars():
    values = vision_values(Features())
    assert values["vision.p_u"] == 310.0
    assert values["vision.p_v"] == 122.5
    assert values["vision.l"] == 412.0
    assert set(values) == set(VISION_NAMES)
    stream = FeatureStream()
    stream.push_vision_features(T0, Features())
    assert stream.latest("vision.g") == FeatureSample(T0, -0.4, True)
    assert stream.latest("ft.Fz") is None  # vision samples are no F/T samples


def test_vision_validity_propagates():
    stream = FeatureStream()
    stream.push_vision_features(T0, Features(valid=False, reason="no workpiece", p=None))
    for name in VISION_NAMES:
        newest = stream.latest(name)
        assert newest is not None
        assert (newest.valid, newest.reason) == (False, "no workpiece")
    stream.push_vision(T0 + 0.04, {"vision.l": 400.0, "vision.g": math.nan})
    assert stream.latest("vision.l") == FeatureSample(T0 + 0.04, 400.0, True)
    for name in ("vision.g", "vision.a"):  # NaN, missing
        newest = stream.latest(name)
        assert newest is not None
        assert (newest.valid, newest.reason) == (False, NO_VALUE)
    np.testing.assert_array_equal(stream.series("vision.l").valid, [False, True])
    stream.push_vision(T0, {"vision.l": 1.0})  # captured before the newest: refused
    assert stream.vision_out_of_order == 1
    assert len(stream.series("vision.l")) == 2


def test_vision_adapter_names_a_missing_attribute():
    @dataclass
    class Partial:
        valid: bool = True
        l: float = 1.0  # noqa: E741

    with pytest.raises(TypeError, match=r"Partial has no 'a' for vision\.a"):
        vision_values(Partial())
    assert vision_values(Partial(), {"vision.l": ("l", None)}) == {"vision.l": 1.0}


# Detectors attached to named features


def moment_ramp(stream: FeatureStream, seconds: float, change_s: float) -> list[FeatureEvent]:
    """My rising at 0.01 N·m/s, then 0.03 N·m/s from change_s, Mx 0.02 N·m, noise 2e-5 N·m;
    Fx noise only (1e-5 N). F/T at 1 kHz, ticks at 100 Hz; the events of the ticks."""
    rng = np.random.default_rng(4)
    n = round(seconds / DT_S)
    t = np.arange(n) * DT_S
    my = 0.05 + 0.01 * t + 0.02 * np.clip(t - change_s, 0.0, None) + rng.normal(0, 2e-5, n)
    fx = rng.normal(0.0, 1e-5, n)
    events = []
    for j in range(n):
        stream.push_wrench(T0 + j * DT_S, (float(fx[j]), 0.0, 0.0, 0.02, float(my[j]), 0.0))
        if j % 10 == 9:
            events += stream.tick(T0 + j * DT_S + 0.0003)
    return events


def test_a_detector_on_ft_m_abs_fires_on_a_slope_change():
    stream = ft_stream(window=10)
    slope = SlopeChangeDetector(SlopeChangeParams.hose())
    on_force = SlopeChangeDetector(SlopeChangeParams.hose())  # Fx does not change: no event
    ringing = OscillationDetector(OscillationParams(t_min=5, a_min=1e-3, n_min=3))
    stream.attach("ft.M_abs", slope)
    stream.attach("ft.M_abs", ringing)
    stream.attach("ft.Fx", on_force)
    (found,) = moment_ramp(stream, seconds=4.0, change_s=2.0)
    assert found.feature == "ft.M_abs"
    assert isinstance(found.event, SlopeChangeEvent)
    assert found.event.signature == (0, 1, 1, 1)
    assert found.change_t_s == pytest.approx(T0 + 2.0, abs=0.03)
    delay_ticks = (found.t_s - found.change_t_s) / 0.01
    assert delay_ticks == pytest.approx(80 + 15, abs=2)  # k + eps_search, at the control rate
    # per tick: d|M|/dMy = My / |M| is about 0.955 over the window before the change
    assert found.event.slope_before == pytest.approx(0.955e-4, rel=0.02)
    assert found.event.slope_after == pytest.approx(3 * 0.96e-4, rel=0.02)
    assert on_force.slope is not None  # it was fed (and found its line flat)
    assert abs(on_force.slope) < 1e-6
    assert stream.detectors("ft.M_abs") == (slope, ringing)


def test_detectors_are_stepped_at_the_tick_and_reset_by_invalid_samples():
    stream = FeatureStream()
    recorder = Recorder()
    stream.attach("vision.l", recorder)
    assert recorder.calls == ["reset"]
    for j, (value, valid) in enumerate([(1.0, True), (2.0, True), (0.0, False), (0.0, False)]):
        stream.push_vision(T0 + 0.04 * j, {"vision.l": value}, valid)
    assert recorder.calls == ["reset"]  # nothing before the tick
    stream.tick(T0 + 0.2)
    assert recorder.calls == ["reset", 1.0, 2.0, "reset"]  # one reset per invalid stretch
    stream.push_vision(T0 + 0.2, {"vision.l": 4.0})
    stream.tick(T0 + 0.21)
    stream.tick(T0 + 0.22)  # no new vision sample: not stepped
    assert recorder.calls == ["reset", 1.0, 2.0, "reset", 4.0]


def test_an_event_carries_the_stamp_of_its_change():
    stream = FeatureStream()
    recorder = Recorder(fire_at=4, change_back=3)  # the 5th sample reports a change at the 2nd
    stream.push_vision(T0 - 1.0, {"vision.g": 0.0}, valid=False)
    stream.attach("vision.g", recorder)
    stream.push_vision(T0, {"vision.g": 0.0}, valid=False)  # resets nothing: nothing seen yet
    for j in range(1, 7):
        stream.push_vision(T0 + 0.04 * j, {"vision.g": 0.1 * j})
    (found,) = stream.tick(T0 + 1.0)
    assert found.feature == "vision.g"
    assert found.t_s == pytest.approx(T0 + 0.04 * 5)
    assert found.change_t_s == pytest.approx(T0 + 0.04 * 2)
    assert recorder.calls.count("reset") == 1


def test_samples_beyond_the_history_between_ticks_restart_the_detector():
    stream = FeatureStream(FeatureStreamConfig(history_s=0.05))  # 5 samples
    recorder = Recorder()
    stream.attach("vision.a", recorder)
    for j in range(8):
        stream.push_vision(T0 + j, {"vision.a": float(j)})
    stream.tick(T0 + 8)
    assert recorder.calls == ["reset", "reset", 3.0, 4.0, 5.0, 6.0, 7.0]


def test_attach_detach_and_reset():
    stream = FeatureStream()
    recorder = Recorder()
    stream.attach("vision.n", recorder)
    with pytest.raises(ValueError, match="attached already"):
        stream.attach("vision.u", recorder)
    stream.push_vision(T0, {"vision.n": 1.0})
    stream.reset_detectors("vision.n")  # e.g. once the move is under way
    stream.push_vision(T0 + 1, {"vision.n": 2.0})
    stream.tick(T0 + 1)
    assert recorder.calls == ["reset", "reset", 2.0]
    stream.detach(recorder)
    stream.push_vision(T0 + 2, {"vision.n": 3.0})
    stream.tick(T0 + 2)
    assert recorder.calls == ["reset", "reset", 2.0]
    assert stream.detectors("vision.n") == ()


def test_pushing_from_another_thread_while_ticking():
    stream = FeatureStream(
        FeatureStreamConfig(history_s=100.0, ft=FtFeatureConfig(window_samples=5, max_age_s=60))
    )
    n = 20_000

    def produce() -> None:
        for j in range(n):
            stream.push_wrench(T0 + j * DT_S, (float(j),) * 6)

    producer = threading.Thread(target=produce)
    producer.start()
    while producer.is_alive():
        stream.tick(T0 + n * DT_S)
    producer.join()
    stream.tick(T0 + n * DT_S)
    series = stream.series("ft.Mx")
    assert stream.ft.samples == n
    # every tick saw a consistent filter: the mean of 5 consecutive samples ending at its stamp
    newest_index = np.round((series.t_s - T0) / DT_S)
    assert len(np.unique(series.t_s)) >= 2  # ticks fell between pushes of the other thread
    np.testing.assert_allclose(series.value[series.valid], newest_index[series.valid] - 2.0)
    assert series.value[-1] == n - 3.0


def test_a_tare_restarts_the_detectors_of_ft_features():
    stream = ft_stream(window=1)
    recorder = Recorder()
    stream.attach("ft.Fz", recorder)

    def step(j: int) -> None:
        stream.push_wrench(T0 + 0.01 * j, (0.0, 0.0, 2.0, 0.0, 0.0, 0.0))
        stream.tick(T0 + 0.01 * j)

    step(0)
    stream.tare(2)
    for j in range(1, 4):
        step(j)  # the tare takes effect with the sample of step 2
    stream.set_offset((0.0, 0.0, 1.5, 0.0, 0.0, 0.0))
    for j in range(4, 6):
        step(j)
    assert recorder.calls == ["reset", 2.0, 2.0, "reset", 0.0, "reset", 0.5]
    assert not stream.taring
