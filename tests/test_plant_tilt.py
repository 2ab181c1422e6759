"""The plant's optional tilt: a hinge about a horizontal axis through the flange."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from fakes.plant.materials import WIRE
from fakes.plant.model import PlantConfig, build_mjcf
from fakes.plant.motion import Move, poses, tool_poses
from fakes.plant.plant import Plant


def drive(plant: Plant, moves: list[Move]) -> None:
    start = (plant.flange_target_w_m(), plant.yaw_target_rad(), plant.tilt_target_rad())
    for target, yaw, tilt in tool_poses(start[0], moves, 0.001, start[1], start[2]):
        plant.command_flange(
            target,
            yaw if plant.config.yaw_joint else None,
            tilt if plant.config.tilt_joint else None,
        )
        plant.step()


def test_without_the_joint_the_model_and_the_commands_are_the_translating_ones():
    config = PlantConfig(material=WIRE)
    assert "tilt" not in build_mjcf(config)
    assert build_mjcf(config) == build_mjcf(PlantConfig(material=WIRE, tilt_axis=(1.0, 0.0, 0.0)))
    assert "tilt" in build_mjcf(PlantConfig(material=WIRE, tilt_joint=True))
    plant = Plant(config)
    assert (plant.tilt_rad(), plant.tilt_target_rad()) == (0.0, 0.0)
    with pytest.raises(ValueError, match="no tilt joint"):
        plant.command_flange(plant.flange_target_w_m(), tilt_rad=0.1)
    with pytest.raises(ValueError, match="horizontal"):
        build_mjcf(PlantConfig(material=WIRE, tilt_joint=True, tilt_axis=(0.0, 0.0, 1.0)))


def test_the_tilt_servo_turns_the_tool_and_the_dlo_nose_down():
    plant = Plant(PlantConfig(material=WIRE, tilt_joint=True))
    plant.advance(3.0)
    before = plant.dlo_points_w_m()
    clamp = before[0] - plant.flange_w_m()  # the clamp below the flange
    drive(plant, [Move((0, 0, 0), tilt_deg=10.0, pause_s=2.0)])
    assert plant.tilt_target_rad() == pytest.approx(math.radians(10.0))
    assert plant.tilt_rad() == pytest.approx(math.radians(10.0), abs=2e-3)
    after = plant.dlo_points_w_m()
    turn = math.radians(10.0)
    rotation = np.array(
        [[math.cos(turn), 0, math.sin(turn)], [0, 1, 0], [-math.sin(turn), 0, math.cos(turn)]]
    )
    assert after[0] - plant.flange_w_m() == pytest.approx(rotation @ clamp, abs=2e-4)
    # the wire's start turns with the tool: its first edge 10 degrees further down
    assert _first_edge_down_deg(after) - _first_edge_down_deg(before) == pytest.approx(
        10.0, abs=0.5
    )
    assert after[-1, 2] < before[-1, 2] - 0.02  # the free end far down


def _first_edge_down_deg(points: np.ndarray) -> float:
    return math.degrees(math.atan2(points[0, 2] - points[1, 2], points[1, 0] - points[0, 0]))


def test_the_wrench_is_in_the_sensor_frame_that_tilts_with_the_tool():
    plant = Plant(PlantConfig(material=WIRE, tilt_joint=True))
    drive(plant, [Move((0, 0, 0), tilt_deg=30.0, tilt_speed_deg_s=15.0, pause_s=3.0)])
    weight = plant.wrench_sensor()[:3]
    # no contact: the load is the tool's and the wire's weight, straight down in W, in S turned
    # by the tilt about y: F_S = R^T (0, 0, -m g)
    magnitude = float(np.linalg.norm(weight))
    turn = plant.tilt_rad()
    expected = magnitude * np.array([math.sin(turn), 0.0, -math.cos(turn)])
    assert weight == pytest.approx(expected, abs=2e-3 * magnitude)


def test_a_move_tilts_in_proportion_to_the_distance_and_a_tilt_alone_on_its_own_profile():
    move = Move((0.02, 0.0, 0.0), speed_m_s=0.01, tilt_deg=-4.0)
    assert move.duration_s() == Move((0.02, 0.0, 0.0), speed_m_s=0.01).duration_s()
    for t in (0.3, 1.0, 1.8):
        assert move.tilt_at_deg(t) == pytest.approx(-4.0 * move.position_m(t) / 0.02)
    tilt = Move((0.0, 0.0, 0.0), tilt_deg=10.0, tilt_speed_deg_s=5.0)
    assert tilt.duration_s() == pytest.approx(10.0 / 5.0 + 5.0 / 20.0 + tilt.pause_s)
    assert tilt.tilt_at_deg(1.0) == pytest.approx(5.0 * (1.0 - 0.125))
    assert tilt.yaw_at_deg(1.0) == 0.0
    # turn and tilt together: the slower sets the time, both end together
    both = Move((0.0, 0.0, 0.0), yaw_deg=2.0, tilt_deg=10.0, tilt_speed_deg_s=5.0)
    assert both.duration_s() == pytest.approx(tilt.duration_s())
    assert both.yaw_at_deg(1.0) == pytest.approx(2.0 * tilt.tilt_at_deg(1.0) / 10.0)


def test_poses_are_tool_poses_without_the_tilt():
    moves = [Move((0.0, 0.01, -0.02), 0.004, tilt_deg=3.0), Move((0.0, 0.0, 0.0), yaw_deg=3.0)]
    start = np.array([0.0, 0.0, 0.3])
    full = list(tool_poses(start, moves, 0.001))
    assert all(
        np.array_equal(p, q) and y == z
        for (p, y), (q, z, _) in zip(poses(start, moves, 0.001), full, strict=True)
    )
    assert full[-1][2] == pytest.approx(math.radians(3.0))
