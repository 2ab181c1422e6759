"""The MuJoCo model of the cell: a flange moved by position servos, a tool holding a DLO.

Bodies: ``flange`` (three slide joints along the world axes, position actuators: the robot's
linear motion; with ``PlantConfig.yaw_joint`` also a hinge about the world vertical through the
flange, the robot's A; with ``PlantConfig.tilt_joint`` a hinge about a horizontal axis through
the flange, turned with the yaw, the robot's B or C) with the jointless child ``tool``; the DLO
is a 1-D flexcomp inside the tool with its first edge clamped (``<pin id="0 1"/>``). The wrist
sensor is a force and a torque sensor at the site ``ft`` where tool and flange meet. Obstacles
are static geoms of the world body.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fakes.plant.materials import HOSE, Material, Section
from fakes.plant.obstacles import Obstacle, Part
from fakes.scene import Points


@dataclass(frozen=True)
class PlantConfig:
    """Everything that makes one cell; the defaults are the paper's hose."""

    material: Material = HOSE
    obstacles: tuple[Obstacle, ...] = ()
    flange_start_w_m: tuple[float, float, float] = (0.0, 0.0, 0.30)
    tool_length_m: float = 0.060  # sensor (flange face) to the clamp
    tool_mass_kg: float = 0.250  # gripper below the sensor
    pitch_deg: float = 0.0  # the DLO leaves the clamp along +x, tilted down by this angle
    timestep_s: float = 0.001
    friction: float = 0.2  # the paper asks for low friction
    servo_stiffness_n_m: float = 20000.0
    servo_damping_ns_m: float = 400.0
    yaw_joint: bool = False
    """A hinge about the world vertical through the flange (the sensor's axis), position-servoed
    like the slides: the tool turns in plan (RSI's A). Off, the model is the translating one,
    its MJCF (so its cached rest) exactly as before."""
    yaw_stiffness_nm_rad: float = 20.0
    yaw_damping_nms_rad: float = 0.4
    """The yaw servo: the slides' bandwidth (about 15 Hz) and damping ratio (0.9) for the
    2.3e-3 kg m² that turns about the vertical (flange 2e-3, tool and hose the rest). A robot
    wrist is stiffer, but the hose's moments about the vertical are below 1 mN·m: they turn
    this one by less than 0.05 mrad."""
    tilt_joint: bool = False
    """A hinge about the horizontal ``tilt_axis`` through the flange (after the yaw, so the axis
    turns with the tool in plan), position-servoed: the tool tilts (RSI's B about the tool's y,
    C about its x). Off, the model is exactly the one without it, as for ``yaw_joint``."""
    tilt_axis: tuple[float, float, float] = (0.0, 1.0, 0.0)
    """In the flange's frame: (0, 1, 0), a positive tilt turns the DLO (leaving along +x) down."""
    tilt_stiffness_nm_rad: float = 100.0
    tilt_damping_nms_rad: float = 0.9
    """The tilt servo: about 2.4e-3 kg m² turns about a horizontal axis through the flange, so
    about 33 Hz at a damping ratio of 0.9. It is stiffer than the yaw's because the DLO's
    contact forces act with lever arms of up to its length: 0.1 N at 0.3 m tilts it 0.3 mrad."""
    solver_iterations: int = 20
    """MuJoCo's ``iterations``: Newton needs at most 2 here, and the flex's M+K solve reaches its
    round-off floor (a relative residual of 1-2e-8, just above the 1e-8 tolerance) within 20;
    the default 100 gives the same trajectories and wrenches (to 1e-9 N) at up to twice the cost."""
    extra_parts: tuple[Part, ...] = field(default=())


def build_mjcf(config: PlantConfig) -> str:
    """The MJCF document of the cell."""
    x, y, z = config.flange_start_w_m
    return f"""<mujoco model="dlod-cell">
  <compiler angle="degree"/>
  <option timestep="{config.timestep_s}" integrator="discrete" solver="Newton"
          iterations="{config.solver_iterations}" gravity="0 0 -9.81"/>
  <size memory="64M"/>
  <asset>{_mesh_assets(config)}</asset>
  <worldbody>
    <body name="flange" pos="{x} {y} {z}">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="z" type="slide" axis="0 0 1"/>{_yaw_joint(config)}{_tilt_joint(config)}
      <inertial pos="0 0 0.02" mass="2.0" diaginertia="2e-3 2e-3 2e-3"/>
      <body name="tool" pos="0 0 0">
        <site name="ft" pos="0 0 0" size="0.005"/>
        {_tool_inertial(config)}
        {_flexcomp(config)}
      </body>
    </body>
    {_obstacle_geoms(config)}
  </worldbody>
  <actuator>
    {_servos(config)}
  </actuator>
  <sensor>
    <force name="force" site="ft"/>
    <torque name="torque" site="ft"/>
  </sensor>
</mujoco>"""


def _direction(config: PlantConfig) -> Points:
    pitch = math.radians(config.pitch_deg)
    return np.array([math.cos(pitch), 0.0, -math.sin(pitch)])


def _tool_inertial(config: PlantConfig) -> str:
    """The gripper, plus the two clamped points of the DLO.

    flexcomp gives each point 1/n of the DLO's mass but a pinned point adds none to its parent;
    the clamp holds those two points, so their mass belongs to the tool.
    """
    m = config.material
    clamp = np.array([0.0, 0.0, -config.tool_length_m])
    point_mass = m.mass_kg / config.material.points
    spacing = m.length_m / (config.material.points - 1)
    masses = [config.tool_mass_kg, point_mass, point_mass]
    places = [clamp / 2, clamp, clamp + _direction(config) * spacing]
    total = sum(masses)
    centre = (
        np.sum([mass * place for mass, place in zip(masses, places, strict=True)], axis=0) / total
    )
    return (
        f'<inertial pos="{centre[0]} {centre[1]} {centre[2]}" mass="{total}" '
        'diaginertia="1e-4 1e-4 1e-4"/>'
    )


def _flexcomp(config: PlantConfig) -> str:
    m = config.material
    n = config.material.points
    spacing = m.length_m / (n - 1)
    centre = np.array([0.0, 0.0, -config.tool_length_m]) + _direction(config) * m.length_m / 2
    if m.section is Section.BOX:
        section = f'section="box" sectionsize="{m.half_width_m} {m.outer_radius_m}"'
    else:
        section = 'section="circle"'
    return f"""<flexcomp name="dlo" type="grid" dim="1" count="{n} 1 1"
                  spacing="{spacing} {spacing} {spacing}" radius="{m.outer_radius_m}"
                  mass="{m.mass_kg}" pos="{centre[0]} {centre[1]} {centre[2]}"
                  euler="0 {config.pitch_deg} 0">
          <pin id="0 1"/>
          <edge equality="true" solref="0.0005 1" solimp="0.99 0.999 0.001"/>
          <elasticity young="{m.model_young_pa}" poisson="{m.poisson}"
                      damping="{m.rod_damping_s}" {section}/>
          <contact condim="3" friction="{config.friction}" solref="0.002 1" selfcollide="none"/>
        </flexcomp>"""


def _yaw_joint(config: PlantConfig) -> str:
    """After the slides, so it turns the flange about the vertical through its own origin."""
    if not config.yaw_joint:
        return ""
    return '\n      <joint name="yaw" type="hinge" axis="0 0 1"/>'


def _tilt_joint(config: PlantConfig) -> str:
    """After the yaw: MuJoCo turns a body's later joint axes with its earlier hinges."""
    if not config.tilt_joint:
        return ""
    x, y, z = config.tilt_axis
    if abs(z) > 1e-12:
        raise ValueError("the tilt axis is horizontal (its z is 0)")
    return f'\n      <joint name="tilt" type="hinge" axis="{x} {y} {z}"/>'


def _servos(config: PlantConfig) -> str:
    servos = [
        f'<position name="servo_{axis}" joint="{axis}" kp="{config.servo_stiffness_n_m}" '
        f'kv="{config.servo_damping_ns_m}" ctrlrange="-5 5"/>'
        for axis in "xyz"
    ]
    if config.yaw_joint:  # the target in radians (actuator ranges are not converted)
        servos.append(
            f'<position name="servo_yaw" joint="yaw" kp="{config.yaw_stiffness_nm_rad}" '
            f'kv="{config.yaw_damping_nms_rad}" ctrlrange="-3.2 3.2"/>'
        )
    if config.tilt_joint:
        servos.append(
            f'<position name="servo_tilt" joint="tilt" kp="{config.tilt_stiffness_nm_rad}" '
            f'kv="{config.tilt_damping_nms_rad}" ctrlrange="-1.6 1.6"/>'
        )
    return "\n    ".join(servos)


def _parts(config: PlantConfig) -> list[Part]:
    return [part for o in config.obstacles for part in o.parts] + list(config.extra_parts)


def geom_name(part: Part) -> str:
    """The MuJoCo geom of an obstacle part."""
    return f"{part.body}.{part.name}"


def _mesh_assets(config: PlantConfig) -> str:
    meshes = []
    for part in _parts(config):
        if part.box_half_m is None:
            vertices = " ".join(f"{v:.6f}" for v in part.vertices_w_m.ravel())
            meshes.append(f'<mesh name="{geom_name(part)}" vertex="{vertices}"/>')
    return "\n    ".join(meshes)


def _obstacle_geoms(config: PlantConfig) -> str:
    """Boxes as box geoms (the ruler's box section collides with those as a box), others as
    convex meshes (against which the ruler collides as a capsule of its half-thickness)."""
    geoms = []
    for part in _parts(config):
        common = f'name="{geom_name(part)}" rgba="0.6 0.6 0.65 1" friction="{config.friction}"'
        if part.box_half_m is not None:
            cx, cy, cz = part.vertices_w_m.mean(axis=0)
            hx, hy, hz = part.box_half_m
            geoms.append(f'<geom {common} type="box" pos="{cx} {cy} {cz}" size="{hx} {hy} {hz}"/>')
        else:
            geoms.append(f'<geom {common} type="mesh" mesh="{geom_name(part)}"/>')
    return "\n    ".join(geoms)
