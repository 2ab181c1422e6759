"""The oscillation detector: damped ringing after a release, Table 1's P model, noise, garbage."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dlod.detect import (
    OscillationDetector,
    OscillationEvent,
    OscillationParams,
    SlopeChangeDetector,
    SlopeChangeParams,
)
from dlod.errors import InvalidSampleError
from fakes.signals import damped_release, damped_sine, piecewise_linear, with_noise

PARAMS = OscillationParams(t_min=8, a_min=1e-3, n_min=3)
NOISE = 2e-5  # half the paper's sigma_max, N·m
N, CHANGE = 700, 350


def run(detector: OscillationDetector, signal: np.ndarray) -> list[OscillationEvent]:
    return [e for x in signal.tolist() if (e := detector.update(x)) is not None]


RELEASE = damped_release(N, CHANGE, 0.3, 0.295, damping=0.02, period=40, slope_before=1e-4)
SINE = damped_sine(N, CHANGE, 0.3, amplitude=3e-3, damping=0.02, period=40)


@pytest.mark.parametrize("sigma", [0.0, NOISE])
def test_release_from_a_pressing_contact(sigma):
    # V/F -> V/E -> N (Figure 10): the moment rises, the end slips off, the DLO rings down.
    (event,) = run(OscillationDetector(PARAMS), with_noise(RELEASE, sigma, 1))
    assert event.signature == (-1, -1, 1)  # settles lower, first swing down, decaying
    assert 0 <= event.change_index - CHANGE <= 3
    assert event.level_before == pytest.approx(0.3, abs=1e-3)
    assert event.level_after == pytest.approx(0.295, abs=2e-4)
    assert event.period == pytest.approx(40, abs=2)
    assert event.damping == pytest.approx(0.02, rel=0.1)
    assert event.extrema == PARAMS.n_min


@pytest.mark.parametrize("sigma", [0.0, NOISE])
def test_table_1_model_from_rest(sigma):
    # a sine from rest: the rest level is the pivot, estimates need extrema of the sine only
    (event,) = run(OscillationDetector(OscillationParams(8, 1e-3, 4)), with_noise(SINE, sigma, 2))
    assert event.signature == (0, 1, 1)  # same centre, first swing up, decaying
    assert abs(event.change_index - CHANGE) <= 1
    assert event.level_after == pytest.approx(0.3, abs=1e-4)
    assert event.damping == pytest.approx(0.02, rel=0.1)
    assert event.amplitude > 0


@pytest.mark.parametrize("sigma", [0.0, NOISE])
def test_a_strongly_damped_release(sigma):
    # extrema 0.300, 0.288, 0.2904: three, each a_min from the one before; the swing after
    # the third is smaller than a_min
    release = damped_release(N, CHANGE, 0.3, 0.29, damping=0.08, period=40)
    (event,) = run(OscillationDetector(PARAMS), with_noise(release, sigma, 3))
    assert event.signature == (-1, -1, 1)
    assert abs(event.change_index - CHANGE) <= 1
    assert event.damping == pytest.approx(0.08, rel=0.1)
    assert event.level_after == pytest.approx(0.29, abs=1e-4)


def test_a_drop_that_rings_less_than_it_drops_needs_n_min_4_for_its_estimates():
    drop = np.where(np.arange(N) < CHANGE, 0.33, damped_release(N, CHANGE, 0.303, 0.3, 0.03, 25))
    (event,) = run(OscillationDetector(OscillationParams(5, 1e-3, 4)), drop)
    assert event.change_index == pytest.approx(CHANGE, abs=1)
    assert event.level_before == pytest.approx(0.33)
    assert event.level_after == pytest.approx(0.3, abs=1e-4)
    assert event.damping == pytest.approx(0.03, rel=0.1)
    assert event.amplitude == pytest.approx(-2.3e-3, rel=0.1)  # ringing, not the drop


def test_table_1_model_is_found_one_swing_earlier_with_n_min_3():
    (early,) = run(OscillationDetector(PARAMS), SINE)
    (late,) = run(OscillationDetector(OscillationParams(8, 1e-3, 4)), SINE)
    assert early.change_index == late.change_index == pytest.approx(CHANGE, abs=1)
    assert late.index - early.index == pytest.approx(20, abs=5)  # about half a period
    assert early.signature[1] == 1  # first swing up; centre and damping are biased (see module)


def test_report_comes_at_the_n_min_th_extremum():
    slow_decay = damped_sine(N, CHANGE, 0.3, amplitude=3e-3, damping=0.005, period=40)
    events = {
        n: run(OscillationDetector(OscillationParams(8, 1e-3, n)), slow_decay) for n in (3, 4, 5)
    }
    assert [len(e) for e in events.values()] == [1, 1, 1]
    indices = [e[0].index for e in events.values()]
    assert indices[0] < indices[1] < indices[2]
    assert [e[0].extrema for e in events.values()] == [3, 4, 5]


def test_growing_oscillation_has_negative_damping():
    growing = damped_sine(N, CHANGE, 0.3, amplitude=2e-3, damping=-0.005, period=40)
    (event, *_) = run(OscillationDetector(OscillationParams(8, 1e-3, 4)), growing)
    assert event.signature[2] == -1
    assert event.damping == pytest.approx(-0.005, rel=0.1)


def test_swings_faster_than_t_min_are_not_an_oscillation():
    fast = damped_sine(N, CHANGE, 0.3, amplitude=3e-3, damping=0.02, period=12)
    assert run(OscillationDetector(PARAMS), fast) == []
    assert len(run(OscillationDetector(OscillationParams(4, 1e-3, 3)), fast)) == 1


def test_swings_smaller_than_a_min_are_not_an_oscillation():
    small = damped_sine(N, CHANGE, 0.3, amplitude=4e-4, damping=0.0, period=40)
    assert run(OscillationDetector(PARAMS), small) == []


def test_swings_slower_than_t_max_are_not_an_oscillation():
    slow = damped_sine(2000, CHANGE, 0.3, amplitude=3e-3, damping=0.0, period=200)
    assert len(run(OscillationDetector(PARAMS), slow)) == 1
    assert run(OscillationDetector(OscillationParams(8, 1e-3, 3, t_max=60)), slow) == []


@pytest.mark.parametrize("direction", [-1, 1])
def test_a_second_release_after_a_short_rest_has_its_own_pivot(direction):
    # the first ringing has decayed 2.5 s later; the second starts from the rest, either way
    gap = 250
    signal = damped_release(2000, 400, 0.3, 0.295, 0.02, 40) + damped_release(
        2000, 400 + gap, 0.0, direction * 5e-3, 0.02, 40
    )
    first, second = run(OscillationDetector(PARAMS), with_noise(signal, NOISE, 0))
    assert first.change_index == pytest.approx(400, abs=2)
    assert second.change_index == pytest.approx(400 + gap, abs=3)
    assert second.signature == (direction, direction, 1)
    assert second.level_before == pytest.approx(0.295, abs=2e-4)


@pytest.mark.parametrize(
    ("params", "vibration"),
    [
        (PARAMS, 5e-4 * np.sin(2 * np.pi * np.arange(100_000) / 40)),  # peak-to-peak = a_min
        (
            OscillationParams(5, 1e-3, 3, t_max=60),
            3e-3 * np.sin(2 * np.pi * np.arange(100_000) / 140),  # swings of about t_max
        ),
    ],
    ids=["near a_min", "near t_max"],
)
def test_a_steady_vibration_is_one_event_however_long(params, vibration):
    events = run(OscillationDetector(params), with_noise(0.3 + vibration, NOISE, 1))
    assert len(events) <= 1


def test_noise_well_below_a_min_is_no_oscillation():
    noise = with_noise(np.full(100_000, 0.3), PARAMS.a_min / 10, 4)
    assert run(OscillationDetector(PARAMS), noise) == []


def test_ringing_while_the_robot_keeps_pushing_is_found():
    # the centre moves: the estimates are biased (see the module), the event is not
    signal = damped_release(3000, 400, 0.3, 0.295, 0.02, 40) + 1e-4 * np.arange(3000)
    (event, *_) = run(OscillationDetector(PARAMS), with_noise(signal, NOISE, 1))
    assert event.change_index == pytest.approx(400, abs=3)


def test_each_release_is_reported_once():
    # press, slip off, press again, slip off again
    twice = np.concatenate([RELEASE, RELEASE])
    events = run(OscillationDetector(PARAMS), twice)
    assert [e.change_index for e in events] == pytest.approx([CHANGE, N + CHANGE], abs=3)


def test_slope_changes_are_not_oscillations():
    signal = piecewise_linear(N, CHANGE, 2e-4, -2e-4, level=0.3)
    assert run(OscillationDetector(PARAMS), with_noise(signal, NOISE, 3)) == []


def test_the_slope_detector_does_not_fire_on_ringing():
    detector = SlopeChangeDetector(SlopeChangeParams.hose())
    events = [e for x in with_noise(SINE, NOISE, 4).tolist() if (e := detector.update(x))]
    assert events == []


def test_no_event_on_constant_slope_with_noise():
    signal = with_noise(piecewise_linear(100_000, 0, 1e-4, 1e-4, level=0.3), NOISE, 5)
    assert run(OscillationDetector(PARAMS), signal) == []


@pytest.mark.parametrize("bad", [math.nan, math.inf, 1e300])
def test_invalid_sample_raises_and_leaves_the_detector_unchanged(bad):
    reference = run(OscillationDetector(PARAMS), RELEASE)
    detector = OscillationDetector(PARAMS)
    events = []
    for j, x in enumerate(RELEASE.tolist()):
        if j in (0, CHANGE + 5):
            with pytest.raises(InvalidSampleError):
                detector.update(bad)
        if (event := detector.update(x)) is not None:
            events.append(event)
    assert events == reference


def test_reset_forgets_everything():
    detector = OscillationDetector(PARAMS)
    run(detector, SINE[: CHANGE + 30])
    detector.reset()
    assert run(detector, SINE) == run(OscillationDetector(PARAMS), SINE)


def test_internals_show_the_extremum_search():
    detector = OscillationDetector(PARAMS)
    assert detector.internals().samples == 0
    chains, reported_at = [], None
    for j, x in enumerate(RELEASE.tolist()):
        event = detector.update(x)
        inside = detector.internals()
        assert inside.samples == j + 1
        assert inside.pending_max is not None or inside.pending_min is not None
        chains.append(inside.chain)
        if event is not None:
            reported_at = j
            assert inside.reported
            assert inside.chain == PARAMS.n_min
            assert inside.swing_time > 0
    assert reported_at is not None
    assert max(chains[:CHANGE]) < PARAMS.n_min  # the ramp before the release is no chain
    assert set(detector.internals().to_dict()) == {
        "samples", "pending_max", "pending_min", "chain", "swing_time", "reported"
    }  # fmt: skip
    detector.reset()
    assert detector.internals().chain == 0


def test_parameters_are_validated():
    with pytest.raises(ValueError, match="n_min"):
        OscillationParams(t_min=8, a_min=1e-3, n_min=2)
    with pytest.raises(ValueError, match="t_max"):
        OscillationParams(t_min=8, a_min=1e-3, n_min=3, t_max=4)
    with pytest.raises(ValueError, match="a_min"):
        OscillationParams(t_min=8, a_min=math.nan, n_min=3)


@settings(max_examples=200, deadline=None)
@given(
    samples=st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=1, max_size=400),
    t_min=st.integers(1, 10),
    a_min=st.floats(1e-6, 10.0),
    n_min=st.integers(3, 5),
)
def test_any_finite_signal_gives_well_formed_events(samples, t_min, a_min, n_min):
    params = OscillationParams(t_min, a_min, n_min)
    for event in run(OscillationDetector(params), np.array(samples)):
        assert all(map(math.isfinite, (event.level_before, event.level_after, event.amplitude)))
        assert math.isfinite(event.damping)
        assert event.change_index <= event.index < len(samples)
        assert set(event.signature) <= {-1, 0, 1}
