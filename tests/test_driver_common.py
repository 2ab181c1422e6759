"""What every driver shares: live statistics and the cell file's sections."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest
from pydantic import BaseModel, ConfigDict, Field

from dlod.config import load_section, read_toml
from dlod.drivers.stats import LatencyStats, RateMeter, age_s
from dlod.errors import ConfigError


def test_rate_counts_the_last_window_only():
    meter = RateMeter(window_s=1.0, clock=lambda: 0.0)
    for k in range(300):
        meter.tick(now_s=k * 0.01)  # 100 Hz for 3 s
    assert meter.rate_hz(now_s=2.995) == pytest.approx(100, abs=1)
    assert meter.rate_hz(now_s=10.0) == 0
    assert meter.count == 300


def test_latency_percentiles_and_max():
    stats = LatencyStats(capacity=1000)
    for k in range(1, 1001):
        stats.add(k * 1e-6)
    stats.add(0.5)  # pushes out the first; the maximum stays
    summary = stats.summary()
    assert summary.count == 1001
    assert summary.p50_s == pytest.approx(501.5e-6, rel=1e-3)
    assert summary.max_s == 0.5
    assert summary.as_ms()["max_ms"] == 500.0
    assert LatencyStats().summary().count == 0


def test_age_of_nothing_is_infinite():
    assert math.isinf(age_s(None))
    assert age_s(1.0, now_s=3.5) == 2.5


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid")
    cycle_ms: float = Field(12.0, gt=0)


def test_a_section_is_validated_with_its_dotted_key(tmp_path):
    cell = tmp_path / "cell.toml"
    cell.write_text("[robot]\ncycle_ms = 4\n")
    assert load_section(cell, "robot", _Section).cycle_ms == 4.0
    cell.write_text("[robot]\ncycle_ms = -1\n")
    with pytest.raises(ConfigError, match=r"cell.toml: robot.cycle_ms: .*greater than 0"):
        load_section(cell, "robot", _Section)
    cell.write_text("[robot]\ncylce_ms = 4\n")
    with pytest.raises(ConfigError, match=r"robot.cylce_ms: Extra inputs"):
        load_section(cell, "robot", _Section)
    with pytest.raises(ConfigError, match=r"no \[ft\] section"):
        load_section(cell, "ft", _Section)


def test_bad_toml_names_the_file_and_line(tmp_path):
    cell = tmp_path / "cell.toml"
    cell.write_text("[robot]\ncycle_ms = = 4\n")
    with pytest.raises(ConfigError, match=r"cell.toml: not valid TOML: .*line 2"):
        read_toml(cell)
    with pytest.raises(ConfigError, match="cannot read"):
        read_toml(tmp_path / "missing.toml")


def test_only_dlod_probe_imports_the_drivers_libraries():
    check = (
        "import sys; from dlod.cli import _parser; _parser(with_probes={}); "
        "print(sorted(m for m in ('cv2', 'can') if m in sys.modules))"
    )
    for with_probes, expected in ((False, "[]"), (True, "['can', 'cv2']")):
        done = subprocess.run(
            [sys.executable, "-c", check.format(with_probes)],
            capture_output=True,
            text=True,
            check=True,
        )
        assert done.stdout.strip() == expected
