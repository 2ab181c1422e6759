"""The real-time cell's physics in its own process (``fakes.plant.process``), driven directly."""

from __future__ import annotations

import math
import multiprocessing
import os
import signal
import threading
import time

import numpy as np
import pytest

from fakes.plant.process import PhysicsError, PlantProcess, _EventSender
from fakes.scenarios.catalog import scenarios

CYCLE_S = 0.012


def test_the_drives_follow_cycles_sent_late_and_the_plant_keeps_the_wall_clock():
    physics = PlantProcess(scenarios()["arch-onto-ceiling"], CYCLE_S)
    begun = physics.start()
    try:
        target_w_m = np.array(begun.flange_target_w_m)
        before_w_m = physics.scene().flange_w_m
        first_s, plant_first_s = time.monotonic(), physics.now_s()
        behind_first_s = physics.pace().behind_s  # it may catch up on that meanwhile
        rng = np.random.default_rng(1)
        for k in range(1, 101):  # 4 mm down (away from the ceiling) in 1.2 s
            cycle_start_s = first_s + k * CYCLE_S
            late_s = rng.uniform(0.0, 0.003)  # each cycle's message 0-3 ms after its start
            time.sleep(max(0.0, cycle_start_s + late_s - time.monotonic()))
            target_w_m[2] -= 0.00004
            physics.new_cycle(target_w_m, 0.0, 0.0, cycle_start_s)
        time.sleep(0.3)  # the servos settle
        after_w_m = physics.scene().flange_w_m
        wall_s, plant_s = time.monotonic() - first_s, physics.now_s() - plant_first_s
        wrench = physics.wrench()
    finally:
        physics.close()
    assert after_w_m - before_w_m == pytest.approx([0.0, 0.0, -0.004], abs=1e-4)
    # paced: never ahead of the wall clock by more than a step (and what it was behind at
    # the start), and stepping all along; how far behind a busy machine lets it fall is not
    # a test's to say
    assert 0.5 * wall_s < plant_s <= wall_s + behind_first_s + 0.002
    assert len(wrench) == 6
    assert all(math.isfinite(v) for v in wrench)


def test_a_physics_process_that_dies_is_reported_and_closes_cleanly():
    physics = PlantProcess(scenarios()["end-onto-face"], CYCLE_S)
    physics.start()
    assert physics.pid is not None
    os.kill(physics.pid, signal.SIGKILL)
    with pytest.raises(PhysicsError, match="exit code -9"):
        _events_until_the_end(physics)
    physics.close()
    physics.close()  # again: nothing happens
    with pytest.raises(PhysicsError, match="ended"):
        physics.scene()


def _events_until_the_end(physics: PlantProcess) -> None:
    """Read its events (changes of contacts made before it died come first) until it raises."""
    for _ in range(1000):
        physics.next_event(5.0)


def test_the_physics_events_go_out_in_order_while_nobody_reads_them():
    """A cell slow to read the events (a full pipe: about 64 kB) must not hold the physics up:
    queueing 2 MB of them returns while nothing reads, and they arrive whole and in order."""
    reader, writer = multiprocessing.Pipe(duplex=False)
    sender = _EventSender(writer)
    queued = threading.Event()
    payload = "x" * 1000

    def physics() -> None:
        for k in range(2000):
            sender.send(("truth", (k, payload)))
        queued.set()

    thread = threading.Thread(target=physics, daemon=True)  # a failure must not hang the run
    thread.start()
    thread.join(30.0)  # a liveness bound: a sender that blocks on the pipe never gets here
    assert queued.is_set(), "the physics waited for the reader"
    received = [reader.recv() for _ in range(2000)]
    sender.close()
    reader.close()
    writer.close()
    assert [k for _, (k, _) in received] == list(range(2000))
    assert all(kind == "truth" and text == payload for kind, (_, text) in received)
