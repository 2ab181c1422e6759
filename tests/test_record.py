"""The recorder: every channel round trip, flushing while recording, crashes, signals, drops."""

from __future__ import annotations

import asyncio
import base64
import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from mcap.exceptions import McapError
from mcap.reader import make_reader

from dlod.detect import (
    OscillationDetector,
    OscillationParams,
    SlopeChangeDetector,
    SlopeChangeParams,
)
from dlod.detect.events import SlopeChangeEvent
from dlod.drivers.ft_sensor.codec import Wrench
from dlod.errors import OutputError, UnknownFeatureError
from dlod.features import FeatureEvent, FeatureSample
from dlod.record import schema
from dlod.record.messages import (
    detector_message,
    detectors_metadata,
    event_message,
    feature_message,
    log_message,
    pose_message,
    state_message,
    truth_message,
    wrench_message,
)
from dlod.record.reader import read_recording
from dlod.record.schema import LogLevel
from dlod.record.writer import Recorder, RecorderConfig
from tests.foxglove import check_foxglove_schema, validator

ROOT = Path(__file__).resolve().parent.parent
POSE = (600.0, 0.0, 320.0, 180.0, 0.0, 180.0)
RAW = Wrench((0.31, -0.12, -2.87), (0.012, 0.021, -0.004))


def jpeg() -> bytes:
    image = np.zeros((48, 64, 3), dtype=np.uint8)
    cv2.circle(image, (32, 24), 12, (0, 200, 255), -1)
    ok, data = cv2.imencode(".jpg", image)
    assert ok
    return data.tobytes()


def every_channel() -> list[tuple[str, float, dict[str, Any]]]:
    """One message of each channel, stamped 0.01 s apart (the frame comes separately)."""
    slope = SlopeChangeDetector(SlopeChangeParams.hose())
    oscillation = OscillationDetector(OscillationParams(t_min=5, a_min=1e-3, n_min=4))
    for x in np.linspace(0.0, 1e-3, 200).tolist():
        slope.update(x)
        oscillation.update(x)
    event = SlopeChangeEvent(
        index=396, change_index=301, signature=(0, 0, 1, 1), slope_before=0.0,
        slope_after=3e-5, dm_ratio=1.5, jump=0.0,
    )  # fmt: skip
    found = FeatureEvent("ft.M_abs", 3.96, 3.01, event)
    return [
        (schema.POSE, 1.00, pose_message(POSE, POSE, (0.0, 0.0, -0.05, 0.0, 0.0, 0.0))),
        (schema.WRENCH, 1.01, wrench_message(RAW, [0.0, 0.0, 0.0, 0.0, 0.008, 0.0], sequence=7)),
        (
            schema.feature_topic("ft.M_abs"),
            1.02,
            feature_message("ft.M_abs", FeatureSample(1.02, 0.008, True)),
        ),
        (
            schema.feature_topic("vision.g"),
            1.03,
            feature_message("vision.g", FeatureSample(1.03, math.nan, False, "no workpiece")),
        ),
        (
            schema.detect_topic("ft.M_abs"),
            1.04,
            detector_message("ft.M_abs", 1.02, [slope, oscillation]),
        ),
        (schema.EVENTS, 3.96, event_message(found)),
        (schema.STATE, 3.97, state_message("E/F", "N", motion="moving", detail="L(0,0,1,1)")),
        (schema.TRUTH, 3.98, truth_message("E/F", ["E/groove.F1"])),
        (schema.LOG, 3.99, log_message(LogLevel.WARNING, "force limit 80 % reached")),
    ]


async def test_every_channel_round_trips(tmp_path, no_leaks):
    path = tmp_path / "all.mcap"
    image = jpeg()
    messages = every_channel()
    recorder = Recorder(path, metadata={"cell": {"name": "test cell"}})
    async with recorder:
        for topic, stamp_s, payload in messages:
            assert recorder.record(topic, stamp_s, payload)
        assert recorder.record_frame(4.0, image, frame_id="wrist")
    stats = recorder.stats()
    sent = len(messages) + 1
    assert (stats.recorded, stats.written, stats.dropped) == (sent, sent, 0)
    assert stats.bytes_written == path.stat().st_size
    offset = recorder.clock_offset_ns

    with path.open("rb") as file:
        reader = make_reader(file)
        read = list(reader.iter_messages())
        summary = reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert summary is not None
    assert summary.statistics is not None
    assert summary.statistics.message_count == sent
    by_topic = {channel.topic: (s, channel, m) for s, channel, m in read}
    expected = {topic: (stamp, payload) for topic, stamp, payload in messages}
    expected[schema.CAMERA] = (4.0, {})
    assert set(by_topic) == set(expected)
    for topic, (found_schema, channel, record) in by_topic.items():
        spec = schema.channel(topic)
        assert found_schema is not None
        assert (found_schema.name, found_schema.encoding) == (spec.schema_name, "jsonschema")
        assert channel.message_encoding == "json"
        assert dict(channel.metadata) == dict(spec.metadata)
        stamp_s, payload = expected[topic]
        data = json.loads(record.data)
        assert record.log_time == round(stamp_s * 1e9) + offset
        validator(found_schema.data).validate(data)
        if found_schema.name.startswith("foxglove."):
            check_foxglove_schema(found_schema.name, json.loads(found_schema.data))
        if spec.stamp is schema.Stamp.STAMP_S:
            assert data == json.loads(json.dumps({"stamp_s": stamp_s, **payload}))
        else:
            sec, nsec = divmod(record.log_time, 10**9)
            assert data["timestamp"] == {"sec": sec, "nsec": nsec}
    frame = json.loads(by_topic[schema.CAMERA][2].data)
    assert base64.b64decode(frame["data"]) == image
    assert (frame["format"], frame["frame_id"]) == ("jpeg", "wrist")
    assert by_topic["/features/ft.M_abs"][1].metadata["unit"] == "N·m"
    assert json.loads(by_topic["/features/vision.g"][2].data)["value"] is None  # NaN is not JSON
    assert metadata["cell"] == {"name": "test cell"}
    assert metadata["dlod.recording"]["clock_offset_ns"] == str(offset)
    assert metadata["dlod.recording.end"]["dropped_frames"] == "0"

    again = read_recording(path)
    assert again.complete
    assert {t: len(again.of(t)) for t in again.topics} == dict.fromkeys(expected, 1)


async def test_close_is_safe_twice_and_nothing_is_accepted_after(tmp_path, no_leaks):
    recorder = Recorder(tmp_path / "twice.mcap")
    assert not recorder.record(schema.STATE, 0.0, state_message("N"))  # not open yet
    async with recorder:
        assert recorder.is_open
        assert recorder.record(schema.STATE, 0.0, state_message("N"))
    first = recorder.stats()
    assert recorder.close() == first
    assert await recorder.aclose() == first
    assert not recorder.record(schema.STATE, 1.0, state_message("E/F"))
    assert not recorder.record_frame(1.0, b"\xff\xd8")
    assert not first.running
    with pytest.raises(RuntimeError, match="opens once"):
        recorder.open()


def test_camera_images_are_encoded_as_jpeg_in_the_child(tmp_path):
    image = np.zeros((120, 160, 3), dtype=np.uint8)
    cv2.rectangle(image, (40, 30), (120, 90), (0, 200, 255), -1)
    with Recorder(tmp_path / "images.mcap") as recorder:
        assert recorder.record_image(0.5, image, frame_id="wrist", quality=95)
        assert recorder.record_image(0.54, np.zeros((2, 2, 7), dtype=np.uint8))  # no JPEG
    [frame] = read_recording(tmp_path / "images.mcap").of(schema.CAMERA)
    data = np.frombuffer(base64.b64decode(frame.data["data"]), dtype=np.uint8)
    decoded = cv2.imdecode(data, cv2.IMREAD_COLOR)
    assert decoded is not None
    assert decoded.shape == image.shape
    assert np.abs(decoded.astype(int) - image).mean() < 2.0
    assert frame.data["format"] == "jpeg"


def test_bad_topics_are_refused_at_once(tmp_path):
    with Recorder(tmp_path / "topics.mcap") as recorder:
        with pytest.raises(ValueError, match="unknown topic '/robot/speed'"):
            recorder.record("/robot/speed", 0.0, {})
        with pytest.raises(UnknownFeatureError):
            recorder.record("/features/ft.Q", 0.0, {})
        with pytest.raises(UnknownFeatureError):
            schema.feature_topic("ft.Q")


async def test_an_unwritable_path_is_an_output_error(tmp_path, no_leaks):
    path = tmp_path / "missing" / "run.mcap"
    with pytest.raises(OutputError, match=r"missing/run\.mcap: No such file"):
        async with Recorder(path):
            pass
    with pytest.raises(OutputError, match="No such file") as info:
        Recorder(path).open()
    assert info.value.path == path


def test_the_file_is_flushed_at_least_once_a_second_while_recording(tmp_path):
    path = tmp_path / "open.mcap"
    with Recorder(path) as recorder:
        start = time.monotonic()
        j = 0
        while (now := time.monotonic()) < start + 2.0:  # 100 Hz for 2 s
            recorder.record(schema.STATE, now, state_message(str(j)))
            j += 1
            time.sleep(max(0.0, start + j * 0.01 - time.monotonic()))
        read_at = time.monotonic()
        with path.open("rb") as file, pytest.raises(McapError):
            list(make_reader(file).iter_messages())  # the seeking reader needs the footer
        partial = read_recording(path)
        assert not partial.complete
        assert recorder.stats().flushes >= 2
    states = [m.data for m in partial.of(schema.STATE)]
    assert [int(s["contact_state"]) for s in states] == list(range(len(states)))
    assert states[-1]["stamp_s"] >= read_at - 1.0  # the whole first second, and more
    assert read_recording(path).complete


def test_a_flood_of_frames_drops_frames_and_never_events(tmp_path):
    config = RecorderConfig(queue_capacity=256, frame_capacity=4)  # critical: up to 2560
    big = bytes(np.random.default_rng(1).integers(0, 256, 200_000, dtype=np.uint8))
    durations = []
    with Recorder(tmp_path / "flood.mcap", config) as recorder:
        for j in range(3000):
            started = time.perf_counter()
            recorder.record_frame(j * 0.001, big)
            recorder.record(schema.WRENCH, j * 0.001, wrench_message(RAW, RAW, sequence=j))
            if j % 10 == 0:
                recorder.record(schema.EVENTS, j * 0.001, {"feature": "ft.M_abs", "kind": "L"})
                recorder.record(schema.STATE, j * 0.001, state_message(str(j)))
            durations.append(time.perf_counter() - started)
        flooded = recorder.stats()
    stats = recorder.stats()
    assert flooded.dropped_frames > 0
    assert flooded.dropped_critical == 0
    assert stats.written == stats.recorded  # what was accepted is in the file
    assert np.median(durations) < 1e-3  # never waits for the child
    recording = read_recording(tmp_path / "flood.mcap", {schema.EVENTS, schema.STATE})
    assert len(recording.of(schema.EVENTS)) == 300
    assert [m.data["contact_state"] for m in recording.of(schema.STATE)] == [
        str(j) for j in range(0, 3000, 10)
    ]
    end = recording.metadata["dlod.recording.end"]
    assert int(end["dropped_frames"]) == stats.dropped_frames


async def test_a_recorder_that_dies_is_reported_and_close_does_not_hang(tmp_path, no_leaks):
    recorder = Recorder(tmp_path / "dies.mcap")
    async with recorder:
        assert recorder.pid is not None
        os.kill(recorder.pid, signal.SIGKILL)
        deadline = time.monotonic() + 3.0
        while recorder.stats().error is None and time.monotonic() < deadline:
            recorder.record(schema.STATE, 0.0, state_message("N"))
            await asyncio.sleep(0.02)
        assert recorder.stats().error is not None
        assert not recorder.record(schema.STATE, 0.0, state_message("N"))
    assert not recorder.stats().running


def test_messages_take_driver_wrenches_arrays_and_sequences():
    as_array = wrench_message(np.arange(6.0), RAW)
    assert as_array["raw"] == dict(zip(schema.WRENCH_FIELDS, range(6), strict=True))
    assert as_array["tared"] == dict(zip(schema.WRENCH_FIELDS, RAW.as_array(), strict=True))
    assert as_array["filtered"] is None
    with pytest.raises(ValueError, match="6 values expected, not 5"):
        wrench_message([0.0] * 5, RAW)
    assert pose_message(None)["actual"] is None


def test_detector_parameters_are_recorded_as_json():
    slope = SlopeChangeDetector(SlopeChangeParams.hose())
    found = json.loads(detectors_metadata({"ft.M_abs": [slope]})["ft.M_abs"])
    assert SlopeChangeParams(**found["slope"]) == slope.params
    assert found["oscillation"] is None


# The control process dies, or is stopped by a signal (a process of its own)


@contextlib.contextmanager
def owner(path: Path) -> Iterator[tuple[subprocess.Popen[str], int]]:
    """tests/recorder_owner.py recording into ``path``; its recorder's pid. Killed at the end."""
    process = subprocess.Popen(
        [sys.executable, "-m", "tests.recorder_owner", str(path)],
        cwd=ROOT, stdout=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip
    assert process.stdout is not None
    child = int(process.stdout.readline().split()[1])
    try:
        yield process, child
    finally:
        for pid in (process.pid, child):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        process.wait()
        process.stdout.close()


def recorded_for(process: subprocess.Popen[str], seconds: float) -> float:
    """Wait until the owner has recorded for ``seconds``; the stamp of its latest message."""
    assert process.stdout is not None
    for line in process.stdout:
        count, stamp_s = line.split()
        if int(count) >= seconds * 100:
            return float(stamp_s)
    raise AssertionError("the owner stopped")


def counters(path: Path) -> list[dict[str, Any]]:
    messages = [m.data for m in read_recording(path, {schema.WRENCH}).of(schema.WRENCH)]
    assert [m["sequence"] for m in messages] == list(range(len(messages)))  # none missing
    return messages


def wait_complete(path: Path, timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not read_recording(path).complete:
        assert time.monotonic() < deadline, "the recording was not completed"
        time.sleep(0.05)


def test_a_killed_control_process_leaves_a_complete_recording(tmp_path):
    path = tmp_path / "killed.mcap"
    with owner(path) as (process, _):
        recorded = recorded_for(process, 1.5)
        process.kill()
        wait_complete(path)
    messages = counters(path)
    # everything the sender had sent: it runs a few ms behind the loop (more on a busy machine)
    assert messages[-1]["stamp_s"] >= recorded - 0.25
    with path.open("rb") as file:
        assert sum(1 for _ in make_reader(file).iter_messages()) == len(messages)


def test_killing_both_processes_keeps_all_but_the_last_second(tmp_path):
    path = tmp_path / "power-cut.mcap"
    with owner(path) as (process, child):
        recorded_for(process, 1.6)
        killed_at = time.monotonic()
        os.kill(child, signal.SIGKILL)
        process.kill()
    recording = read_recording(path)
    assert not recording.complete
    messages = counters(path)
    assert messages[-1]["stamp_s"] >= killed_at - 1.0


def test_ctrl_c_and_sigterm_close_the_recording(tmp_path):
    path = tmp_path / "stopped.mcap"
    with owner(path) as (process, child):
        recorded = recorded_for(process, 1.0)
        os.kill(child, signal.SIGTERM)  # systemd signals every process of the service
        os.killpg(process.pid, signal.SIGINT)  # a terminal's Ctrl-C
        assert process.wait(timeout=10) == 130
    assert read_recording(path).complete
    assert counters(path)[-1]["stamp_s"] >= recorded
