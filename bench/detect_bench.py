"""Benchmark of the transition detectors (not a test): cost per sample and detection quality.

    python bench/detect_bench.py            # about a minute on a 2-core machine
    python bench/detect_bench.py --quick    # fewer signals, for a smoke run

Prints three tables; bench/README.md records a run.

1. Cost per sample of SlopeChangeDetector for k = 20, 80, 800 (must not grow with k) and of
   OscillationDetector, on a noisy ramp and on a signal full of kinks.
2. Detection quality on synthetic signals of four classes (kinks, jumps, roofs, damped
   oscillations after a release) at three noise levels: F1 with a margin of 10 samples on the
   change index, mean and largest detection delay (event index minus true change), and false
   alarms per 10^4 samples. "paper" runs both online detectors with the Figure 12 hose set
   (and OscillationParams(5, 1e-3, 3, t_max=60)). The offline references are ruptures
   Window(width=2k) with model "clinear" (a continuous linear spline, as asked for) and with
   model "linear" (independent lines, regressors [t, 1], which can also follow a jump), both told
   the true number of changes (an oracle the online detector is not given). A breakpoint b is
   the first sample of the new segment; the clinear model pins its kink at b - 1, which is what
   is scored for it.
3. The largest jump a kink between samples can fake through two valid windows (see
   SlopeChangeParams.jump_threshold), for maxdev_max = 6 and junction margins 0, 1 and 3.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np
import ruptures as rpt

from dlod.detect import (
    MovingAverage,
    OscillationDetector,
    OscillationParams,
    SlopeChangeDetector,
    SlopeChangeParams,
)
from fakes.signals import damped_release, kinks, with_noise

HOSE = SlopeChangeParams.hose()
RINGING = OscillationParams(t_min=5, a_min=1e-3, n_min=3, t_max=60)
MARGIN = 10  # samples, on the change index
LENGTH = 3000  # samples per signal (30 s at 100 Hz)
CHANGES = 4  # per signal, at least 500 samples apart
NOISE_LEVELS = (1e-5, 2e-5, 4e-5)  # N·m: a quarter, half and all of the paper's sigma_max
LEVEL = 0.05  # N·m, a hose's |M| range


def per_sample_cost(quick: bool) -> None:
    n = 20_000 if quick else 100_000
    rng = np.random.default_rng(0)
    ramp = (LEVEL + 1e-4 * np.arange(n) + rng.normal(0, 2e-5, n)).tolist()
    changes = list(range(1000, n - 1000, 1000))
    slopes = [1e-4 * (-1) ** j * (1 + j % 3) for j in range(len(changes) + 1)]
    busy = with_noise(kinks(n, changes, slopes, LEVEL), 2e-5, 1).tolist()
    print(f"## Cost per sample ({n} samples, median of 3 runs)\n")
    print("| detector | k | noisy ramp, µs | kink every 1000 samples, µs |")
    print("|---|---|---|---|")
    for k in (20, 80, 800):
        params = SlopeChangeParams.hose(k=k)
        row = [_cost(partial(SlopeChangeDetector, params), s) for s in (ramp, busy)]
        print(f"| SlopeChangeDetector | {k} | {row[0]:.2f} | {row[1]:.2f} |")
    row = [_cost(partial(OscillationDetector, RINGING), s) for s in (ramp, busy)]
    print(f"| OscillationDetector | - | {row[0]:.2f} | {row[1]:.2f} |\n")


def _cost(
    make: Callable[[], SlopeChangeDetector | OscillationDetector], samples: list[float]
) -> float:
    runs = []
    for _ in range(3):
        detector = make()
        update = detector.update
        start = time.perf_counter()
        for x in samples:
            update(x)
        runs.append((time.perf_counter() - start) / len(samples) * 1e6)
    return statistics.median(runs)


@dataclass
class Case:
    signal: np.ndarray
    changes: list[float]  # true change positions, between samples where they fall there
    smoothing: int = 1  # moving average applied to the signal (the detectors get its margin)


def _positions(rng: np.random.Generator) -> list[float]:
    """Four changes at least 500 samples apart, each at a random point between two samples."""
    gaps = rng.integers(500, 650, CHANGES)
    return [float(c) + rng.uniform(0, 1) for c in np.cumsum(gaps) + 200]


def _slope_after(rng: np.random.Generator, before: float) -> float:
    """A slope that differs by at least 5e-5 per sample and 75 % from the one before."""
    while True:
        slope = rng.uniform(-2e-4, 2e-4)
        step = abs(slope - before)
        if step >= 5e-5 and step >= 0.75 * abs(before):
            return slope


def make_kinks(rng: np.random.Generator) -> Case:
    changes = _positions(rng)
    slopes = [rng.uniform(-1e-4, 1e-4)]
    while len(slopes) <= CHANGES:
        slopes.append(_slope_after(rng, slopes[-1]))
    return Case(kinks(LENGTH, changes, slopes, LEVEL), changes)


def make_smoothed_kinks(rng: np.random.Generator) -> Case:
    """Kinks seen through a 5-sample moving average, as the paper filters: 2 samples late."""
    case = make_kinks(rng)
    average = MovingAverage(5)
    smoothed = np.array([average.update(x) for x in case.signal.tolist()])
    return Case(smoothed, [c + 2 for c in case.changes], smoothing=5)


def make_roofs(rng: np.random.Generator) -> Case:
    changes = _positions(rng)
    sign = rng.choice([-1, 1])
    slopes = [sign * (-1) ** j * rng.uniform(5e-5, 2e-4) for j in range(CHANGES + 1)]
    return Case(kinks(LENGTH, changes, slopes, LEVEL), changes)


def make_jumps(rng: np.random.Generator) -> Case:
    """Jumps of 1 to 10 mN·m; every other one with a slope change (Table 2's V/E -> N)."""
    changes = [float(int(c)) for c in _positions(rng)]  # the first sample after the jump
    slopes = [rng.uniform(-1e-4, 1e-4)]
    for j in range(CHANGES):
        slopes.append(_slope_after(rng, slopes[-1]) if j % 2 else slopes[-1])
    signal = kinks(LENGTH, changes, slopes, LEVEL)
    for change in changes:
        signal[int(change) :] += rng.uniform(1e-3, 1e-2) * rng.choice([-1, 1])
    return Case(signal, changes)


def make_releases(rng: np.random.Generator) -> Case:
    """A steady level released, alternately down and up, ringing to the new level.

    Every other release first jumps part of the way (20 to 60 %) and rings over the rest, as
    when a pressed DLO slips off an edge and loses its contact force at once.
    """
    changes = [float(int(c)) for c in _positions(rng)]
    signal = np.full(LENGTH, LEVEL)
    level = LEVEL
    for j, change in enumerate(changes):
        direction = (-1) ** (j + 1)
        new_level = level + direction * rng.uniform(2e-3, 8e-3)
        jumped = 0.0 if j % 2 == 0 else rng.uniform(0.2, 0.6)
        start = level + jumped * (new_level - level)
        ringing = damped_release(
            LENGTH, int(change), start, new_level, rng.uniform(0.01, 0.04), rng.uniform(20, 50)
        )
        signal = np.where(np.arange(LENGTH) >= change, ringing, signal)
        level = new_level
    return Case(signal, changes)


CLASSES = {
    "kinks": make_kinks,
    "kinks, moving average 5": make_smoothed_kinks,
    "jumps": make_jumps,
    "roofs": make_roofs,
    "damped oscillations": make_releases,
}


def paper(signal: np.ndarray, smoothing: int) -> tuple[list[int], list[int]]:
    """Change indices and detection indices of both online detectors."""
    slope = SlopeChangeParams.hose(junction_margin=(smoothing + 1) // 2)
    detectors = (SlopeChangeDetector(slope), OscillationDetector(RINGING))
    events = [e for x in signal.tolist() for d in detectors if (e := d.update(x)) is not None]
    return [e.change_index for e in events], [e.index for e in events]


def ruptures_clinear(signal: np.ndarray, n_changes: int) -> list[int]:
    algo = rpt.Window(width=2 * HOSE.k, model="clinear", jump=1).fit(signal)
    return [int(b) - 1 for b in algo.predict(n_bkps=n_changes)[:-1]]


def ruptures_linear(signal: np.ndarray, n_changes: int) -> list[int]:
    t = np.arange(len(signal)) / len(signal)
    regression = np.column_stack([signal, t, np.ones_like(t)])
    algo = rpt.Window(width=2 * HOSE.k, model="linear", jump=1).fit(regression)
    return [int(b) for b in algo.predict(n_bkps=n_changes)[:-1]]


OFFLINE = {"ruptures clinear": ruptures_clinear, "ruptures linear": ruptures_linear}


def match(truth: list[float], predicted: list[int]) -> list[tuple[float, int]]:
    """Pairs (true, predicted index in list), each prediction used once, |error| <= MARGIN."""
    free = set(range(len(predicted)))
    pairs = []
    for t in truth:
        near = [j for j in free if abs(predicted[j] - t) <= MARGIN]
        if near:
            best = min(near, key=lambda j: abs(predicted[j] - t))
            free.discard(best)
            pairs.append((t, best))
    return pairs


@dataclass
class Score:
    true: int = 0
    predicted: int = 0
    hits: int = 0
    samples: int = 0
    delays: list[float] | None = None

    def f1(self) -> float:
        if self.hits == 0:
            return 0.0
        precision, recall = self.hits / self.predicted, self.hits / self.true
        return 2 * precision * recall / (precision + recall)

    def false_alarms(self) -> float:
        return (self.predicted - self.hits) / self.samples * 1e4


def quality(quick: bool) -> None:
    signals = 4 if quick else 20
    print(
        f"## Detection quality ({signals} signals x {CHANGES} changes per cell, margin {MARGIN})\n"
    )
    print("| class | noise σ (N·m) | method | F1 | delay mean / max | false alarms / 10^4 |")
    print("|---|---|---|---|---|---|")
    for name, make in CLASSES.items():
        for sigma in NOISE_LEVELS:
            online = Score(delays=[])
            offline = {method: Score() for method in OFFLINE}
            for seed in range(signals):
                case = make(np.random.default_rng(seed))
                signal = with_noise(case.signal, sigma, 1000 + seed)
                changes, detected_at = paper(signal, case.smoothing)
                _add(online, case.changes, changes, detected_at)
                for method, find in OFFLINE.items():
                    _add(offline[method], case.changes, find(signal, len(case.changes)), None)
            delays = online.delays or [0]
            delay = f"{statistics.mean(delays):.0f} / {max(delays):.0f}" if online.hits else "-"
            print(f"| {name} | {sigma:g} | paper (online) | {online.f1():.2f} | {delay} | "
                  f"{online.false_alarms():.1f} |")  # fmt: skip
            for method, score in offline.items():
                print(f"| {name} | {sigma:g} | {method} | {score.f1():.2f} | offline | "
                      f"{score.false_alarms():.1f} |")  # fmt: skip
    print()


def _add(
    score: Score, truth: list[float], predicted: list[int], detected: list[int] | None
) -> None:
    pairs = match(truth, predicted)
    score.true += len(truth)
    score.predicted += len(predicted)
    score.hits += len(pairs)
    score.samples += LENGTH
    if detected is not None and score.delays is not None:
        score.delays.extend(detected[j] - t for t, j in pairs)


def apparent_jumps() -> None:
    print("## Largest jump a noise-free kink fakes through two valid windows\n")
    print("| k | junction_margin | worst jump / sigma_max | where (samples after the kink) |")
    print("|---|---|---|---|")
    for k in (20, 80, 800):
        for margin in (0, 1, 3):
            worst, where = _worst_apparent_jump(k, margin, maxdev_max=6.0)
            print(f"| {k} | {margin} | {worst:.2f} | {where} |")
    print()


def _worst_apparent_jump(k: int, margin: int, maxdev_max: float) -> tuple[float, int]:
    """What the jump test of SlopeChangeDetector sees, for every junction near a unit kink.

    Scale-free: a window pair counts if both pass the MaxDev test (sigma_max is then the larger
    RMS deviation); the jump is the step of the two fitted lines at the junction c beyond
    |Δm| (margin + 1), as in SlopeChangeDetector._confirm.
    """
    kink = 4 * k
    f = kinks(8 * k, [kink + 0.5], [0.0, 1.0])
    worst, where = 0.0, 0
    for c in range(kink - 2 * k, kink + 2 * k):
        left = _fit(f, c - 1 - k, c - 1 - margin)
        right = _fit(f, c + margin, c + k)
        sigma = max(left[2], right[2])
        if sigma < 1e-12 or left[3] > maxdev_max * left[2] or right[3] > maxdev_max * right[2]:
            continue
        step = (right[1] + right[0] * c) - (left[1] + left[0] * c)
        unexplained = max(0.0, abs(step) - abs(right[0] - left[0]) * (margin + 1))
        if unexplained / sigma > worst:
            worst, where = unexplained / sigma, c - kink
    return worst, where


def _fit(f: np.ndarray, start: int, stop: int) -> tuple[float, float, float, float]:
    """Slope, intercept at index 0, RMS and largest deviation of f[start..stop]."""
    x = np.arange(start, stop + 1)
    slope, intercept = np.polyfit(x, f[start : stop + 1], 1)
    residual = f[start : stop + 1] - (slope * x + intercept)
    return slope, intercept, float(np.sqrt(np.mean(residual**2))), float(np.abs(residual).max())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer samples and signals")
    args = parser.parse_args()
    per_sample_cost(args.quick)
    quality(args.quick)
    apparent_jumps()


if __name__ == "__main__":
    main()
