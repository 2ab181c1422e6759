"""The plant's optional yaw: a hinge about the vertical, the wrench in the turning sensor frame."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from fakes.plant.materials import WIRE
from fakes.plant.model import PlantConfig, build_mjcf
from fakes.plant.motion import Move, poses, targets
from fakes.plant.obstacles import Obstacle, box
from fakes.plant.plant import Plant

PITCH_DEG = 25  # the wire's end meets the face first (as in test_plant.py)
GAP_M = 0.003


def world_wrench(plant: Plant) -> np.ndarray:
    """The wrench as the translating plant summed it: contact loads in world axes."""
    data = plant.data
    force, torque = plant.model.sensor("force").adr[0], plant.model.sensor("torque").adr[0]
    wrench = -np.concatenate(
        [data.sensordata[force : force + 3], data.sensordata[torque : torque + 3]]
    )
    origin = data.site_xpos[plant.model.site("ft").id]
    for j in range(data.ncon):
        on_dlo = plant._force_on_dlo(j)
        if on_dlo is not None:
            (fx, fy, fz), (rx, ry, rz) = on_dlo, data.contact[j].pos - origin
            wrench += (fx, fy, fz, ry * fz - rz * fy, rz * fx - rx * fz, rx * fy - ry * fx)
    return wrench


def press(plant: Plant, depth_m: float = 0.006) -> None:
    for target in targets(plant.flange_target_w_m(), [Move((0, 0, -depth_m), 0.004)], 0.001):
        plant.command_flange(target)
        plant.step()


def face_under(tip: np.ndarray) -> Obstacle:
    return box("box", (tip[0], tip[1], tip[2] - GAP_M - 0.05), (0.05, 0.05, 0.05))


@pytest.fixture(scope="module")
def tip_at_rest() -> np.ndarray:
    plant = Plant(PlantConfig(material=WIRE, pitch_deg=PITCH_DEG))
    plant.advance(4.0)
    tip: np.ndarray = plant.dlo_points_w_m()[-1]
    return tip


def test_without_the_joint_the_model_and_the_commands_are_the_translating_ones():
    config = PlantConfig(material=WIRE)
    assert "yaw" not in build_mjcf(config)
    assert "yaw" in build_mjcf(PlantConfig(material=WIRE, yaw_joint=True))
    plant = Plant(config)
    assert (plant.yaw_rad(), plant.yaw_target_rad()) == (0.0, 0.0)
    with pytest.raises(ValueError, match="no yaw joint"):
        plant.command_flange(plant.flange_target_w_m(), yaw_rad=0.1)


def test_at_yaw_zero_the_wrench_is_the_world_sum(tip_at_rest):
    wrenches = []
    for yaw_joint in (False, True):
        plant = Plant(
            PlantConfig(
                material=WIRE,
                pitch_deg=PITCH_DEG,
                obstacles=(face_under(tip_at_rest),),
                yaw_joint=yaw_joint,
            )
        )
        plant.advance(4.0)
        press(plant)
        assert plant.raw_contacts()
        wrenches.append(plant.wrench_sensor())
        if yaw_joint:  # round-off turns the tool by 1e-16 rad
            assert abs(plant.yaw_rad()) < 1e-12
            assert wrenches[-1] == pytest.approx(world_wrench(plant), abs=1e-12)
        else:  # the site's frame is W's: the sum is the translating plant's, bit for bit
            assert np.array_equal(
                plant.data.site_xmat[plant.model.site("ft").id], np.eye(3).ravel()
            )
            assert np.array_equal(wrenches[-1], world_wrench(plant))
    assert wrenches[1] == pytest.approx(wrenches[0], abs=1e-6)  # the joint alone changes nothing


def test_the_yaw_servo_turns_the_tool_and_the_dlo_with_it():
    plant = Plant(PlantConfig(material=WIRE, yaw_joint=True))
    plant.advance(3.0)
    reach = np.hypot(*plant.dlo_points_w_m()[-1, :2])
    for target, yaw in poses(plant.flange_target_w_m(), [Move((0, 0, 0), yaw_deg=30.0)], 0.001):
        plant.command_flange(target, yaw)
        plant.step()
    assert plant.yaw_target_rad() == pytest.approx(math.radians(30.0))
    assert plant.yaw_rad() == pytest.approx(math.radians(30.0), abs=1e-4)
    tip = plant.dlo_points_w_m()[-1]
    assert math.degrees(math.atan2(tip[1], tip[0])) == pytest.approx(30.0, abs=0.5)
    assert np.hypot(*tip[:2]) == pytest.approx(reach, rel=1e-3)


def test_the_wrench_is_in_the_sensor_frame_that_turns_with_the_tool(tip_at_rest):
    # the same press with the tool turned 90 degrees (and the face turned with it): the same
    # wrench in S, where the world sees its forces and moments turned
    straight = Plant(
        PlantConfig(
            material=WIRE,
            pitch_deg=PITCH_DEG,
            obstacles=(face_under(tip_at_rest),),
            yaw_joint=True,
        )
    )
    straight.advance(4.0)
    press(straight)
    turned_tip = np.array([-tip_at_rest[1], tip_at_rest[0], tip_at_rest[2]])
    turned = Plant(
        PlantConfig(
            material=WIRE,
            pitch_deg=PITCH_DEG,
            obstacles=(face_under(turned_tip),),
            yaw_joint=True,
        )
    )
    turn = Move((0, 0, 0), yaw_deg=90.0, yaw_speed_deg_s=45.0, pause_s=4.0)
    for target, yaw in poses(turned.flange_target_w_m(), [turn], 0.001):
        turned.command_flange(target, yaw)
        turned.step()
    assert not turned.raw_contacts()
    press(turned)
    assert turned.ground_truth().contacts == straight.ground_truth().contacts
    in_s, expected = turned.wrench_sensor(), straight.wrench_sensor()
    assert abs(expected[4]) > 1e-3  # the face lifts the end ahead of the sensor: a moment
    assert in_s == pytest.approx(expected, abs=2e-4)
    # the translating plant's sum, contact loads left in world axes, would be off by far more
    assert np.abs(world_wrench(turned) - expected).max() > 5 * 2e-4


def test_a_move_turns_in_proportion_to_the_distance():
    move = Move((0.02, 0.0, 0.0), speed_m_s=0.01, yaw_deg=-4.0)
    assert move.duration_s() == Move((0.02, 0.0, 0.0), speed_m_s=0.01).duration_s()
    for t in (0.3, 1.0, 1.8):
        assert move.yaw_at_deg(t) == pytest.approx(-4.0 * move.position_m(t) / 0.02)
    assert move.yaw_at_deg(move.duration_s()) == -4.0


def test_a_turn_alone_follows_its_own_profile():
    turn = Move((0.0, 0.0, 0.0), yaw_deg=10.0, yaw_speed_deg_s=5.0, yaw_acceleration_deg_s2=20.0)
    assert turn.duration_s() == pytest.approx(10.0 / 5.0 + 5.0 / 20.0 + turn.pause_s)
    assert turn.position_m(1.0) == 0.0
    assert turn.yaw_at_deg(1.0) == pytest.approx(5.0 * (1.0 - 0.125))
    # a slow turn with a short translation: the turn sets the time, the translation follows it
    screw = Move((0.001, 0.0, 0.0), yaw_deg=10.0, yaw_speed_deg_s=5.0)
    assert screw.duration_s() == pytest.approx(turn.duration_s())
    assert screw.position_m(1.0) == pytest.approx(0.001 * turn.yaw_at_deg(1.0) / 10.0)


def test_translations_are_the_same_targets_as_before_and_turns_add_up():
    moves = [
        Move((0.0, 0.01, -0.02), 0.004),
        Move((0.0, 0.0, 0.0), yaw_deg=3.0),
        Move((0.01, 0, 0)),
    ]
    start = np.array([0.0, 0.0, 0.3])
    got = list(poses(start, moves, 0.001))
    here, expected = start, []
    for move in moves:  # the translating plant's formula
        offset = np.asarray(move.offset_m)
        distance = float(np.linalg.norm(offset))
        unit = offset / distance if distance > 0 else offset
        steps = max(1, round(move.duration_s() / 0.001))
        expected += [here + unit * move.position_m(k * 0.001) for k in range(1, steps + 1)]
        here = here + offset
    assert all(np.array_equal(p, e) for (p, _), e in zip(got, expected, strict=True))
    assert [y for _, y in got][-1] == pytest.approx(math.radians(3.0))
    translated = targets(start, moves, 0.001)
    assert all(np.array_equal(p, e) for p, e in zip(translated, expected, strict=True))
