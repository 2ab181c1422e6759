"""The MuJoCo plant against physics: weight, bending, pressing and slipping off an edge."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from dlod.contact import ContactState
from dlod.detect import OscillationDetector, OscillationParams
from fakes.plant.materials import HOSE, MATERIALS, RULER, WIRE, Material
from fakes.plant.model import PlantConfig
from fakes.plant.motion import Move, targets
from fakes.plant.obstacles import box
from fakes.plant.plant import Plant

G = 9.81


def settled(material: Material, seconds: float = 5.0, **config: object) -> Plant:
    plant = Plant(PlantConfig(material=material, **config))  # type: ignore[arg-type]
    plant.advance(seconds)
    return plant


@pytest.fixture(scope="module", params=sorted(MATERIALS))
def at_rest(request: pytest.FixtureRequest) -> Plant:
    return settled(MATERIALS[request.param])


def test_at_rest_the_wrist_carries_the_tool_and_the_dlo(at_rest):
    config = at_rest.config
    weight = (config.tool_mass_kg + config.material.mass_kg) * G
    force = at_rest.wrench_sensor()[:3]
    assert force[2] == pytest.approx(-weight, rel=0.02)
    assert np.hypot(force[0], force[1]) < 0.002 * weight


def test_at_rest_the_moment_is_weight_times_lever_arm(at_rest):
    # every flexcomp point carries 1/n of the DLO's mass (the clamped two through the tool)
    material = at_rest.config.material
    points = at_rest.dlo_points_w_m()
    levers = points[:, 0] - at_rest.flange_w_m()[0]
    expected = material.mass_kg / len(points) * G * levers.sum()
    torque = at_rest.wrench_sensor()[3:]
    assert torque[1] == pytest.approx(expected, rel=0.02)  # weight ahead of the sensor: +Ty
    assert abs(torque[0]) + abs(torque[2]) < 0.002 * abs(expected)


def test_a_stiff_wire_sags_as_the_cantilever_formula_says():
    plant = settled(WIRE, seconds=3.0)
    points = plant.dlo_points_w_m()
    sag = points[0, 2] - points[-1, 2]
    load = WIRE.mass_kg * G / WIRE.length_m
    theory = load * WIRE.length_m**4 / (8 * WIRE.bending_stiffness_nm2)
    assert sag == pytest.approx(theory, rel=0.08)  # 30 elements: about 5 % too stiff


def test_the_hose_and_the_ruler_sag_a_lot_as_they_should():
    # large deflections: well below the linear formula's 11 cm and 26 cm, but centimetres
    for material, low, high in ((HOSE, 0.06, 0.11), (RULER, 0.10, 0.16)):
        points = settled(material, seconds=4.0).dlo_points_w_m()
        assert low < points[0, 2] - points[-1, 2] < high, material.name


def run(
    plant: Plant, moves: list[Move]
) -> tuple[np.ndarray, np.ndarray, list[ContactState | None]]:
    """Times, moments and states every 10 ms through the moves."""
    times, moments, states = [], [], []
    for k, target in enumerate(targets(plant.flange_target_w_m(), moves, 0.001)):
        plant.command_flange(target)
        plant.step()
        if k % 10 == 9:
            times.append(plant.time_s)
            moments.append(plant.wrench_sensor()[3:])
            states.append(plant.ground_truth().state)
    return np.array(times), np.array(moments), states


PITCH_DEG = 25  # the wire leaves the clamp pointing down, so its end meets a face first
# (a DLO clamped level bends concave-up when pressed and lies down on the face: V/F -> E/F)


def test_pressing_the_free_end_onto_a_face_raises_the_moment():
    tip = settled(WIRE, seconds=4.0, pitch_deg=PITCH_DEG).dlo_points_w_m()[-1]
    face = box("box", (tip[0], 0.0, tip[2] - 0.002 - 0.05), (0.05, 0.05, 0.05))
    plant = settled(WIRE, seconds=4.0, obstacles=(face,), pitch_deg=PITCH_DEG)
    at_rest = plant.wrench_sensor()[3:]
    move = Move((0, 0, -0.012), speed_m_s=0.004, pause_s=0.2)
    _, moments, states = run(plant, [move])
    touch = states.index(ContactState.V_F)
    on_face = touch + 50  # the end bounces for a few tenths of a second at impact
    assert set(states[on_face:]) == {ContactState.V_F}
    moving = round((move.duration_s() - move.pause_s) / 0.01)
    tared = np.linalg.norm(moments - at_rest, axis=1)[on_face:moving]
    every_mm = tared[::25]  # every millimetre of travel at 4 mm/s
    assert np.all(np.diff(every_mm) > 0)
    assert tared[-1] > 5 * tared[0]


def test_with_a_contact_the_wrist_feels_what_the_servos_hold():
    # the flange's balance, independent of the sensors: servo force + flange weight + the
    # tool's load on the flange = 0; a face pressing on the DLO must show in the wrist force
    tip = settled(WIRE, seconds=4.0, pitch_deg=PITCH_DEG).dlo_points_w_m()[-1]
    face = box("box", (tip[0], 0.0, tip[2] - 0.003 - 0.05), (0.05, 0.05, 0.05))
    plant = settled(WIRE, seconds=4.0, obstacles=(face,), pitch_deg=PITCH_DEG)
    free = plant.wrench_sensor()
    run(plant, [Move((0, 0, -0.008), speed_m_s=0.004, pause_s=1.0)])
    assert plant.ground_truth().state is ContactState.V_F
    flange_mass = plant.model.body_mass[plant.model.body("flange").id]
    held = -plant.data.actuator_force[:3] + np.array([0.0, 0.0, flange_mass * G])
    pressed = plant.wrench_sensor()
    assert pressed[2] - free[2] > 0.005  # the face carries some of the wire: > 5 mN
    assert pressed[:3] == pytest.approx(held, abs=1e-4)


def test_sliding_the_end_off_an_edge_steps_and_rings():
    # Figure 10: the end pressed on a face slides sideways off its edge, V/F -> V/E -> N
    tip = settled(WIRE, seconds=4.0, pitch_deg=PITCH_DEG).dlo_points_w_m()[-1]
    ledge = box("box", (tip[0], -0.04, tip[2] - 0.002 - 0.05), (0.05, 0.05, 0.05))
    plant = settled(WIRE, seconds=4.0, obstacles=(ledge,), pitch_deg=PITCH_DEG)
    moves = [Move((0, 0, -0.008), pause_s=1.0), Move((0, 0.03, 0), speed_m_s=0.01, pause_s=2.0)]
    _, moments, states = run(plant, moves)
    magnitude = np.linalg.norm(moments, axis=1)
    sequence = [s for j, s in enumerate(states) if j == 0 or s != states[j - 1]]
    assert sequence[-3:] == [ContactState.V_F, ContactState.V_E, ContactState.N]
    slip = states.index(ContactState.N, states.index(ContactState.V_E))
    before, after = magnitude[slip - 20 : slip - 5].mean(), magnitude[-30:].mean()
    assert abs(before - after) > 1e-5  # the pressed end's load is gone: a step
    ringing = magnitude[slip:] - after
    first, second_later = np.abs(ringing[:20]).max(), np.abs(ringing[100:120]).max()
    assert first > 1e-3  # the wire springs free and rings
    assert second_later < 0.5 * first  # damped
    # the ringing swings Ty through zero, which folds |M|: detect on the component (the paper
    # evaluates "the six single signals independently" as well)
    detector = OscillationDetector(OscillationParams(t_min=2, a_min=3e-4, n_min=3))
    events = [e for x in moments[:, 1].tolist() if (e := detector.update(x))]
    assert [abs(e.change_index - slip) <= 10 for e in events if e.index > slip - 20] == [True]
