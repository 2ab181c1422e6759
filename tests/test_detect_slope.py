"""The slope-change detector: the paper's Figure 8, every curve class, noise, garbage."""

from __future__ import annotations

import math
import tracemalloc
from itertools import pairwise

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from dlod.detect import MovingAverage, SlopeChangeDetector, SlopeChangeEvent, SlopeChangeParams
from dlod.errors import InvalidSampleError
from fakes.signals import kinks, piecewise_linear, with_noise

HOSE = SlopeChangeParams.hose()
NOISE = HOSE.sigma_max / 2  # half the paper's sigma_max: 2e-5 N·m
SEEDS = range(5)


def run(detector: SlopeChangeDetector, signal: np.ndarray) -> list[SlopeChangeEvent]:
    return [e for x in signal.tolist() if (e := detector.update(x)) is not None]


def figure_8_params(k: int = 20, eps: int = 5) -> SlopeChangeParams:
    return SlopeChangeParams(k, eps, sigma_max=1e-3, maxdev_max=4, dm_ratio_min=0.5, dm_min=0.1)


class TestFigure8:
    """Slopes 1 then 4, kink at i0, MSLs of k + 1 = 21 samples."""

    K, EPS, I0 = 20, 5, 100

    @pytest.fixture
    def trace(self) -> tuple[list[float | None], list[SlopeChangeEvent]]:
        detector = SlopeChangeDetector(figure_8_params(self.K, self.EPS))
        signal = piecewise_linear(self.I0 + 4 * self.K, self.I0, 1.0, 4.0)
        ratios, events = [], []
        for x in signal.tolist():
            event = detector.update(x)
            ratios.append(detector.dm_ratio)
            if event:
                events.append(event)
        return ratios, events

    def test_dm_ratio_is_zero_up_to_i0(self, trace):
        ratios, _ = trace
        assert ratios[: 2 * self.K] == [None] * (2 * self.K)  # needs two full MSLs
        flat = ratios[2 * self.K : self.I0 + 1]
        assert flat == pytest.approx([0.0] * len(flat), abs=1e-9)

    def test_dm_ratio_rises_to_its_extremum_3_at_i0_plus_k(self, trace):
        ratios, _ = trace
        rising = ratios[self.I0 : self.I0 + self.K + 1]
        assert all(b > a for a, b in pairwise(rising))
        assert ratios[self.I0 + self.K] == pytest.approx(3.0)
        assert max(r for r in ratios if r is not None) == pytest.approx(3.0)

    def test_dm_ratio_is_zero_again_after_i0_plus_2k(self, trace):
        ratios, _ = trace
        after = ratios[self.I0 + 2 * self.K + 1 :]
        assert after == pytest.approx([0.0] * len(after), abs=1e-9)
        assert ratios[self.I0 + 2 * self.K - 1] > 0

    def test_exactly_one_event_at_i0_plus_k_plus_eps(self, trace):
        _, events = trace
        assert len(events) == 1
        event = events[0]
        assert event.index == self.I0 + self.K + self.EPS
        assert event.change_index == self.I0
        assert event.signature == (0, 1, 1, 1)
        assert event.slope_before == pytest.approx(1.0)
        assert event.slope_after == pytest.approx(4.0)
        assert event.dm_ratio == pytest.approx(3.0)


# Figure 4's classes on a moment-like signal: level 0.3 N·m, slopes in N·m per 10 ms sample.
N, CHANGE = 700, 350
L_CURVES = {
    "change after constancy": (piecewise_linear(N, CHANGE, 0.0, -2e-4, level=0.3), (0, 0, -1, -1)),
    "roof": (piecewise_linear(N, CHANGE, 2e-4, -2e-4, level=0.3), (0, 1, -1, -1)),
    "valley": (piecewise_linear(N, CHANGE, -2e-4, 2e-4, level=0.3), (0, -1, 1, 1)),
    "slope change": (piecewise_linear(N, CHANGE, 1e-4, 3e-4, level=0.3), (0, 1, 1, 1)),
    "slope decrease": (piecewise_linear(N, CHANGE, 3e-4, 1e-4, level=0.3), (0, 1, 1, -1)),
    "slope to zero": (piecewise_linear(N, CHANGE, 2e-4, 0.0, level=0.3), (0, 1, 0, -1)),
    "jump up": (piecewise_linear(N, CHANGE, 0.0, 0.0, jump=5e-3, level=0.3), (1, 0, 0, 0)),
    "jump down, slope to zero": (
        piecewise_linear(N, CHANGE, 2e-4, 0.0, jump=-5e-3, level=0.3),
        (-1, 1, 0, -1),
    ),
}


@pytest.mark.parametrize("name", L_CURVES)
def test_curve_class_noise_free(name):
    signal, signature = L_CURVES[name]
    (event,) = run(SlopeChangeDetector(HOSE), signal)
    assert event.signature == signature
    assert event.change_index == CHANGE
    assert event.index == CHANGE + HOSE.k + HOSE.eps_search


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", L_CURVES)
def test_curve_class_with_noise(name, seed):
    signal, signature = L_CURVES[name]
    (event,) = run(SlopeChangeDetector(HOSE), with_noise(signal, NOISE, seed))
    assert event.signature == signature
    assert abs(event.change_index - CHANGE) <= 2
    assert event.index == event.change_index + HOSE.k + HOSE.eps_search


@pytest.mark.parametrize("sigma", [0.0, NOISE / 2, NOISE])
@pytest.mark.parametrize("where", [0.25, 0.5, 0.75])
def test_kinks_between_samples(sigma, where):
    # the two MSLs then cannot both be straight up to their shared sample
    signal = kinks(N, [CHANGE + where], [1e-4, 3e-4], level=0.3)
    for seed in SEEDS:
        (event,) = run(SlopeChangeDetector(HOSE), with_noise(signal, sigma, seed))
        assert event.signature == (0, 1, 1, 1)
        assert abs(event.change_index - (CHANGE + where)) <= 1
        assert event.slope_after == pytest.approx(3e-4, rel=0.05)


@pytest.mark.parametrize("sigma", [0.0, NOISE])
@pytest.mark.parametrize("steep", [1e-3, 1e-2])
def test_steep_slope_changes(sigma, steep):
    signal = kinks(N, [CHANGE + 0.5], [0.0, steep], level=0.3)
    (event,) = run(SlopeChangeDetector(HOSE), with_noise(signal, sigma, 1))
    assert event.signature == (0, 0, 1, 1)
    assert event.slope_after == pytest.approx(steep, rel=1e-3)


def smoothed(signal: np.ndarray, length: int) -> np.ndarray:
    average = MovingAverage(length)
    return np.array([average.update(x) for x in signal.tolist()])


@pytest.mark.parametrize("length", [2, 3, 5, 9])
@pytest.mark.parametrize(
    ("curve", "signature"),
    [
        (kinks(N, [CHANGE + 0.3], [1e-4, -1e-4], level=0.3), (0, 1, -1, -1)),
        (piecewise_linear(N, CHANGE, 0.0, 0.0, jump=5e-3, level=0.3), (1, 0, 0, 0)),
        (piecewise_linear(N, CHANGE, 2e-4, 0.0, jump=-5e-3, level=0.3), (-1, 1, 0, -1)),
    ],
    ids=["roof", "jump", "jump and slope to zero"],
)
def test_after_a_moving_average(length, curve, signature):
    # the filter rounds the change over `length` samples and delays it by (length - 1) / 2
    params = SlopeChangeParams.hose(junction_margin=(length + 1) // 2)
    for seed in SEEDS:
        (event,) = run(
            SlopeChangeDetector(params), smoothed(with_noise(curve, NOISE, seed), length)
        )
        assert event.signature == signature
        assert abs(event.change_index - (CHANGE + (length - 1) / 2)) <= 1.5


@pytest.mark.parametrize(
    ("before", "after"), [(0.0, 2e-4), (2e-4, 0.0), (2e-4, -2e-4), (1e-4, 3e-4)]
)
@pytest.mark.parametrize("jump", [-5e-3, -2e-3, 2e-3, 5e-3, 2e-2])
def test_jumps_with_a_slope_change(before, after, jump):
    # Table 2's V/E -> N and E/V -> N rows: a jump, and the slope changes too
    signal = piecewise_linear(N, CHANGE, before, after, jump=jump, level=0.3)
    for sigma in (0.0, NOISE):
        (event,) = run(SlopeChangeDetector(HOSE), with_noise(signal, sigma, 2))
        assert event.change_index == CHANGE
        assert event.signature[0] == (1 if jump > 0 else -1)
        assert event.jump == pytest.approx(jump, rel=0.02)
        assert event.signature[3] == (1 if after > before else -1)


@pytest.mark.parametrize("jump", [-2e-4, 1e-4, 4e-4])
def test_a_step_too_small_to_tell_from_a_kink_is_a_slope_change(jump):
    # below jump_min plus the slope change over the untested samples: reported with a = 0
    signal = piecewise_linear(N, CHANGE, 2e-4, -2e-4, jump=jump, level=0.3)
    (event,) = run(SlopeChangeDetector(HOSE), signal)
    assert event.signature == (0, 1, -1, -1)
    assert abs(event.change_index - CHANGE) <= 1


def test_jump_size_is_estimated():
    (event,) = run(SlopeChangeDetector(HOSE), L_CURVES["jump down, slope to zero"][0])
    assert event.jump == pytest.approx(-5e-3)
    assert event.slope_before == pytest.approx(2e-4)
    assert event.slope_after == pytest.approx(0.0, abs=1e-12)


def test_sign_of_the_feature_does_not_matter():
    signal, _ = L_CURVES["roof"]
    up = run(SlopeChangeDetector(HOSE), signal)
    down = run(SlopeChangeDetector(HOSE), -signal)
    assert [e.change_index for e in up] == [e.change_index for e in down] == [CHANGE]
    assert down[0].signature == tuple(-s for s in up[0].signature)


def test_small_relative_slope_change_is_not_a_transition():
    # 1e-3 -> 1.3e-3 per sample passes dm_min but is only a 30 % change (< dm_ratio_min)
    signal = piecewise_linear(N, CHANGE, 1e-3, 1.3e-3, level=0.3)
    assert run(SlopeChangeDetector(HOSE), signal) == []


def test_changes_are_found_one_after_another():
    # N -> E/F -> E/E as in Figure 12: flat, a gentle rise, a steeper rise, then a release.
    signal = kinks(1200, [300, 600, 900], [0.0, 5e-5, 2e-4, 0.0], level=0.3)
    events = run(SlopeChangeDetector(HOSE), with_noise(signal, NOISE, 7))
    assert [e.signature for e in events] == [(0, 0, 1, 1), (0, 1, 1, 1), (0, 1, 0, -1)]
    assert all(abs(e.change_index - c) <= 2 for e, c in zip(events, [300, 600, 900], strict=True))


def test_no_event_on_constant_slope_with_noise():
    signal = with_noise(piecewise_linear(100_000, 0, 1e-4, 1e-4, level=0.3), NOISE, 11)
    assert run(SlopeChangeDetector(HOSE), signal) == []


def test_no_event_on_a_constant_noisy_level():
    signal = with_noise(np.full(20_000, 0.3), NOISE, 12)
    assert run(SlopeChangeDetector(HOSE), signal) == []


def test_noise_above_sigma_max_invalidates_the_windows():
    signal, _ = L_CURVES["slope change"]
    assert run(SlopeChangeDetector(HOSE), with_noise(signal, 3 * HOSE.sigma_max, 3)) == []


def test_a_spike_in_a_window_invalidates_it():
    signal, _ = L_CURVES["slope change"]
    noisy = with_noise(signal, NOISE, 4)
    noisy[CHANGE + 40] += 20 * NOISE  # inside the MSL after the change
    assert run(SlopeChangeDetector(HOSE), noisy) == []
    assert len(run(SlopeChangeDetector(HOSE), with_noise(signal, NOISE, 4))) == 1


def test_changes_closer_than_k_have_no_straight_windows_and_are_not_reported():
    # Each MSL pair would straddle the other change; this is the method's resolution limit.
    signal = kinks(900, [300, 340], [0.0, 2e-4, 0.0], level=0.3)
    assert run(SlopeChangeDetector(HOSE), signal) == []
    signal = kinks(900, [300, 300 + HOSE.k], [0.0, 2e-4, 0.0], level=0.3)
    assert [e.change_index for e in run(SlopeChangeDetector(HOSE), signal)] == [300, 380]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1e300, -2e15])
def test_invalid_sample_raises_and_leaves_the_detector_unchanged(bad):
    signal, _ = L_CURVES["roof"]
    reference = run(SlopeChangeDetector(HOSE), signal)
    detector = SlopeChangeDetector(HOSE)
    events = []
    for j, x in enumerate(signal.tolist()):
        if j in (10, CHANGE, CHANGE + 50):
            with pytest.raises(InvalidSampleError) as info:
                detector.update(bad)
            assert info.value.index == j
        if (event := detector.update(x)) is not None:
            events.append(event)
    assert events == reference


def test_reset_forgets_everything():
    signal, _ = L_CURVES["valley"]
    detector = SlopeChangeDetector(HOSE)
    run(detector, signal[:400])
    detector.reset()
    assert detector.slope is None
    assert run(detector, signal) == run(SlopeChangeDetector(HOSE), signal)


def test_internals_follow_the_updates():
    k, eps, i0 = 20, 5, 100
    detector = SlopeChangeDetector(figure_8_params(k, eps))
    empty = detector.internals()
    assert empty.samples == 0
    assert empty.slope is None
    assert empty.sigma is None
    signal = piecewise_linear(i0 + 4 * k, i0, 1.0, 4.0)
    seen = []
    for x in signal.tolist():
        event = detector.update(x)
        inside = detector.internals()
        assert inside.slope == detector.slope
        assert inside.dm_ratio == detector.dm_ratio
        seen.append((inside, event))
    assert [s.samples for s, _ in seen] == list(range(1, len(signal) + 1))
    assert all(s.sigma is None for s, _ in seen[:k])
    assert all(s.sigma == pytest.approx(0.0, abs=1e-6) for s, _ in seen[k:i0])  # straight
    assert max(s.sigma for s, _ in seen[k:] if s.sigma is not None) > 1.0  # across the kink
    assert all(s.dm is None for s, _ in seen[: 2 * k])
    at_peak = seen[i0 + k][0]
    assert at_peak.slope_before == pytest.approx(1.0)
    assert at_peak.slope == pytest.approx(4.0)
    assert at_peak.dm == pytest.approx(3.0)
    assert at_peak.unexplained_step == pytest.approx(0.0, abs=1e-9)
    [(found, event)] = [(s, e) for s, e in seen if e is not None]
    assert found.last_change == event.change_index == i0
    assert seen[-1][0].to_dict()["last_change"] == i0
    detector.reset()
    assert detector.internals() == empty


def test_memory_stays_bounded():
    detector = SlopeChangeDetector(HOSE)
    signal = with_noise(piecewise_linear(60_000, 0, 1e-4, 1e-4), NOISE, 5).tolist()
    run(detector, np.array(signal[:10_000]))
    tracemalloc.start()
    before = tracemalloc.take_snapshot()
    for x in signal[10_000:]:
        detector.update(x)
    after = tracemalloc.take_snapshot()
    tracemalloc.stop()
    growth = sum(s.size_diff for s in after.compare_to(before, "filename"))
    assert growth < 16_384  # bytes, after 50 000 samples


def test_long_runs_do_not_drift():
    # 3 * 10^5 noisy samples wandering far from the first one: the running sums would drift by
    # about 1e-9 relative without their exact recomputation once per buffer length
    signal = with_noise(piecewise_linear(300_000, 0, 1e-4, 1e-4, level=0.3), NOISE, 9)
    detector = SlopeChangeDetector(HOSE)
    run(detector, signal)
    window = signal[-HOSE.k - 1 :]
    exact = np.polyfit(np.arange(HOSE.k + 1), window, 1)[0]
    assert detector.slope == pytest.approx(exact, rel=1e-10)


@pytest.mark.parametrize("margin", [0, 1, 2])
@pytest.mark.parametrize("width", [1, 2])
@pytest.mark.parametrize("where", [700, 701, 740])
def test_a_spike_on_a_straight_line_is_no_change(margin, width, where):
    # a sensor glitch, also right on the shared sample of the two MSLs (700 + k)
    line = with_noise(piecewise_linear(1500, 0, 5e-5, 5e-5, level=0.3), NOISE, 1)
    line[where : where + width] += 0.02
    params = SlopeChangeParams.hose(junction_margin=margin)
    assert run(SlopeChangeDetector(params), line) == []


def test_a_spike_after_a_moving_average_is_no_change():
    line = with_noise(np.full(1500, 0.3), NOISE, 2)
    line[700] += 0.05
    params = SlopeChangeParams.hose(junction_margin=3)
    assert run(SlopeChangeDetector(params), smoothed(line, 5)) == []


_slopes = st.floats(-5.0, 5.0).filter(lambda m: abs(m) < 1e-3 or abs(m) > 0.05)


@settings(max_examples=300, deadline=None)
@given(
    k=st.integers(8, 30),
    eps=st.integers(1, 8),
    before=_slopes,
    after=_slopes,
    level=st.floats(-100.0, 100.0),
)
def test_any_single_kink_on_a_sample_is_found_exactly_or_not_at_all(k, eps, before, after, level):
    params = SlopeChangeParams(k, eps, 1e-7, 4.5, dm_ratio_min=0.5, dm_min=0.01, jump_min=1.0)
    dm = after - before
    ratio = abs(dm) / max(abs(before), 0.01)
    assume(abs(abs(dm) - 0.01) > 1e-6 and abs(ratio - 0.5) > 1e-6)  # not on a threshold
    change = 3 * k + eps
    signal = piecewise_linear(6 * k + 3 * eps, change, before, after, level=level)
    events = run(SlopeChangeDetector(params), signal)
    expected = abs(dm) >= 0.01 and ratio >= 0.5
    assert len(events) == int(expected)
    if expected:
        (event,) = events
        assert event.change_index == change
        sign = 1 if dm > 0 else -1
        assert event.signature[0] == 0  # a kink is never reported as a jump
        assert event.signature[3] == sign


@settings(max_examples=200, deadline=None)
@given(
    k=st.integers(8, 30),
    eps=st.integers(1, 8),
    # at |slope| = dm_min the sign of a fitted slope is decided by rounding: left out
    slope=st.floats(-0.5, 0.5).filter(lambda s: abs(abs(s) - 0.01) > 1e-9),
    jump=st.floats(-50.0, 50.0).filter(lambda j: abs(j) > 2.0),
)
def test_any_single_jump_is_found_with_its_sign(k, eps, slope, jump):
    params = SlopeChangeParams(k, eps, 1e-6, 4.5, dm_ratio_min=0.5, dm_min=0.01, jump_min=1.0)
    change = 3 * k + eps
    signal = piecewise_linear(6 * k + 3 * eps, change, slope, slope, jump=jump)
    (event,) = run(SlopeChangeDetector(params), signal)
    assert event.change_index == change
    assert event.signature[0] == (1 if jump > 0 else -1)
    assert event.signature[1] == event.signature[2]
    assert event.signature[3] == 0
    assert event.jump == pytest.approx(jump, rel=1e-6)


@settings(max_examples=200, deadline=None)
@given(
    samples=st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=1, max_size=300),
    k=st.integers(6, 20),
    eps=st.integers(1, 6),
)
def test_any_finite_signal_gives_well_formed_events(samples, k, eps):
    params = SlopeChangeParams(k, eps, sigma_max=1.0, maxdev_max=6, dm_ratio_min=0.5, dm_min=1e-3)
    for event in run(SlopeChangeDetector(params), np.array(samples)):
        assert all(map(math.isfinite, (event.slope_before, event.slope_after, event.jump)))
        assert math.isfinite(event.dm_ratio)
        assert event.change_index < event.index < len(samples)
        assert set(event.signature) <= {-1, 0, 1}


@settings(max_examples=300, deadline=None)
@given(
    k=st.integers(8, 40),
    eps=st.integers(1, 8),
    where=st.floats(0.0, 1.0),
    before=st.floats(-1e-3, 1e-3),
    step=st.floats(3e-5, 1e-2),
    sign=st.sampled_from([-1, 1]),
)
def test_any_kink_between_samples_is_found(k, eps, where, before, step, sign):
    params = SlopeChangeParams(k, eps, 1e-5, 6, dm_ratio_min=0.5, dm_min=2e-5)
    after = before + sign * (step + abs(before))  # passes dm_min and dm_ratio_min
    change = 3 * k + eps + where
    signal = kinks(6 * k + 3 * eps, [change], [before, after], level=0.3)
    (event,) = run(SlopeChangeDetector(params), signal)
    assert abs(event.change_index - change) <= 1
    assert event.signature[0] == 0
    assert event.signature[3] == sign
