"""``dlod replay``: the detectors re-run offline over a recorded feature, and compared with the
events the control loop detected online.

The feature's samples come from ``/features/<name>``. Online, a detector restarts (warm-up and
all) after an invalid sample and whenever the control loop resets it; replay restarts at the
same samples. Invalid samples are in the feature channel; the resets are found from
``/detect/<name>``, whose messages give the stamp of the newest sample the detectors had seen
and how many samples they had seen since their reset (the slope detector's count, else the
oscillation detector's). Without that channel replay restarts at invalid samples only.

Each event's ``index`` and ``change_index`` count from the detectors' restart, as online;
``sample`` and ``change_sample`` count the feature's samples in the recording. An online event
and a replayed one are the same when kind, change_index, change_t_s and signature agree.
Parameters are those the recording holds (``dlod.detectors`` metadata) unless given.
"""

from __future__ import annotations

import bisect
import dataclasses
import json
import math
from collections import Counter
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np
import pydantic

from dlod.detect.config import DetectorConfig
from dlod.detect.events import TransitionEvent
from dlod.detect.offline import DetectionRun, run_detectors
from dlod.detect.params import OscillationParams, SlopeChangeParams
from dlod.errors import RecordingFileError
from dlod.record import schema
from dlod.record.reader import RecordedMessage, Recording, read_recording


@dataclass(frozen=True)
class ReplayedEvent:
    """An event found offline, with its place in the recording."""

    feature: str
    t_s: float  # stamp of the sample whose update reported it
    change_t_s: float  # stamp of the sample at the change
    sample: int  # index of that sample among the feature's samples in the recording
    change_sample: int
    event: TransitionEvent  # index and change_index count from the detectors' restart
    online: bool  # an event recorded online matches it

    def to_dict(self) -> dict[str, object]:
        """One JSON line of ``dlod replay``."""
        return {
            "source": "replay",
            "feature": self.feature,
            "t_s": self.t_s,
            "change_t_s": self.change_t_s,
            "sample": self.sample,
            "change_sample": self.change_sample,
            **self.event.to_dict(),
            "online": self.online,
        }


@dataclass(frozen=True)
class Replay:
    """The offline run over one feature of a recording, and the online events beside it."""

    path: Path
    feature: str
    complete: bool  # the recording has its summary (False: cut short, read to its last chunk)
    stamps: tuple[float, ...]  # of the feature's samples
    restarts: tuple[int, ...]  # samples where the detectors started afresh
    run: DetectionRun  # over every sample (NaN where invalid), events at their samples
    events: tuple[ReplayedEvent, ...]
    online: tuple[dict[str, Any], ...]  # the /events messages of this feature
    online_matched: tuple[bool, ...]  # per online event: a replayed one matches it
    config: DetectorConfig
    config_source: str  # "recording" or "given"
    has_detect_channel: bool

    @property
    def same(self) -> bool:
        """Replay found exactly the events found online."""
        return all(e.online for e in self.events) and all(self.online_matched)

    def comparison(self) -> dict[str, object]:
        """The last JSON line of ``dlod replay``: both lists of change indexes and the verdict."""
        return {
            "source": "comparison",
            "feature": self.feature,
            "samples": len(self.stamps),
            "restarts": len(self.restarts),
            "replay_events": len(self.events),
            "online_events": len(self.online),
            "matched": sum(e.online for e in self.events),
            "same": self.same,
            "replay_change_indexes": [e.event.change_index for e in self.events],
            "online_change_indexes": [e.get("change_index") for e in self.online],
        }

    def online_samples(self) -> list[int]:
        """The change sample of each online event: the last sample stamped at or before its
        change_t_s (online events without one are left out)."""
        found = []
        for event in self.online:
            t_s = event.get("change_t_s")
            if isinstance(t_s, int | float):
                j = bisect.bisect_right(self.stamps, float(t_s)) - 1
                if j >= 0:
                    found.append(j)
        return found

    def online_dicts(self) -> list[dict[str, object]]:
        """The online events as JSON lines of ``dlod replay``."""
        return [
            {"source": "online", **event, "replay": matched}
            for event, matched in zip(self.online, self.online_matched, strict=True)
        ]


def replay(
    path: Path | str, feature: str = "ft.M_abs", config: DetectorConfig | None = None
) -> Replay:
    """Re-run the detectors over ``feature`` of the recording at ``path``.

    ``config`` None takes the parameters the recording holds.

    :raises RecordingFileError: the file cannot be read, has no such feature channel, or holds
        no (valid) parameters when none are given.
    :raises InvalidSampleError: a valid sample is not finite (a damaged recording).
    """
    path = Path(path)
    topics = {schema.FEATURES + feature, schema.DETECT + feature, schema.EVENTS}
    recording = read_recording(path, topics)
    samples = recording.of(schema.FEATURES + feature)
    if not samples:
        raise RecordingFileError(path, _no_feature(recording, feature))
    source = "given"
    if config is None:
        config, source = _recorded_config(recording, feature), "recording"
    stamps = [float(m.data.get("stamp_s", math.nan)) for m in samples]
    values = np.array([_value(m) for m in samples], dtype=np.float64)
    valid = np.isfinite(values) & np.array([m.data.get("valid") is True for m in samples])
    detect = recording.of(schema.DETECT + feature)
    restarts = sorted(_restarts(samples, stamps, detect) | _after_invalid(valid))
    run, found = _run(values, valid, restarts, config)
    online = [m.data for m in recording.of(schema.EVENTS) if m.data.get("feature") == feature]
    events, matched = _match(feature, stamps, found, online)
    return Replay(
        path=path,
        feature=feature,
        complete=recording.complete,
        stamps=tuple(stamps),
        restarts=tuple(restarts),
        run=run,
        events=events,
        online=tuple(online),
        online_matched=matched,
        config=config,
        config_source=source,
        has_detect_channel=bool(detect),
    )


def _no_feature(recording: Recording, feature: str) -> str:
    recorded = sorted(
        t[len(schema.FEATURES) :] for t in recording.topics if t.startswith(schema.FEATURES)
    )
    if not recording.topics:
        return "no channels: cut short before its first flush, or not a recording of dlod"
    known = ", ".join(recorded) if recorded else "none"
    return f"no channel {schema.FEATURES}{feature}; features recorded: {known}"


def _recorded_config(recording: Recording, feature: str) -> DetectorConfig:
    text = recording.metadata.get(schema.DETECTORS_METADATA, {}).get(feature)
    if text is None:
        raise RecordingFileError(
            recording.path,
            f"holds no detector parameters for {feature} ({schema.DETECTORS_METADATA} metadata): "
            "give --preset, --params FILE.toml or the flags",
        )
    try:
        document = json.loads(text)
        slope = document.get("slope")
        oscillation = document.get("oscillation")
        return DetectorConfig(
            slope=SlopeChangeParams(**slope) if slope else None,
            oscillation=OscillationParams(**oscillation) if oscillation else None,
        )
    except (json.JSONDecodeError, AttributeError, TypeError, pydantic.ValidationError) as error:
        raise RecordingFileError(
            recording.path, f"invalid detector parameters for {feature}: {error}"
        ) from None


def _value(message: RecordedMessage) -> float:
    value = message.data.get("value")
    return float(value) if isinstance(value, int | float) else math.nan


def _restarts(
    samples: list[RecordedMessage], stamps: list[float], detect: list[RecordedMessage]
) -> set[int]:
    """Samples where the detectors restarted, from their sample counts at each tick."""
    positions = [m.position for m in samples]
    found = set()
    for message in detect:
        seen = _samples_seen(message.data)
        t_s = message.data.get("feature_t_s")
        if seen is None or not isinstance(t_s, int | float):
            continue
        newest = _last_at(stamps, positions, float(t_s), message.position)
        if newest is not None:
            found.add(newest + 1 - seen)
    return {start for start in found if 0 <= start < len(samples)}


def _samples_seen(data: dict[str, Any]) -> int | None:
    for key in ("slope", "oscillation"):
        inside = data.get(key)
        if isinstance(inside, dict) and isinstance(inside.get("samples"), int):
            return int(inside["samples"])
    return None


def _last_at(stamps: list[float], positions: list[int], t_s: float, before: int) -> int | None:
    """The last sample stamped ``t_s`` that comes before file position ``before``."""
    end = bisect.bisect_left(positions, before)
    for j in range(end - 1, -1, -1):
        if stamps[j] == t_s:
            return j
        if stamps[j] < t_s:
            return None
    return None


def _after_invalid(valid: np.ndarray) -> set[int]:
    """The first sample, and every valid sample after an invalid one."""
    flags = valid.tolist()
    return {j for j, ok in enumerate(flags) if ok and (j == 0 or not flags[j - 1])}


def _run(
    values: np.ndarray, valid: np.ndarray, restarts: list[int], config: DetectorConfig
) -> tuple[DetectionRun, list[tuple[int, TransitionEvent]]]:
    """Run the detectors over each stretch of valid samples between restarts."""
    n = len(values)
    signal = np.where(valid, values, np.nan)
    slopes = np.full(n, np.nan)
    ratios = np.full(n, np.nan)
    found: list[tuple[int, TransitionEvent]] = []
    shifted: list[TransitionEvent] = []
    bounds = [*restarts, n]
    for start, stop in pairwise(bounds):
        end = start
        while end < stop and valid[end]:
            end += 1
        if end == start:
            continue
        part = run_detectors(values[start:end], config.slope, config.oscillation, config.smoothing)
        signal[start:end] = part.signal
        slopes[start:end] = part.slope
        ratios[start:end] = part.dm_ratio
        for event in part.events:
            found.append((start, event))
            shifted.append(
                dataclasses.replace(
                    event, index=start + event.index, change_index=start + event.change_index
                )
            )
    run = DetectionRun(signal, tuple(shifted), slopes, ratios, config.slope, config.oscillation)
    return run, found


def _key(
    kind: object, change_index: object, change_t_s: object, signature: object
) -> tuple[object, ...]:
    """What an online and a replayed event must share to be the same event."""
    if isinstance(signature, list):
        signature = tuple(signature)
    return (kind, change_index, change_t_s, signature)


def _online_key(event: dict[str, Any]) -> tuple[object, ...]:
    return _key(*(event.get(name) for name in ("kind", "change_index", "change_t_s", "signature")))


def _match(
    feature: str,
    stamps: list[float],
    found: list[tuple[int, TransitionEvent]],
    online: list[dict[str, Any]],
) -> tuple[tuple[ReplayedEvent, ...], tuple[bool, ...]]:
    """Replayed events with their stamps; each side's events that the other side has."""
    unmatched = Counter(_online_key(e) for e in online)
    replayed = []
    for start, event in found:
        sample, change = start + event.index, start + event.change_index
        key = _key(event.kind, event.change_index, stamps[change], event.signature)
        matched = unmatched[key] > 0
        unmatched[key] -= matched
        replayed.append(
            ReplayedEvent(feature, stamps[sample], stamps[change], sample, change, event, matched)
        )
    left = Counter(
        _key(e.event.kind, e.event.change_index, e.change_t_s, e.event.signature) for e in replayed
    )
    flags = []
    for key in map(_online_key, online):
        flags.append(left[key] > 0)
        left[key] -= left[key] > 0
    return tuple(replayed), tuple(flags)
