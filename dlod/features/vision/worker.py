"""The vision pipeline in a child process fed by the camera driver: feature samples, newest only.

::

    async with VisionWorker(camera_config, VisionConfig(gripper_region_px=...)) as vision:
        await vision.take_reference()  # the cell is empty now (difference mode)
        sample = await vision.next_sample()  # VisionSample(index, capture_s, done_s, features)
        sample = vision.fresh()  # for the control loop: newest, or LinkLostError if stale

The child process owns the camera (:class:`~dlod.drivers.camera.Camera`: capture and JPEG
decoding in its thread, newest frame only) and the :class:`~.pipeline.VisionPipeline`; the
control process never sees an image. Each frame's sample (the frame's index and capture time,
``time.monotonic()``, which is one clock for every process of the machine, and its features)
overwrites one shared slot, and a byte on a non-blocking pipe wakes the control process's event
loop: the child never waits for the control process, and a control process that reads late
gets the newest sample, never a backlog (the samples it missed are counted as dropped).

The child is started with ``spawn`` (a fresh interpreter: no fork of a threaded process). A
duplex pipe carries the few messages: ``ready``, ``reference`` (taken), ``ended`` (a recording
ran out), ``error`` (what failed, before the child exits) one way, ``reference`` and ``stop`` the
other. The child ends when told, when the control process's end of the pipe closes (the control
process died), or on an error; the control process learns of any end from the process sentinel.
"""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import enum
import logging
import multiprocessing
import os
import pickle
import signal
import struct
import time
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.context import SpawnContext, SpawnProcess
from pathlib import Path
from typing import Any, Literal, cast

import cv2
import numpy as np

from dlod.drivers.base import Device, DeviceEvent
from dlod.drivers.camera import Camera, CameraConfig
from dlod.drivers.camera.codec import encode_jpeg
from dlod.drivers.stats import DeviceStats, LatencyStats, RateMeter
from dlod.errors import ConfigError, DeviceError, DeviceTimeoutError, LinkLostError
from dlod.features.vision.config import VisionConfig
from dlod.features.vision.features import VisionFeatures
from dlod.features.vision.pipeline import VisionPipeline
from dlod.features.vision.segmentation import Image

_logger = logging.getLogger(__name__)

SPAWN_TIMEOUT_S = 20.0  # a fresh interpreter importing numpy, OpenCV and pydantic, on a busy box
STOP_GRACE_S = 3.0  # beyond the camera's read timeout, for the child to close it and exit
KILL_GRACE_S = 1.0  # after terminate(), before kill()
EXIT_STATUS_WAIT_S = 0.5  # the sentinel fires as the child's fds close, a moment before its end
LOCK_TIMEOUT_S = 0.05  # the child holds the slot's lock for one copy of at most a megabyte
SLOT_OVERHEAD = 64 * 1024  # pickled sample beyond its arrays (strings, field names)
MAX_FRAME_JPEG_BYTES = 1 << 20
"""A frame's JPEG fits the slot up to this size (640 x 480 at quality 85 is 30-80 kB); a larger
one is sent without it, and counted in ``frames_unsent``."""
_HEADER = struct.Struct("<QI")  # slot: sequence number (1, 2, ...; 0 = empty), payload length

Mode = Literal["difference", "single_frame"]


@dataclass(frozen=True, eq=False)
class VisionSample:
    """The features of one camera frame."""

    index: int  # the frame's index from the camera driver (gaps: frames the worker skipped)
    capture_s: float  # time.monotonic() when the frame was grabbed
    done_s: float  # time.monotonic() when its features were ready
    features: VisionFeatures
    jpeg: bytes | None = None  # the frame itself, when the worker sends frames (for recording)

    def age_s(self, now_s: float | None = None) -> float:
        """How old the frame is."""
        return (time.monotonic() if now_s is None else now_s) - self.capture_s


class VisionEventKind(enum.Enum):
    """What happened to the worker."""

    FAILED = "failed"  # the child reported an error (the camera failed, a bug)
    EXITED = "exited"  # the child ended: no more samples


@dataclass(frozen=True)
class VisionEvent(DeviceEvent):
    """One event of the worker; ``error`` is set for every problem."""


@dataclass(frozen=True, kw_only=True)
class VisionWorkerStats(DeviceStats):
    """Live statistics of a worker; times in seconds, ``age_s`` infinite before any sample.

    ``received``: samples read by the control process; ``interval``: between their frames;
    ``latency``: a frame's capture to its features in the control process (decode, pipeline,
    hand-over); ``link_losses``: the child's ends other than by close().
    """

    dropped: int  # written by the child but overwritten before the control process read them
    valid: int  # received samples whose features were valid
    frames_unsent: int  # samples without their frame's JPEG although frames were asked for
    alive: bool
    exit_code: int | None
    last_error: str | None


@dataclass(frozen=True)
class _Spec:
    """What the child needs (pickled across the spawn)."""

    name: str
    camera: CameraConfig
    vision: VisionConfig
    mode: Mode
    reference_image: str | None
    jpeg_quality: int | None


class _Slot:
    """One sample's bytes in shared memory, with a sequence number, under a lock."""

    def __init__(self, context: SpawnContext, capacity: int) -> None:
        self.capacity = capacity
        self.buffer = context.RawArray(ctypes.c_ubyte, _HEADER.size + capacity)
        self.lock = context.Lock()

    def write(self, sequence: int, payload: bytes) -> None:
        """Replace the slot's content (child side).

        :raises ValueError: the payload does not fit.
        """
        if len(payload) > self.capacity:
            raise ValueError(f"a sample of {len(payload)} bytes exceeds the {self.capacity}")
        view = memoryview(self.buffer).cast("B")
        with self.lock:
            view[_HEADER.size : _HEADER.size + len(payload)] = payload
            _HEADER.pack_into(view, 0, sequence, len(payload))

    def read(self) -> tuple[int, bytes] | None:
        """The sequence number and payload (control side); None if the lock is not free soon."""
        view = memoryview(self.buffer).cast("B")
        if not self.lock.acquire(timeout=LOCK_TIMEOUT_S):
            return None
        try:
            sequence, length = _HEADER.unpack_from(view, 0)
            return sequence, bytes(view[_HEADER.size : _HEADER.size + length])
        finally:
            self.lock.release()


class VisionWorker(Device[VisionSample]):
    """Camera and vision pipeline in a child process; their samples in this one.

    :param camera: the ``[camera]`` section: the child opens it.
    :param config: the vision settings (defaults if None).
    :param mode: ``difference`` (stationary camera: a reference image of the empty cell, from
        ``reference_image`` or :meth:`take_reference`; samples are ``NO_REFERENCE`` until
        there is one) or ``single_frame`` (the hand camera).
    :param reference_image: an image file of the cell without the workpiece.
    :param frame_jpeg_quality: also send each frame, as JPEG of this quality (1-100) encoded in
        the child, with its sample (``VisionSample.jpeg``, for the recording); None: features
        only.
    :param name: the device name in errors, logs and the process name.
    """

    def __init__(
        self,
        camera: CameraConfig,
        config: VisionConfig | None = None,
        *,
        mode: Mode = "difference",
        reference_image: str | Path | None = None,
        frame_jpeg_quality: int | None = None,
        name: str = "vision",
    ) -> None:
        if reference_image is not None and not Path(reference_image).is_file():
            raise ConfigError(None, f"no such image: {reference_image}", key="reference_image")
        if frame_jpeg_quality is not None and not 1 <= frame_jpeg_quality <= 100:
            raise ConfigError(None, f"{frame_jpeg_quality} is not 1-100", key="frame_jpeg_quality")
        super().__init__(name, _logger)
        self.config = config or VisionConfig()
        self._spec = _Spec(
            name,
            camera,
            self.config,
            mode,
            None if reference_image is None else str(reference_image),
            frame_jpeg_quality,
        )
        self._context = multiprocessing.get_context("spawn")
        self._process: SpawnProcess | None = None
        self._control: Connection | None = None
        self._notify: Connection | None = None
        self._slot: _Slot | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._wake = asyncio.Event()
        self._replies: asyncio.Queue[tuple[str, Any]] = asyncio.Queue()
        self._latest: VisionSample | None = None
        self._sequence = 0  # of the newest sample read
        self._taken = 0  # sequence of the newest sample next_sample returned
        self._counts = {"dropped": 0, "valid": 0, "frames_unsent": 0}
        self._rate = RateMeter()
        self._interval = LatencyStats(capacity=1000)
        self._latency = LatencyStats(capacity=1000)
        self._link_losses = 0
        self._last_error: str | None = None
        self._ended: str | None = None  # why no more samples will come
        self._exit_code: int | None = None

    async def open(self) -> None:
        """Start the child and wait until its camera delivers frames.

        :raises ~dlod.errors.DeviceTimeoutError: the camera gave no frame in time (or the
            child did not start within SPAWN_TIMEOUT_S).
        :raises ~dlod.errors.DeviceError: the child failed to start or to open the camera.
        """
        await super().open()

    async def _open(self) -> None:
        self._loop = loop = asyncio.get_running_loop()
        control, child_control = self._context.Pipe(duplex=True)
        notify, child_notify = self._context.Pipe(duplex=False)
        self._control, self._notify = control, notify
        size = SLOT_OVERHEAD + 64 * self.config.max_base_points
        if self._spec.jpeg_quality is not None:
            size += MAX_FRAME_JPEG_BYTES
        self._slot = _Slot(self._context, size)
        self._process = self._context.Process(
            target=_child_main,
            args=(self._spec, self._slot, child_control, child_notify),
            name=f"{self.name}: worker",
            daemon=True,
        )
        try:
            self._process.start()
        finally:
            child_control.close()
            child_notify.close()
        loop.add_reader(control.fileno(), self._on_message)
        loop.add_reader(notify.fileno(), self._on_sample)
        loop.add_reader(self._process.sentinel, self._on_exit)
        await self._await_reply("ready", SPAWN_TIMEOUT_S + self._spec.camera.open_timeout_s)

    async def _close(self) -> None:
        """Stop the child (its camera closed) and wait for it."""
        self._ended = self._ended or "the worker is closed"
        self._wake.set()
        process = self._process
        if process is None:
            return
        self._forget_readers()
        if process.is_alive() and self._control is not None:
            with contextlib.suppress(OSError, ValueError):
                self._control.send(("stop",))
            grace = self._spec.camera.read_timeout_s + STOP_GRACE_S
            if not await self._exited(process, grace):
                _logger.warning(
                    "%s: the worker did not stop in %.1f s: terminated", self.name, grace
                )
                process.terminate()
                if not await self._exited(process, KILL_GRACE_S):
                    process.kill()
                    await self._exited(process, KILL_GRACE_S)
        process.join(timeout=KILL_GRACE_S)
        self._exit_code = process.exitcode
        for connection in (self._control, self._notify):
            if connection is not None:
                connection.close()
        with contextlib.suppress(ValueError):  # still running after kill: leave it to the OS
            process.close()

    async def take_reference(self, timeout_s: float = 5.0) -> int:
        """Use the next frame as the reference image (the cell must be empty); its index.

        Returns once that frame's sample has arrived, so :meth:`next_sample` gives no sample
        of an earlier frame (one the child finished before the request) after it.

        :raises ~dlod.errors.DeviceTimeoutError: the child did not confirm within ``timeout_s``.
        :raises ~dlod.errors.LinkLostError: the worker has ended.
        """
        self._raise_if_over()
        started_s = time.monotonic()
        if self._control is not None:
            self._control.send(("reference",))
        index: int = await self._await_reply("reference", timeout_s)
        left_s = max(0.0, timeout_s - (time.monotonic() - started_s))
        await self._wait_for(
            lambda: self._latest is not None and self._latest.index >= index,
            left_s,
            "the reference frame's sample",
        )
        return index

    @property
    def max_age_s(self) -> float:
        """The camera's ``max_frame_age_s`` plus one frame's processing (0.1 s)."""
        return self._spec.camera.max_frame_age_s + 0.1

    def fresh(self, max_age_s: float | None = None) -> VisionSample:
        """The newest sample if its frame is at most ``max_age_s`` old.

        :raises ~dlod.errors.LinkLostError: no sample yet, the newest is too old, or the
            worker has ended.
        """
        if self._ended is not None and not self._closed:
            raise LinkLostError(self.name, self._ended)
        return super().fresh(max_age_s)

    async def next_sample(self, timeout_s: float | None = None) -> VisionSample:
        """The newest sample not returned before; waits for one.

        :raises ~dlod.errors.DeviceTimeoutError: none within ``timeout_s``.
        :raises ~dlod.errors.LinkLostError: the worker has ended (closed, died, the camera
            failed or the recording ran out); the message says which.
        """
        await self._wait_for(
            lambda: self._latest is not None and self._sequence != self._taken,
            timeout_s,
            "a new sample",
        )
        self._taken = self._sequence
        return cast(VisionSample, self._latest)  # not None: the condition said so

    def __aiter__(self) -> AsyncIterator[VisionSample]:
        return self._samples()

    @property
    def pid(self) -> int | None:
        """The child's process id."""
        return None if self._process is None else self._process.pid

    def stats(self) -> VisionWorkerStats:
        """Counts, rates, latency, the newest sample's age and the child's state."""
        process = self._process
        alive = process is not None and not self._closed and process.is_alive()
        if process is not None and not alive and not self._closed:
            self._exit_code = process.exitcode
        sample = self._latest
        age = float("inf") if sample is None else sample.age_s()
        return VisionWorkerStats(
            device=self.name,
            link_up=alive and age <= self.max_age_s,
            received=self._rate.count,
            rate_hz=self._rate.rate_hz(),
            age_s=age,
            interval=self._interval.summary(),
            latency=self._latency.summary(),
            link_losses=self._link_losses,
            dropped_events=self._dropped_events,
            alive=alive,
            exit_code=self._exit_code,
            last_error=self._last_error,
            **self._counts,
        )

    def _newest(self) -> tuple[VisionSample, float] | None:
        sample = self._latest
        return None if sample is None else (sample, sample.capture_s)

    def _why_silent(self) -> str:
        return f"; {self._last_error or 'no error reported'}"

    async def _samples(self) -> AsyncIterator[VisionSample]:
        """Each newest sample until close() or the end of a recording."""
        while True:
            try:
                yield await self.next_sample()
            except LinkLostError:
                if self._closed or self._ended == "ended":
                    return
                raise

    def _raise_if_over(self) -> None:
        if self._closed:
            raise LinkLostError(self.name, "the worker is closed")
        if self._process is None:
            raise self._not_open()
        if self._ended is not None:
            raise LinkLostError(self.name, self._ended)

    async def _wait_for(
        self, condition: Callable[[], bool], timeout_s: float | None, what: str
    ) -> None:
        """Until ``condition()`` holds after a sample or message; the worker's end raises."""
        try:
            async with asyncio.timeout(timeout_s):
                while not condition():
                    self._raise_if_over()
                    self._wake.clear()
                    await self._wake.wait()
        except TimeoutError:
            raise DeviceTimeoutError(self.name, what, timeout_s or 0.0) from None

    async def _await_reply(self, kind: str, timeout_s: float) -> Any:  # noqa: ANN401 - per kind
        """The payload of the child's next ``kind`` message; an error or the child's end raise."""
        try:
            async with asyncio.timeout(timeout_s):
                while True:
                    reply, payload = await self._replies.get()
                    if reply == kind:
                        return payload
                    if reply == "error":
                        raise self._child_error(payload)
                    if reply == "exit":
                        raise LinkLostError(self.name, payload)
        except TimeoutError:
            raise DeviceTimeoutError(self.name, kind, timeout_s) from None

    def _child_error(self, payload: tuple[str, str]) -> DeviceError:
        kind, message = payload
        if kind == "DeviceTimeoutError":
            return DeviceTimeoutError(
                self.name, "the camera's first frame", self._spec.camera.open_timeout_s, message
            )
        return DeviceError(self.name, f"the worker failed: {kind}: {message}")

    def _on_message(self) -> None:
        """A message from the child (ready, reference, ended, error)."""
        if self._control is None:
            return
        try:
            kind, payload = self._control.recv()
        except (EOFError, OSError):
            self._forget_reader(self._control)
            return
        if kind == "error":
            self._last_error = f"{payload[0]}: {payload[1]}"
            error = self._child_error(payload)
            self._emit(
                VisionEvent(self.name, VisionEventKind.FAILED, str(error), time.monotonic(), error)
            )
        elif kind == "ended":
            self._ended = "ended"
            self._last_error = payload
        self._replies.put_nowait((kind, payload))
        self._wake.set()

    def _on_sample(self) -> None:
        """The child wrote a sample: read the slot's newest."""
        if self._notify is None or self._slot is None:
            return
        try:
            woken = os.read(self._notify.fileno(), 4096)
        except BlockingIOError:
            return
        if not woken:  # the child's end closed: it exited
            self._forget_reader(self._notify)
            return
        read = self._slot.read()
        if read is None or read[0] <= self._sequence:
            return
        sequence, payload = read
        sample: VisionSample = pickle.loads(payload)  # noqa: S301 - our own child's bytes
        now_s = time.monotonic()
        if self._latest is not None:
            self._interval.add(sample.capture_s - self._latest.capture_s)
        self._latency.add(now_s - sample.capture_s)
        self._rate.tick(now_s)
        self._counts["dropped"] += sequence - self._sequence - 1
        self._counts["valid"] += sample.features.valid
        if self._spec.jpeg_quality is not None and sample.jpeg is None:
            self._counts["frames_unsent"] += 1
        self._sequence, self._latest = sequence, sample
        self._wake.set()

    def _on_exit(self) -> None:
        """The child ended: no more samples; say why."""
        process = self._process
        if process is None:
            return
        self._forget_reader(process.sentinel)
        if self._closed:
            return
        self._on_sample()  # a last sample written before the end
        process.join(timeout=EXIT_STATUS_WAIT_S)  # its fds close before it can be waited for
        code = self._exit_code = process.exitcode
        why = self._last_error or ("no error reported" if code == 0 else "killed or crashed")
        reason = f"the worker exited with code {code} ({why})"
        if self._ended != "ended":
            self._ended = reason
            self._link_losses += 1
            error = LinkLostError(self.name, reason)
            self._emit(
                VisionEvent(self.name, VisionEventKind.EXITED, reason, time.monotonic(), error)
            )
        self._replies.put_nowait(("exit", reason))
        self._wake.set()

    def _forget_reader(self, source: Connection | int) -> None:
        fd = source if isinstance(source, int) else source.fileno()
        if self._loop is not None:
            self._loop.remove_reader(fd)

    def _forget_readers(self) -> None:
        if self._loop is None or self._process is None:
            return
        for connection in (self._control, self._notify):
            if connection is not None and not connection.closed:
                self._loop.remove_reader(connection.fileno())
        with contextlib.suppress(ValueError):  # the process object was closed
            self._loop.remove_reader(self._process.sentinel)

    @staticmethod
    async def _exited(process: SpawnProcess, timeout_s: float) -> bool:
        """Wait (without blocking the loop) up to ``timeout_s`` for the process to end."""
        deadline = time.monotonic() + timeout_s
        while process.is_alive():
            if time.monotonic() > deadline:
                return False
            await asyncio.sleep(0.01)
        return True


def _child_main(spec: _Spec, slot: _Slot, control: Connection, notify: Connection) -> None:
    """The child process: serve until stopped; an error is reported, then the exit code is 1."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the parent
    os.set_blocking(notify.fileno(), False)  # stops us; a full wake-up pipe is skipped
    try:
        asyncio.run(_serve(spec, slot, control, notify.fileno()))
    except Exception as error:  # the child's only way to report: the control process raises it
        with contextlib.suppress(OSError, ValueError):
            control.send(("error", (type(error).__name__, str(error))))
        raise SystemExit(1) from error


async def _serve(spec: _Spec, slot: _Slot, control: Connection, notify_fd: int) -> None:
    """Open the camera, say ready, and turn every newest frame into a sample in the slot."""
    pipeline = VisionPipeline(spec.vision, needs_reference=spec.mode == "difference")
    if spec.reference_image is not None:
        pipeline.set_reference(_read_image(spec.reference_image))
    loop = asyncio.get_running_loop()
    main = asyncio.current_task()
    wanted = {"reference": False}

    def on_command() -> None:
        try:
            command = control.recv()[0]
        except (EOFError, OSError):  # the control process is gone
            command = "stop"
        if command == "stop" and main is not None:
            loop.remove_reader(control.fileno())
            main.cancel()
        elif command == "reference":
            wanted["reference"] = True

    async with Camera(spec.camera, name=f"{spec.name} camera") as camera:
        control.send(("ready", os.getpid()))
        loop.add_reader(control.fileno(), on_command)
        sequence = 0
        try:
            async for frame in camera:
                if wanted["reference"]:
                    pipeline.set_reference(frame.image)
                    wanted["reference"] = False
                    control.send(("reference", frame.index))
                features = pipeline.process(frame.image)
                done_s = time.monotonic()
                jpeg = _frame_jpeg(frame.image, spec.jpeg_quality)  # after done_s: 2-4 ms
                sequence += 1
                sample = VisionSample(frame.index, frame.capture_s, done_s, features, jpeg)
                slot.write(sequence, pickle.dumps(sample, protocol=pickle.HIGHEST_PROTOCOL))
                with contextlib.suppress(BlockingIOError):
                    os.write(notify_fd, b"\x01")
            control.send(("ended", f"the recording {spec.camera.source} ended"))
        except asyncio.CancelledError:
            return  # told to stop: the camera closes on the way out


def _frame_jpeg(image: Image, quality: int | None) -> bytes | None:
    """The frame as JPEG for the sample, if frames are wanted and it fits the slot."""
    if quality is None:
        return None
    data = encode_jpeg(image, quality)
    return data if data is not None and len(data) <= MAX_FRAME_JPEG_BYTES else None


def _read_image(path: str) -> Image:
    image = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if image is None:
        raise ConfigError(path, "cannot be read as an image", key="reference_image")
    return np.asarray(image, np.uint8)
