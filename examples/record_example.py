"""Record the bundled example signal the way the control loop records a run, for ``dlod replay``.

Until the control loop exists this plays its part, in simulated time: the example |M|
(``signals/hose_groove_moment.csv``, every 10 ms) is the moment of a wrench pushed at 1 kHz into
a ``FeatureStream``, with the detectors of ``detect/hose.toml`` attached to ``ft.M_abs``. Every
tick records the pose, the wrench (raw and tared), each F/T feature, the detectors' internals,
the events and the contact state they lead to; the generator's own states are the ground
truth, and a drawn camera frame goes in at 25 Hz. Run from the repository's root::

    python examples/record_example.py hose.mcap
    dlod replay hose.mcap --plot replay.png
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

from dlod.detect import OscillationDetector, SlopeChangeDetector
from dlod.detect.config import load_detector_config
from dlod.detect.signal_file import load_signal
from dlod.features import FeatureEvent, FeatureStream
from dlod.features.names import FT_FEATURES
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
from dlod.record.schema import LogLevel
from dlod.record.writer import Recorder, RecorderConfig

HERE = Path(__file__).parent
PERIOD_S = 0.01  # the control tick, and the example's sample period
FT_PER_TICK = 10  # F/T samples per tick: 1 kHz
BIAS = np.array([0.31, -0.12, -2.87, 0.012, 0.021, -0.004])  # gauge offsets the tare removes
TRUTH = ((0.0, "N", ()), (3.0, "E/F", ("E/groove.F1",)), (6.0, "E/E", ("E/groove.E1",)))
TRUTH_SLIP = (9.0, "N", ())  # the hose slips off the edge
NEXT_STATE = {("N", "L"): "E/F", ("E/F", "L"): "E/E", ("E/E", "P"): "N"}


def main(out: Path) -> None:
    moment = load_signal(HERE / "signals" / "hose_groove_moment.csv", "moment_nm")
    params = load_detector_config(HERE / "detect" / "hose.toml")
    assert params.slope is not None  # noqa: S101
    assert params.oscillation is not None  # noqa: S101
    stream = FeatureStream()
    stream.attach("ft.M_abs", SlopeChangeDetector(params.slope))
    stream.attach("ft.M_abs", OscillationDetector(params.oscillation))
    detectors = detectors_metadata({"ft.M_abs": stream.detectors("ft.M_abs")})
    now = [0.0]
    config = RecorderConfig(frame_capacity=500)  # this loop runs far faster than 25 Hz frames
    with Recorder(
        out, config, clock=lambda: now[0], metadata={schema.DETECTORS_METADATA: detectors}
    ) as recorder:
        cell = _Cell(recorder, stream)
        for j, m in enumerate(moment.tolist()):
            now[0] = round(j * PERIOD_S, 6)
            cell.tick(j, moment[j - 1] if j else m, m)
        recorder.record(schema.STATE, now[0], state_message(cell.state, motion="stopped"))
    stats = recorder.stats()
    print(f"wrote {out}: {stats.written} messages, {stats.bytes_written} bytes", end="")
    print(f", {stats.dropped} dropped")


class _Cell:
    """The control loop's recording, tick by tick."""

    def __init__(self, recorder: Recorder, stream: FeatureStream) -> None:
        self.recorder = recorder
        self.stream = stream
        self.state = "N"
        self.truth: tuple[str, tuple[str, ...]] | None = None
        recorder.record(schema.STATE, 0.0, state_message("N", motion="moving", detail="start"))

    def tick(self, j: int, before: float, moment_nm: float) -> None:
        t = round(j * PERIOD_S, 6)
        for q in range(FT_PER_TICK):  # 1 kHz, the moment interpolated since the last tick
            tared = _wrench(before + (q + 1) / FT_PER_TICK * (moment_nm - before))
            stamp = round(t - (FT_PER_TICK - 1 - q) * PERIOD_S / FT_PER_TICK, 6)
            self.stream.push_wrench(stamp, tared)
        found = self.stream.tick(t)
        record = self.recorder.record
        record(schema.WRENCH, t, wrench_message(tared + BIAS, tared, sequence=j))
        record(schema.POSE, t, pose_message(_pose(t), _pose(t + PERIOD_S)))
        for name in FT_FEATURES:
            if (sample := self.stream.latest(name)) is not None:
                record(schema.feature_topic(name), sample.t_s, feature_message(name, sample))
        latest = self.stream.latest("ft.M_abs")
        internals = detector_message(
            "ft.M_abs", latest.t_s if latest else None, self.stream.detectors("ft.M_abs")
        )
        record(schema.detect_topic("ft.M_abs"), t, internals)
        for event in found:
            self.event(t, event)
        if (truth := _truth(t)) != self.truth:
            self.truth = truth
            record(schema.TRUTH, t, truth_message(*truth))
        if j % 4 == 0:  # 25 Hz
            self.recorder.record_frame(t, _frame(t, moment_nm))

    def event(self, t: float, found: FeatureEvent) -> None:
        record = self.recorder.record
        record(schema.EVENTS, found.t_s, event_message(found))
        new = NEXT_STATE.get((self.state, found.event.kind), self.state)
        detail = f"{found.event.kind}{tuple(found.event.signature)} on {found.feature}"
        record(schema.STATE, t, state_message(new, self.state, motion="moving", detail=detail))
        record(schema.LOG, t, log_message(LogLevel.INFO, f"{self.state} -> {new}: {detail}"))
        self.state = new


def _wrench(moment_nm: float) -> np.ndarray:
    """The hose's load on the sensor: its weight, and |M| about y."""
    return np.array([0.0, 0.0, -0.45, 0.0, moment_nm, 0.0])


def _pose(t: float) -> tuple[float, ...]:
    """The gripper lowered at 5 mm/s towards the groove, then moved along it."""
    return (600.0 + 4.0 * max(0.0, t - 6.0), 0.0, 320.0 - 5.0 * min(t, 6.0), 180.0, 0.0, 180.0)


def _truth(t: float) -> tuple[str, tuple[str, ...]]:
    if t >= TRUTH_SLIP[0]:
        return TRUTH_SLIP[1], TRUTH_SLIP[2]
    _, state, contacts = [row for row in TRUTH if row[0] <= t][-1]
    return state, contacts


def _frame(t: float, moment_nm: float) -> bytes:
    """A 160 x 120 drawing: the hose sagging with the moment, and the time."""
    image = np.full((120, 160, 3), 40, dtype=np.uint8)
    sag = int(min(100.0, 2000.0 * moment_nm))
    cv2.line(image, (10, 30), (80, 30 + sag // 2), (0, 200, 255), 3)
    cv2.line(image, (80, 30 + sag // 2), (150, 30 + sag), (0, 200, 255), 3)
    cv2.putText(image, f"{t:5.2f} s", (8, 112), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (230, 230, 230), 1)
    ok, jpeg = cv2.imencode(".jpg", image)
    assert ok  # noqa: S101
    return jpeg.tobytes()


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "hose.mcap"))
