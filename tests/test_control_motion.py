"""The control loop's clock and the guarded move's profile and stop ramp."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest
from pydantic import ValidationError

from dlod.control.clock import SimulatedClock, WallClock
from dlod.control.sampler import MotionSampler
from dlod.control.trajectory import LinearMove, Phase, Profile, TiltMove, YawMove
from dlod.drivers.kuka_rsi.codec import RobState

DOWN = LinearMove(direction=(0, 0, -2), speed_mm_s=10, accel_mm_s2=50, max_travel_mm=40)


def sampled(profile: Profile, dt_s: float = 0.001) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(profile.t0_s - 0.1, profile.end_s + 0.1, dt_s)
    s = np.array([profile.travel_mm(x) for x in t])
    v = np.array([profile.speed_mm_s(x) for x in t])
    return t, s, v


def test_a_trapezoid_accelerates_cruises_and_brakes_to_its_travel():
    profile = DOWN.profile(t0_s=1.0)
    assert DOWN.direction == (0.0, 0.0, -1.0)  # normalised
    assert profile.end_s == pytest.approx(1.0 + 0.2 + 3.8 + 0.2)  # 1 mm per ramp, 38 cruising
    t, s, v = sampled(profile)
    assert s[0] == 0.0
    assert s[-1] == pytest.approx(40.0)
    assert v.max() == pytest.approx(10.0)
    assert np.all(np.diff(s) >= -1e-12)  # never backwards
    assert np.abs(np.diff(v)).max() <= 50 * 0.001 + 1e-9  # acceleration bounded: no jumps
    assert np.gradient(s, t)[len(t) // 2] == pytest.approx(10.0, rel=1e-3)  # speed is ds/dt
    phases = [profile.phase(x) for x in (0.5, 1.1, 3.0, 5.1, 6.5)]
    assert phases == [Phase.WAITING, Phase.ACCELERATING, Phase.CRUISING, Phase.DECELERATING,
                      Phase.DONE]  # fmt: skip
    assert DOWN.offset(profile, 10.0) == pytest.approx((0.0, 0.0, -40.0, 0.0, 0.0, 0.0))


def test_a_short_move_is_a_triangle():
    short = DOWN.model_copy(update={"max_travel_mm": 0.5})
    profile = short.profile(t0_s=0.0)
    _, s, v = sampled(profile)
    assert v.max() == pytest.approx(math.sqrt(50 * 0.5), rel=1e-2)  # 5 mm/s < the cruise 10
    assert s[-1] == pytest.approx(0.5)
    assert Phase.CRUISING not in {profile.phase(x) for x in np.linspace(0, profile.end_s, 50)}


def test_a_stop_ramps_down_from_the_speed_it_has():
    profile = DOWN.profile(t0_s=0.0)
    stopped = profile.stopped(2.0, decel_mm_s2=100)
    assert stopped.travel_mm(1.5) == profile.travel_mm(1.5)  # the past is kept
    assert stopped.phase(2.05) is Phase.STOPPING
    assert stopped.end_s == pytest.approx(2.1)  # 10 mm/s at 100 mm/s²
    overshoot = stopped.final_travel_mm - profile.travel_mm(2.0)
    assert overshoot == pytest.approx(profile.stop_distance_mm(2.0, 100))
    assert overshoot == pytest.approx(0.5)  # v² / 2a
    _, _, v = sampled(stopped)
    assert np.abs(np.diff(v)).max() <= 100 * 0.001 + 1e-9
    assert stopped.stopped(2.05, 100) is stopped  # a second stop changes nothing
    assert profile.stopped(9.0, 100) is profile  # at rest already
    assert profile.stopped(3.95, 10) is profile  # the planned braking is quicker
    for before_or_at_start in (-1.0, 0.0):
        never = profile.stopped(before_or_at_start, 100)
        assert never.final_travel_mm == 0.0
        assert never.phase(1.0) is Phase.DONE


def test_a_stop_while_accelerating_is_smooth():
    profile = DOWN.profile(t0_s=0.0)
    stopped = profile.stopped(0.1, decel_mm_s2=50)  # at 5 mm/s
    assert stopped.speed_mm_s(0.1) == pytest.approx(5.0)
    assert stopped.end_s == pytest.approx(0.2)
    assert stopped.final_travel_mm == pytest.approx(0.5)


@pytest.mark.parametrize(
    "change",
    [{"direction": (0, 0, 0)}, {"speed_mm_s": 0}, {"accel_mm_s2": -1}, {"max_travel_mm": 1e9},
     {"direction": (math.nan, 0, 1)}, {"speed": 3}],
)  # fmt: skip
def test_a_bad_move_is_refused(change):
    with pytest.raises(ValidationError):
        LinearMove.model_validate(DOWN.model_dump() | change)


async def test_the_simulated_clock_ticks_at_once_and_steps_the_simulation():
    steps: list[float] = []
    clock = SimulatedClock(0.01, on_advance=steps.append)
    ticks = [await clock.tick() for _ in range(5)]
    assert [t.index for t in ticks] == [0, 1, 2, 3, 4]
    assert [t.now_s for t in ticks] == pytest.approx([0.0, 0.01, 0.02, 0.03, 0.04])
    assert steps == pytest.approx([0.01, 0.02, 0.03, 0.04])
    assert clock.stats().overruns == 0


async def test_the_wall_clock_keeps_absolute_deadlines_and_skips_what_an_overrun_missed():
    clock = WallClock(0.01)
    first = await clock.tick()
    for _ in range(9):
        await clock.tick()
    tenth = await clock.tick()
    assert tenth.deadline_s - first.deadline_s == pytest.approx(0.1)  # no drift
    assert tenth.late_s < 0.01
    await asyncio.sleep(0.035)  # the work of one tick took three and a half periods
    late = await clock.tick()  # deadlines 11 and 12 passed: skipped; 13 is run, late
    assert late.missed == 2
    assert late.index == tenth.index + 3
    assert 0 < late.late_s < 0.01
    stats = clock.stats()
    assert (stats.overruns, stats.missed, stats.ticks) == (1, 2, 12)
    following = await clock.tick()
    assert following.missed == 0
    assert following.deadline_s == pytest.approx(late.deadline_s + 0.01)


def test_a_clock_needs_a_period():
    with pytest.raises(ValueError, match="positive"):
        WallClock(0.0)


def test_a_yaw_turns_by_its_signed_angle():
    turn = YawMove(angle_deg=-30, speed_deg_s=10, accel_deg_s2=20)
    profile = turn.profile(t0_s=0.0)
    assert turn.offset(profile, profile.end_s) == pytest.approx((0.0, 0.0, 0.0, -30.0, 0.0, 0.0))
    assert turn.offset(profile, 1.0)[3] == pytest.approx(-7.5)  # 0.5 s ramp (2.5°), 0.5 s at 10
    assert profile.speed_mm_s(1.0) == pytest.approx(10.0)


def test_a_tilt_turns_the_tool_about_its_pivot_which_stays_where_it_is():
    pivot = np.array([114.6, 0.0, -39.8])  # an edge under the hose, from the TCP
    tilt = TiltMove(angle_deg=7, pivot_mm=tuple(pivot), speed_deg_s=0.25, accel_deg_s2=20)
    profile = tilt.profile(t0_s=0.0)
    for t_s in np.linspace(0.0, profile.end_s, 9):
        x, y, z, a, b, c = tilt.offset(profile, t_s)
        angle = math.radians(b)  # the TCP's arm to the pivot turns with the tool, same length
        arm = pivot - (x, y, z)
        turned = (pivot[0] * math.cos(angle) + pivot[2] * math.sin(angle), 0.0,
                  -pivot[0] * math.sin(angle) + pivot[2] * math.cos(angle))  # fmt: skip
        assert arm == pytest.approx(turned, abs=1e-9)
        assert (a, c) == (0.0, 0.0)
    x, _, z, _, b, _ = tilt.offset(profile, profile.end_s)
    assert b == pytest.approx(7.0)
    assert (x, z) == pytest.approx((5.70, 13.67), abs=0.01)  # nose down about a point ahead: up
    assert tilt.radius_mm == pytest.approx(121.3, abs=0.1)


def test_a_tilt_spreads_its_shift_over_the_angle():
    tilt = TiltMove(angle_deg=-10, pivot_mm=(0, 0, 0), shift_mm=(0, -2, 0), speed_deg_s=1,
                    accel_deg_s2=10)  # fmt: skip
    assert tilt.tcp_mm(-5.0) == pytest.approx((0.0, -1.0, 0.0))
    assert tilt.tcp_mm(-10.0) == pytest.approx((0.0, -2.0, 0.0))
    sampler = MotionSampler(cycle_s=0.012)
    sampler.start(tilt)
    steps = [sampler(RobState("1")) for _ in range(1500)]  # 18 s: the 11 s tilt and rest
    assert np.sum(steps, axis=0) == pytest.approx((0, -2.0, 0, 0, -10.0, 0), abs=1e-9)
    with pytest.raises(ValidationError, match="does nothing"):
        TiltMove(angle_deg=0, pivot_mm=(0, 0, 0), speed_deg_s=1, accel_deg_s2=10)


def test_a_zero_move_is_done_at_once():
    profile = Profile.start(0.0, 10.0, 50.0, t0_s=2.0)
    assert profile.phase(2.0) is Phase.DONE
    assert profile.final_travel_mm == 0.0


def test_the_sampler_sends_the_profile_as_increments_one_robot_cycle_at_a_time():
    sampler = MotionSampler(cycle_s=0.004)
    rob = RobState("1")
    assert sampler(rob) == (0.0,) * 6  # no move: hold still
    sampler.start(DOWN)
    steps = [sampler(rob) for _ in range(2000)]  # 8 s: the whole 5.2 s move and rest
    total = np.sum(steps, axis=0)
    assert total == pytest.approx((0, 0, -40.0, 0, 0, 0), abs=1e-9)
    assert max(abs(s[2]) for s in steps) == pytest.approx(10.0 * 0.004, rel=1e-6)  # cruise
    assert sampler.phase is Phase.DONE
    assert sampler.offset == pytest.approx((0.0, 0.0, -40.0, 0.0, 0.0, 0.0))


def test_the_sampler_stops_with_a_ramp_and_the_next_move_starts_where_it_ended():
    sampler = MotionSampler(cycle_s=0.004)
    rob = RobState("1")
    sampler.start(DOWN)
    for _ in range(500):  # 2 s: cruising
        sampler(rob)
    cruising = sampler.phase
    stopped_at = sampler.travel
    sampler.stop()  # 100 mm/s² by default: 0.1 s and 0.5 mm to standstill
    steps = [sampler(rob)[2] for _ in range(50)]
    assert (cruising, sampler.phase) == (Phase.CRUISING, Phase.DONE)
    assert sampler.travel - stopped_at == pytest.approx(0.5, abs=1e-6)
    assert np.all(np.abs(np.diff(steps)) <= 100 * 0.004**2 + 1e-12)  # no jump in speed
    sampler.start(YawMove(angle_deg=10, speed_deg_s=5, accel_deg_s2=10))
    for _ in range(1000):
        sampler(rob)
    assert sampler.offset == pytest.approx((0.0, 0.0, -(stopped_at + 0.5), 10.0, 0.0, 0.0))
