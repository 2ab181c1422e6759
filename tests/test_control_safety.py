"""The limits no skill can override (dlod.control.safety)."""

from __future__ import annotations

import math

import pytest
from pydantic import ValidationError

from dlod.control.safety import ControlConfig, SafetyMonitor
from dlod.control.trajectory import LinearMove, TiltMove, YawMove
from dlod.errors import SafetyLimitError

CONFIG = ControlConfig(
    max_speed_mm_s=20,
    max_travel_mm=100,
    max_force_n=5,
    max_moment_nm=0.5,
    workspace_min_mm=(-50, -50, -60),
    workspace_max_mm=(50, 50, 10),
)
MONITOR = SafetyMonitor(CONFIG)


def move(**changes: object) -> LinearMove:
    base = {"direction": (0, 0, -1), "speed_mm_s": 10, "accel_mm_s2": 50, "max_travel_mm": 40}
    return LinearMove.model_validate(base | changes)


def test_a_move_within_the_limits_is_accepted():
    MONITOR.check_move(move())
    MONITOR.check_move(YawMove(angle_deg=20, speed_deg_s=10, accel_deg_s2=50))


@pytest.mark.parametrize(
    ("changes", "start", "limit"),
    [
        ({"speed_mm_s": 25}, (0, 0, 0, 0, 0, 0), "max_speed_mm_s"),
        ({"accel_mm_s2": 900}, (0, 0, 0, 0, 0, 0), "max_accel_mm_s2"),
        ({"max_travel_mm": 150}, (0, 0, 0, 0, 0, 0), "max_travel_mm"),
        ({"max_travel_mm": 70}, (0, 0, 0, 0, 0, 0), "workspace"),  # z would reach -70
        ({"direction": (1, 0, 0)}, (20, 0, 0, 0, 0, 0), "workspace"),  # x 20 -> 60
        ({}, (0, 0, 30, 0, 0, 0), "workspace"),  # it starts outside
    ],
)
def test_a_move_that_breaks_a_limit_never_starts(changes, start, limit):
    with pytest.raises(SafetyLimitError) as refused:
        MONITOR.check_move(move(**changes), start)
    assert refused.value.limit == limit
    assert str(refused.value).startswith("control: ")


def test_a_turn_too_fast_is_refused():
    with pytest.raises(SafetyLimitError, match="max_yaw_speed_deg_s"):
        MONITOR.check_move(YawMove(angle_deg=20, speed_deg_s=30, accel_deg_s2=50))


def tilt(**changes: object) -> TiltMove:
    base = {"angle_deg": 2, "pivot_mm": (100, 0, -40), "speed_deg_s": 1, "accel_deg_s2": 20}
    return TiltMove.model_validate(base | changes)


@pytest.mark.parametrize(
    ("changes", "limit"),
    [
        ({"speed_deg_s": 12}, "max_tilt_speed_deg_s"),
        ({"accel_deg_s2": 200}, "max_tilt_accel_deg_s2"),
        ({"pivot_mm": (150, 0, -40), "speed_deg_s": 10}, "max_speed_mm_s"),  # 155 mm: 27 mm/s
        ({"shift_mm": (40, 0, 0)}, "max_speed_mm_s"),  # 20 mm/s of shift and 1.9 of arc
        ({"angle_deg": 10}, "workspace"),  # the TCP goes up round the pivot: z 16.8 > 10
    ],
)
def test_a_tilt_is_held_to_the_turn_limits_and_its_tcp_to_the_linear_ones(changes, limit):
    MONITOR.check_move(tilt())
    with pytest.raises(SafetyLimitError) as refused:
        MONITOR.check_move(tilt(**changes))
    assert refused.value.limit == limit


def test_each_tick_trips_on_force_moment_and_stale_devices():
    assert MONITOR.check(1.0, (1, 2, 2, 0.1, 0.1, 0.1), {"robot": 0.01, "ft": 0.002}) is None
    trip = MONITOR.check(1.0, (3, 4, 0.1, 0, 0, 0), {})
    assert trip is not None
    assert (trip.limit, trip.allowed) == ("max_force_n", 5)
    assert trip.value == pytest.approx(math.sqrt(25.01))
    assert MONITOR.check(1.0, (0, 0, 0, 0.4, 0.4, 0), {}).limit == "max_moment_nm"  # type: ignore[union-attr]
    stale = MONITOR.check(2.5, None, {"robot": 0.01, "ft": 0.2})
    assert stale is not None
    assert stale.limit == "ft_max_age_s"
    assert str(stale) == "ft_max_age_s: 0.2 > 0.05 at t = 2.500 s"
    assert stale.error().limit == "ft_max_age_s"
    assert MONITOR.check(0.0, None, {"camera": math.inf}).limit == "camera_max_age_s"  # type: ignore[union-attr]
    assert MONITOR.check(0.0, (math.nan,) * 6, {}).limit == "max_force_n"  # type: ignore[union-attr]


def test_the_box_needs_both_corners_in_order():
    with pytest.raises(ValidationError, match="both"):
        ControlConfig(workspace_min_mm=(0, 0, 0))
    with pytest.raises(ValidationError, match="below"):
        ControlConfig(workspace_min_mm=(0, 0, 0), workspace_max_mm=(1, -1, 1))
