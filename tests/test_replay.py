"""``dlod replay``: the detectors re-run over a recording find what ran online; bad files."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dlod.cli import EXIT_INPUT_ERROR, main
from dlod.detect import (
    OscillationDetector,
    OscillationParams,
    SlopeChangeDetector,
    SlopeChangeParams,
)
from dlod.detect.config import DetectorConfig
from dlod.errors import RecordingFileError
from dlod.features import FeatureStream, FeatureStreamConfig
from dlod.features.ft import FtFeatureConfig
from dlod.record import schema
from dlod.record.messages import (
    detector_message,
    detectors_metadata,
    event_message,
    feature_message,
)
from dlod.record.replay import replay
from dlod.record.writer import Recorder, RecorderConfig
from fakes.signals import damped_release, kinks, with_noise

ROOT = Path(__file__).resolve().parent.parent
PERIOD_S = 0.01
N, CONTACT, EDGE, SLIP = 1300, 300, 600, 900
RESET_AT = 450  # the loop restarts the detectors (a new move)
GAP = range(1000, 1012)  # no F/T samples: the feature goes stale, the detectors restart
OSCILLATION = OscillationParams(t_min=5, a_min=1e-3, n_min=4, t_max=60)


def hose_moment() -> np.ndarray:
    """|M| of a hose meeting a face, then an edge, then slipping off (as in the example)."""
    pressed = kinks(N, [CONTACT, EDGE], [0.0, 3e-5, 1e-4], level=8e-3)
    ringing = damped_release(N, SLIP, 8e-3 + 3e-3, 8e-3, damping=0.03, period=25)
    return with_noise(np.where(np.arange(N) < SLIP, pressed, ringing), 2e-5, seed=7)


def record_run(path: Path, *, internals: bool = True, parameters: bool = True) -> None:
    """The control loop's part: F/T samples into a feature stream, detectors on ft.M_abs."""
    stream = FeatureStream(FeatureStreamConfig(ft=FtFeatureConfig(window_samples=1)))
    stream.attach("ft.M_abs", SlopeChangeDetector(SlopeChangeParams.hose()))
    stream.attach("ft.M_abs", OscillationDetector(OSCILLATION))
    detectors = stream.detectors("ft.M_abs")
    metadata = {schema.DETECTORS_METADATA: detectors_metadata({"ft.M_abs": detectors})}
    now = [0.0]
    config = RecorderConfig(chunk_size=16 << 10)  # chunks of a few hundred ticks
    with Recorder(
        path, config, clock=lambda: now[0], metadata=metadata if parameters else None
    ) as rec:
        for j, m in enumerate(hose_moment().tolist()):
            t = now[0] = j * PERIOD_S
            if j not in GAP:
                stream.push_wrench(t, [0.0, 0.0, -0.45, 0.0, m, 0.0])
            if j == RESET_AT:
                stream.reset_detectors("ft.M_abs")
            found = stream.tick(t)
            sample = stream.latest("ft.M_abs")
            assert sample is not None
            rec.record(
                schema.feature_topic("ft.M_abs"), sample.t_s, feature_message("ft.M_abs", sample)
            )
            if internals:
                message = detector_message("ft.M_abs", sample.t_s, detectors)
                rec.record(schema.detect_topic("ft.M_abs"), t, message)
            for event in found:
                rec.record(schema.EVENTS, event.t_s, event_message(event))


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("replay") / "hose.mcap"
    record_run(path)
    return path


def replay_cli(
    capsys: pytest.CaptureFixture[str], *args: str | Path
) -> tuple[int, list[dict[str, Any]], str]:
    status = main(["replay", *map(str, args)])
    out, err = capsys.readouterr()
    return status, [json.loads(line) for line in out.splitlines()], err


def test_replay_finds_the_events_found_online(recording):
    result = replay(recording)
    assert result.complete
    assert result.config_source == "recording"
    assert result.config.slope == SlopeChangeParams.hose()
    assert result.config.oscillation == OSCILLATION
    assert [(e.event.kind, e.event.signature) for e in result.events] == [
        ("L", (0, 0, 1, 1)),  # N -> E/F
        ("L", (0, 1, 1, 1)),  # E/F -> E/E, found by the detectors restarted at RESET_AT
        ("P", (-1, -1, 1)),  # slipping off
    ]
    assert [e.change_sample for e in result.events] == pytest.approx([CONTACT, EDGE, SLIP], abs=3)
    assert result.events[1].event.change_index == result.events[1].change_sample - RESET_AT
    assert result.same
    assert all(result.online_matched)
    assert len(result.online) == 3
    assert RESET_AT in result.restarts  # from the detector's counts
    assert any(GAP.start < r <= GAP.stop + 5 for r in result.restarts)  # after the stale samples
    assert np.isnan(result.run.signal[GAP.start + 8])  # invalid samples are not drawn


def test_without_internals_the_restart_of_the_loop_is_unknown(tmp_path):
    path = tmp_path / "plain.mcap"
    record_run(path, internals=False)
    result = replay(path)
    assert not result.has_detect_channel
    assert RESET_AT not in result.restarts
    assert not result.same  # the edge's change index counts from another start


def test_the_command_prints_both_sides_and_plots(recording, tmp_path, capsys):
    plot = tmp_path / "replay.png"
    status, lines, err = replay_cli(capsys, recording, "--plot", plot)
    assert status == 0
    assert err == ""
    sources = [line["source"] for line in lines]
    assert sources == ["replay"] * 3 + ["online"] * 3 + ["comparison"]
    comparison = lines[-1]
    assert comparison["same"] is True
    assert comparison["replay_change_indexes"] == comparison["online_change_indexes"]
    assert all(line["online"] for line in lines[:3])
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert plot.stat().st_size > 20_000


def test_parameters_given_replace_the_recorded_ones(recording, capsys):
    status, lines, err = replay_cli(capsys, recording, "--preset", "hose", "--dm-min", "1")
    assert status == 0
    assert "no oscillation parameters" in err
    assert lines[-1]["replay_events"] == 0
    assert lines[-1]["online_events"] == 3
    assert lines[-1]["same"] is False
    assert not any(line["replay"] for line in lines if line["source"] == "online")


def test_a_recording_cut_short_replays_up_to_its_last_chunk(recording, tmp_path, capsys):
    cut = tmp_path / "cut.mcap"
    data = recording.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    result = replay(cut)
    assert not result.complete
    assert 0 < len(result.stamps) < N
    status, lines, err = replay_cli(capsys, cut)
    assert status == 0
    assert "no summary (cut short)" in err
    assert lines[-1]["samples"] == len(result.stamps)


def test_bad_files_are_one_line_errors(tmp_path, capsys):
    text = tmp_path / "notes.mcap"
    text.write_text("hi\n")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    header_only = tmp_path / "header.mcap"
    header_only.write_bytes(b"\x89MCAP0\r\n\x01")
    for path, message in (
        (tmp_path / "missing.mcap", "No such file or directory"),
        (text, "not an MCAP file (no MCAP magic)"),
        (empty, "empty file, not an MCAP recording"),
        (header_only, "no channels: cut short before its first flush"),
    ):
        status, lines, err = replay_cli(capsys, path)
        assert status == EXIT_INPUT_ERROR
        assert lines == []
        assert err.startswith(f"dlod replay: error: {path}: {message}")
        assert err.count("\n") == 1


def test_a_missing_feature_or_missing_parameters_are_named(recording, tmp_path):
    with pytest.raises(
        RecordingFileError, match=r"no channel /features/ft\.Fz; features recorded: ft\.M_abs"
    ) as info:
        replay(recording, "ft.Fz")
    assert info.value.path == recording
    bare = tmp_path / "bare.mcap"
    record_run(bare, parameters=False)
    with pytest.raises(RecordingFileError, match=r"holds no detector parameters for ft\.M_abs"):
        replay(bare)
    given = DetectorConfig(slope=SlopeChangeParams.hose(), oscillation=OSCILLATION)
    assert replay(bare, config=given).same


def test_the_readme_example_records_and_replays_the_same(tmp_path, capsys):
    path = tmp_path / "hose.mcap"
    done = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "record_example.py"), str(path)],
        capture_output=True, text=True, check=False,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"wrote {path}: 14640 messages, ")
    assert done.stdout.endswith(", 0 dropped\n")
    status, lines, err = replay_cli(capsys, path)
    assert (status, err) == (0, "")
    assert lines[-1]["same"] is True
    assert lines[-1]["replay_change_indexes"] == [301, 601, 899]
