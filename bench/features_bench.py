"""Benchmark of the F/T feature path (not a test): cost per F/T sample and per control tick.

    python bench/features_bench.py           # about 30 s on a 2-core machine
    python bench/features_bench.py --quick   # smoke run

F/T samples at 1 kHz go into a FeatureStream (six moving averages of 10 samples, the window of
one control period); every 10th sample a control tick takes the eight F/T features and steps the
detectors attached. Prints the median of 3 runs of each case; bench/README.md records a run.

1. Per F/T sample: ``push_ft`` with driver ``FtSample`` objects (as ``FtDriver.add_callback``
   hands them out), ``push_wrench`` with plain tuples, and ``FtFeatures.push`` without the
   stream's lock; for comparison the driver's own ``WrenchFilter`` moving average on numpy
   arrays (the filter the features make redundant).
2. Per tick: ``tick`` with no detector, with the Figure 12 hose slope detector and an
   oscillation detector on ``ft.M_abs``, and with both on all eight F/T features; then
   ``latest`` and ``series`` over the last second.
3. The whole path as the control process runs it: 1000 samples and 100 ticks per second of
   signal, in percent of one core.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np

from dlod.detect import OscillationDetector, OscillationParams, SlopeChangeDetector
from dlod.detect.params import SlopeChangeParams
from dlod.drivers.ft_sensor import FtSample, Status
from dlod.drivers.ft_sensor.codec import Wrench
from dlod.drivers.ft_sensor.config import FilterConfig
from dlod.drivers.ft_sensor.driver import WrenchFilter
from dlod.features import FeatureStream, FtFeatures
from dlod.features.names import FT_FEATURES

RATE_HZ = 1000.0
PER_TICK = 10  # F/T samples per control tick
T0 = 1000.0


def signal(n: int) -> list[tuple[float, ...]]:
    """A noisy |M|-like ramp in My, noise on every other component."""
    rng = np.random.default_rng(0)
    wrench = rng.normal(0.0, 1e-3, (n, 6))
    wrench[:, 4] += 0.05 + 1e-5 * np.arange(n)
    return [tuple(row) for row in wrench.tolist()]


def driver_samples(wrenches: list[tuple[float, ...]]) -> list[FtSample]:
    samples = []
    for j, w in enumerate(wrenches):
        wrench = Wrench((w[0], w[1], w[2]), (w[3], w[4], w[5]))
        samples.append(
            FtSample(T0 + j / RATE_HZ, j, Status(0), (0,) * 6, (), wrench, wrench, wrench)
        )
    return samples


def median_us(run: Callable[[], int], repeats: int = 3) -> float:
    """Median over ``repeats`` runs of the time per item; ``run`` returns how many it did."""
    costs = []
    for _ in range(repeats):
        start = time.perf_counter()
        items = run()
        costs.append((time.perf_counter() - start) / items * 1e6)
    return statistics.median(costs)


def attach(stream: FeatureStream, names: tuple[str, ...]) -> None:
    for name in names:
        stream.attach(name, SlopeChangeDetector(SlopeChangeParams.hose()))
        stream.attach(name, OscillationDetector(OscillationParams(t_min=5, a_min=1e-3, n_min=3)))


def per_sample(n: int) -> None:
    wrenches = signal(n)
    samples = driver_samples(wrenches)
    stamps = [T0 + j / RATE_HZ for j in range(n)]

    def push_ft() -> int:
        stream = FeatureStream()
        for sample in samples:
            stream.push_ft(sample)
        return n

    def push_wrench() -> int:
        stream = FeatureStream()
        for stamp, wrench in zip(stamps, wrenches, strict=True):
            stream.push_wrench(stamp, wrench)
        return n

    def bare() -> int:
        path = FtFeatures()
        for stamp, wrench in zip(stamps, wrenches, strict=True):
            path.push(stamp, wrench)
        return n

    def driver_filter() -> int:
        arrays = [np.array(w) for w in wrenches]
        average = WrenchFilter(FilterConfig(kind="moving_average", window_samples=10))
        for stamp, array in zip(stamps, arrays, strict=True):
            average.step(array, stamp)
        return n

    def usable() -> int:
        for sample in samples:
            _ = sample.usable
        return n

    print(f"\n## Per F/T sample ({n} samples, median of 3), µs\n")
    print("| path | µs |\n|---|---|")
    for name, run in [
        ("FeatureStream.push_ft(FtSample)", push_ft),
        ("FeatureStream.push_wrench(t, tuple)", push_wrench),
        ("FtFeatures.push (no lock)", bare),
        ("of which FtSample.usable", usable),
        ("driver WrenchFilter moving average (numpy)", driver_filter),
    ]:
        print(f"| {name} | {median_us(run):.2f} |")


def per_tick(ticks: int) -> None:
    n = ticks * PER_TICK
    wrenches = signal(n)
    stamps = [T0 + j / RATE_HZ for j in range(n)]

    def tick_us(names: tuple[str, ...]) -> float:
        """Median over 3 runs of the time per tick alone (the pushes between not counted)."""
        costs = []
        for _ in range(3):
            stream = FeatureStream()
            attach(stream, names)
            spent = 0.0
            for j, (stamp, wrench) in enumerate(zip(stamps, wrenches, strict=True)):
                stream.push_wrench(stamp, wrench)
                if j % PER_TICK == PER_TICK - 1:
                    start = time.perf_counter()
                    stream.tick(stamp)
                    spent += time.perf_counter() - start
            costs.append(spent / ticks * 1e6)
        return statistics.median(costs)

    stream = FeatureStream()
    for j, (stamp, wrench) in enumerate(zip(stamps, wrenches, strict=True)):
        stream.push_wrench(stamp, wrench)
        if j % PER_TICK == PER_TICK - 1:
            stream.tick(stamp)
    one_s_ago = stamps[-1] - 1.0

    def latest() -> int:
        for _ in range(10_000):
            stream.latest("ft.M_abs")
        return 10_000

    def series() -> int:
        for _ in range(2000):
            stream.series("ft.M_abs", since_s=one_s_ago)
        return 2000

    print(f"\n## Per control tick ({ticks} ticks, median of 3), µs\n")
    print("| call | µs |\n|---|---|")
    print(f"| tick, no detector | {tick_us(()):.2f} |")
    print(f"| tick, slope + oscillation on ft.M_abs | {tick_us(('ft.M_abs',)):.2f} |")
    print(f"| tick, slope + oscillation on all 8 F/T features | {tick_us(FT_FEATURES):.2f} |")
    print(f"| latest('ft.M_abs') | {median_us(latest):.2f} |")
    print(f"| series('ft.M_abs', last 1 s of a full 10 s history) | {median_us(series):.2f} |")


def whole_path(seconds: int) -> None:
    n = round(seconds * RATE_HZ)
    samples = driver_samples(signal(n))
    rows = []
    for label, names in [
        ("no detector", ()),
        ("slope + oscillation on ft.M_abs", ("ft.M_abs",)),
        ("slope + oscillation on all 8", FT_FEATURES),
    ]:

        def run(names: tuple[str, ...] = names) -> int:
            stream = FeatureStream()
            attach(stream, names)
            for j, sample in enumerate(samples):
                stream.push_ft(sample)
                if j % PER_TICK == PER_TICK - 1:
                    stream.tick(sample.stamp_s)
            return seconds

        rows.append((label, median_us(run) / 1e6 * 100))  # s per s of signal, in %
    print(f"\n## 1 kHz F/T + 100 Hz ticks ({seconds} s of signal, median of 3)\n")
    print("| detectors | % of one core |\n|---|---|")
    for label, share in rows:
        print(f"| {label} | {share:.2f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer samples, for a smoke run")
    quick = parser.parse_args().quick
    per_sample(20_000 if quick else 200_000)
    per_tick(2_000 if quick else 20_000)
    whole_path(5 if quick else 60)


if __name__ == "__main__":
    main()
